"""Regenerate examples/lab_photos: a small synthetic capture of a lab (what `build` is shown on).

The pictures are drawn, not photographed (the repository ships no third-party photos): each
location folder holds a few 640x480 JPEG "views" with camera EXIF, capture.yaml gives the
rooms that folder names do not, the walkable links with their distances in metres and the
surfaces objects can rest on (a detector finds none in drawings), and objects/toothbrush/
holds a cutout for `real2sim composite --object toothbrush`.

    python examples/make_lab_photos.py [OUT]
"""

from __future__ import annotations

import random
import sys
from pathlib import Path

from PIL import Image, ImageDraw, ImageFilter

SIZE = (640, 480)

LOCATIONS = {
    # folder: (wall colour, furniture drawn in it)
    "office_desk": ((196, 200, 190), ["desk", "monitor", "chair"]),
    "office_printer": ((190, 196, 204), ["shelf", "printer"]),
    "meeting_table": ((205, 198, 186), ["table", "chair", "chair"]),
    "sofa": ((180, 170, 160), ["couch", "tv"]),
    "kitchenette": ((214, 214, 206), ["counter", "fridge"]),
    "corridor": ((170, 176, 180), ["door"]),
    "bathroom": ((220, 226, 230), ["sink", "mirror"]),
}

MANIFEST = """\
# The capture manifest of the example lab: rooms the folder names do not say, and the walkable
# links between locations with their distances in metres (measured with a tape).
nodes:
  sofa: {room: Lounge}
  meeting_table: {room: Office}
  corridor: {room: null}
edges:
  - {source: corridor, target: office_desk, distance: 3.0}
  - {source: corridor, target: office_printer, distance: 3.2}
  - {source: office_desk, target: meeting_table, distance: 4.1}
  - {source: office_printer, target: meeting_table, distance: 3.5}
  - {source: meeting_table, target: sofa, distance: 3.0}
  - {source: sofa, target: kitchenette, distance: 3.0}
  - {source: corridor, target: kitchenette, distance: 6.2}
  - {source: corridor, target: bathroom, distance: 4.0}
"""

SUPPORTS_HEADER = """\
# Surfaces objects can rest on, which a detector does not find in these drawings (and "counter"
# and "shelf" are not even classes of the shipped one): marked by hand as boxes [x0, y0, x1, y1]
# in pixels of each photo. A desk's, a table's, a counter's box is its thin top.
supports:
"""

SUPPORT_CLASSES = {"desk": "desk", "table": "table", "counter": "counter", "shelf": "shelf"}
SUPPORT_CLASSES |= {"couch": "couch", "sink": "sink"}
"""The furniture drawn that objects can rest on -> the support class it is marked with."""

Box = tuple[int, int, int, int]


def _furniture(draw: ImageDraw.ImageDraw, kind: str, x: int, rng: random.Random) -> Box:
    """Draws one piece of furniture at ``x``; the box objects rest on (the top of a desk, a
    table or a counter, the whole of anything else), in pixels (exclusive ends)."""
    floor = 330
    shade = tuple(rng.randrange(40, 160) for _ in range(3))
    top: Box | None = None
    if kind in ("desk", "table", "counter"):
        draw.rectangle([x, floor - 90, x + 220, floor - 75], fill=shade)
        draw.rectangle([x + 10, floor - 75, x + 25, floor + 40], fill=shade)
        draw.rectangle([x + 195, floor - 75, x + 210, floor + 40], fill=shade)
        top = (x, floor - 90, x + 220, floor - 75)
    elif kind in ("monitor", "tv"):
        draw.rectangle([x, floor - 200, x + 120, floor - 110], fill=(20, 20, 24))
        draw.rectangle([x + 55, floor - 110, x + 65, floor - 90], fill=(40, 40, 40))
    elif kind == "chair":
        draw.rectangle([x, floor - 60, x + 70, floor - 50], fill=shade)
        draw.rectangle([x + 60, floor - 140, x + 70, floor - 50], fill=shade)
        draw.line([x + 5, floor - 50, x + 5, floor + 30], fill=shade, width=6)
    elif kind == "couch":
        draw.rounded_rectangle([x, floor - 80, x + 260, floor + 30], radius=20, fill=shade)
    elif kind in ("shelf", "fridge", "door"):
        draw.rectangle([x, floor - 230, x + 110, floor + 40], fill=shade, outline=(30, 30, 30))
    elif kind == "printer":
        draw.rectangle(
            [x, floor - 120, x + 120, floor - 60], fill=(230, 230, 230), outline=(60, 60, 60)
        )
    elif kind in ("sink", "mirror"):
        draw.ellipse(
            [x, floor - 190, x + 100, floor - 100], fill=(200, 220, 235), outline=(90, 90, 90)
        )
    x0, y0, x1, y1 = top or _drawn_box(kind, x, floor)
    # Pillow's rectangles include their last pixel; inside the picture.
    return max(x0, 0), max(y0, 0), min(x1 + 1, SIZE[0]), min(y1 + 1, SIZE[1])


