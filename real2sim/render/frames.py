"""The DOM's first-person views: a node's photo with the objects the DOM puts there at t, a
sheet of every node, and GIF or MP4 animations over t."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim.composite.layers import apply_layer
from real2sim.composite.views import load_view
from real2sim.errors import InputError, StageUnavailable
from real2sim.imaging import ascii_text, captioned, tile_grid, write_bytes, write_image
from real2sim.render.config import MAX_GIF_WIDTH
from real2sim.render.layers import LayerCache
from real2sim.render.sources import Sources
from real2sim.show.views import fitted

if TYPE_CHECKING:
    import numpy as np

_CAPTION_HEIGHT = 26
_SHEET_TILE = 480


@dataclass
class Frame:
    """One first-person view: the picture and what is in it."""

    image: np.ndarray
    node: str
    t: int
    view: str
    """The photo it was made from."""
    objects: list[dict[str, Any]] = field(default_factory=list)
    """Each object pasted: its layer's record (object, box, placement, plausibility, ...)."""
    missing: list[str] = field(default_factory=list)
    """Objects the DOM puts there that no view of the node had room for."""

    def record(self) -> dict[str, Any]:
        return {
            "node": self.node,
            "t": self.t,
            "view": self.view,
            "objects": [
                {key: entry[key] for key in ("object", "box", "plausibility", "source")}
                for entry in self.objects
            ],
            "missing": list(self.missing),
        }


def objects_at(sources: Sources, episode: int, t: int, node: str) -> list[str]:
    """The drawn objects the DOM puts at ``node`` at ``t`` of ``episode`` (1-based), in DOM
    order."""
    paths = sources.dom["episodes"][episode - 1]["paths"]
    return [name for name in sources.objects if paths[name][t - 1] == node]


def frame(sources: Sources, cache: LayerCache, node: str, t: int, present: list[str]) -> Frame:
    """The node's photo with ``present`` pasted in: the first of its views (graph order) with
    room for all of them, else the one with room for most (the rest listed as missing)."""
    views = sources.views.get(node) or []
    if not views:
        raise InputError(f"node {node!r} has no photo to draw (no real view in the DOM's graph).")
    best, best_count = views[0], -1
    for view in views:
        layers = cache.layers(view)
        count = sum(1 for name in present if layers.get(name) is not None)
        if count > best_count:
            best, best_count = view, count
        if count == len(present):
            break
    layers = cache.layers(best) if present else {}
    canvas = load_view(
        best, sources.canvas_config, sources.images_dir, sources.photos_dir, sources.warnings
    )
    if canvas is None:
        raise InputError(f"node {node!r}: its photo {best.path} cannot be read.")
    image = canvas.copy()
    made = Frame(image, node, t, best.path)
    for name in present:
        cached = layers.get(name)
        if cached is None:
            made.missing.append(name)
            continue
        apply_layer(image, cached.layer, sources.objects[name].setting.config.blend)
        made.objects.append(cached.record)
    return made


def caption_of(made: Frame) -> str:
    shown = ", ".join(entry["object"] for entry in made.objects) or "no object"
    missing = f" (no room: {', '.join(made.missing)})" if made.missing else ""
    return ascii_text(f"t={made.t} {made.node}: {shown}{missing}")


def write_sheet(frames: Sequence[Frame], output: Path, header: str) -> Path:
    """Every frame as a captioned tile, three to a row, under ``header``."""
    import cv2

    tiles = []
    for made in frames:
        height = round(_SHEET_TILE * made.image.shape[0] / made.image.shape[1])
        tile = cv2.resize(made.image, (_SHEET_TILE, height), interpolation=cv2.INTER_AREA)
        tiles.append(_captioned(tile, caption_of(made)))
    width = min(3, len(tiles)) * (_SHEET_TILE + 8) - 8
    return write_image(output, tile_grid(tiles, fitted(header, width, 0.6), _SHEET_TILE, 3))


def _captioned(tile: np.ndarray, text: str) -> np.ndarray:
    """``tile`` over a caption strip holding ``text``, cut to what fits its width."""
    return captioned(tile, fitted(text, tile.shape[1] - 12, 0.5), _CAPTION_HEIGHT, (6, 18), 0.5)


def animation_frames(frames: Sequence[Frame]) -> list[np.ndarray]:
    """The frames scaled to at most MAX_GIF_WIDTH wide, each over its caption (RGB)."""
    import cv2

    pictures = []
    for made in frames:
        width = min(MAX_GIF_WIDTH, made.image.shape[1])
        height = round(width * made.image.shape[0] / made.image.shape[1])
        small = cv2.resize(made.image, (width, height), interpolation=cv2.INTER_AREA)
        pictures.append(cv2.cvtColor(_captioned(small, caption_of(made)), cv2.COLOR_BGR2RGB))
    return pictures


def write_gif(pictures: Sequence[np.ndarray], output: Path, fps: float) -> Path:
    """An endlessly looping GIF of the RGB ``pictures`` (Pillow; an octree palette of 256 colours
    per frame, no dithering, so the same frames give the same bytes)."""
    import io

    from PIL import Image

    images = [
        Image.fromarray(p).quantize(
            colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE
        )
        for p in pictures
    ]
    buffer = io.BytesIO()
    images[0].save(
        buffer,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=round(1000 / fps),
        loop=0,
        optimize=False,
    )
    return write_bytes(output, buffer.getvalue())


def write_mp4(pictures: Sequence[np.ndarray], output: Path, fps: float) -> Path:
    """An H.264 MP4 of the RGB ``pictures`` (imageio with its ffmpeg plugin)."""
    import tempfile

    try:
        import imageio.v3 as iio
    except ImportError:
        raise StageUnavailable(
            "--mp4 needs imageio with ffmpeg (pip install 'imageio[ffmpeg]'); or write a GIF "
            "with --gif, which needs nothing more."
        ) from None
    with tempfile.TemporaryDirectory(prefix="real2sim-mp4-") as folder:
        target = Path(folder) / "render.mp4"
        even = [p[: p.shape[0] // 2 * 2, : p.shape[1] // 2 * 2] for p in pictures]
        try:
            iio.imwrite(target, even, fps=fps, codec="libx264")
        except Exception as error:  # the plugin raises many kinds when ffmpeg is missing
            raise StageUnavailable(
                f"--mp4: imageio could not write an MP4 ({type(error).__name__}); install "
                "ffmpeg for it (pip install 'imageio[ffmpeg]'), or use --gif."
            ) from None
        return write_bytes(output, target.read_bytes())