def _drawn_box(kind: str, x: int, floor: int) -> Box:
    """The whole of a piece of furniture as :func:`_furniture` draws it."""
    boxes = {
        "couch": (x, floor - 80, x + 260, floor + 30),
        "shelf": (x, floor - 230, x + 110, floor + 40),
        "sink": (x, floor - 190, x + 100, floor - 100),
    }
    return boxes.get(kind, (x, floor, x, floor))


def _manifest(supports: dict[str, list[tuple[str, Box]]]) -> str:
    """capture.yaml: MANIFEST, then the supports marked in each photo."""
    lines = [MANIFEST, SUPPORTS_HEADER]
    for photo, marks in supports.items():
        lines.append(f"  {photo}:\n")
        lines += [f"    - {{class: {name}, box: {list(box)}}}\n" for name, box in marks]
    return "".join(lines)


def _toothbrush() -> Image.Image:
    """An RGBA cutout of a toothbrush (handle, neck, bristles), transparent around it."""
    image = Image.new("RGBA", (240, 60), (0, 0, 0, 0))
    draw = ImageDraw.Draw(image)
    draw.rounded_rectangle([4, 24, 170, 40], radius=8, fill=(30, 110, 210, 255))  # handle
    draw.rounded_rectangle([150, 27, 200, 36], radius=4, fill=(235, 235, 240, 255))  # neck
    for x in range(196, 236, 5):  # bristles
        draw.rectangle([x, 10, x + 3, 30], fill=(250, 250, 250, 255), outline=(170, 190, 210, 255))
    return image


def make(out: Path, views: int = 2) -> None:
    rng = random.Random(7)
    out.mkdir(parents=True, exist_ok=True)
    supports: dict[str, list[tuple[str, Box]]] = {}
    for folder, (wall, furniture) in LOCATIONS.items():
        (out / folder).mkdir(exist_ok=True)
        for view in range(views):
            image = Image.new("RGB", SIZE, wall)
            draw = ImageDraw.Draw(image)
            draw.rectangle([0, 330, 640, 480], fill=(120, 100, 80))  # floor
            photo = f"{folder}/view_{view + 1}.jpg"
            for index, kind in enumerate(furniture):
                x = 40 + index * 190 + rng.randrange(-30, 30) - view * 40
                box = _furniture(draw, kind, x, rng)
                if kind in SUPPORT_CLASSES:
                    supports.setdefault(photo, []).append((SUPPORT_CLASSES[kind], box))
            image = image.filter(ImageFilter.GaussianBlur(1.2))
            exif = Image.Exif()
            exif[0x010F] = "real2sim"  # Make
            exif[0x0110] = "example camera"  # Model
            exif[0x8769] = {0x9003: f"2026:12:01 10:{len(folder):02d}:{view:02d}", 0x920A: 4.2}
            image.save(out / photo, quality=80, exif=exif)
    (out / "capture.yaml").write_text(_manifest(supports), encoding="utf-8")
    # objects/<name>/*.png: cutouts of the user's own objects for `real2sim composite`
    # (a folder named objects is never a location).
    (out / "objects" / "toothbrush").mkdir(parents=True, exist_ok=True)
    _toothbrush().save(out / "objects" / "toothbrush" / "toothbrush.png")


if __name__ == "__main__":
    make(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent / "lab_photos")
