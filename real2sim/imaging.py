"""Image helpers every stage shares: Pillow's own opener, upright reads, atomic image writes,
safe file names, OpenCV captions and the tile grid of contact sheets.

OpenCV and numpy are imported inside the functions, so importing this module costs nothing.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import documents, writing
from real2sim.errors import InputError, Real2SimError

if TYPE_CHECKING:
    import numpy as np
    from PIL import Image

JPEG_QUALITY = 95
"""Quality of every JPEG real2sim writes (OpenCV's own default, so older files stay equal)."""

_UNSAFE_IN_NAMES = re.compile(r"[^0-9A-Za-z._-]+")


def pillow_open() -> Callable[..., Image.Image]:
    """Pillow's own ``Image.open``. Importing ultralytics replaces it with a wrapper that, on an
    unidentified file, pip-installs a HEIF plugin: real2sim must only read, never install."""
    from PIL import Image

    opener = Image.open
    if getattr(opener, "__module__", "").startswith("ultralytics"):
        from ultralytics.utils import patches

        opener = patches._image_open
    return opener


def read_upright(path: Path, what: str) -> np.ndarray:
    """A photo as BGR (or BGRA when it has alpha) uint8, turned upright by its EXIF
    orientation. Raises InputError naming ``what`` and the file when it cannot be read."""
    import numpy as np
    from PIL import ImageOps

    try:
        with pillow_open()(path) as opened:
            image = ImageOps.exif_transpose(opened)
            image.load()
    except FileNotFoundError:
        raise InputError(f"{what} {path}: no such file. Check the path.") from None
    except Exception as error:  # Pillow raises many kinds for a file it cannot decode
        raise InputError(
            f"{what} {path}: cannot be read as an image ({type(error).__name__}: {error}). "
            "Use a PNG or JPEG file."
        ) from None
    if image.mode in ("RGBA", "LA", "PA") or image.info.get("transparency") is not None:
        pixels = np.asarray(image.convert("RGBA"))
        return np.ascontiguousarray(pixels[:, :, [2, 1, 0, 3]])
    pixels = np.asarray(image.convert("RGB"))
    return np.ascontiguousarray(pixels[:, :, ::-1])


def write_bytes(path: Path, data: bytes) -> Path:
    """``data`` written atomically to ``path``; a full disk, a read-only folder or a name too
    long is one WorkspaceError naming ``path``."""
    try:
        with documents.atomic_writer(path, "wb") as handle:
            handle.write(data)
    except OSError as error:
        raise writing.cannot_write(path, error) from None
    return path


def write_text(path: Path, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))


def write_image(path: Path, image: np.ndarray) -> Path:
    """``image`` (BGR/BGRA uint8) encoded by ``path``'s suffix (PNG without one; JPEG at
    JPEG_QUALITY) and written atomically."""
    import cv2

    suffix = path.suffix.lower() or ".png"
    options = [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY] if suffix in (".jpg", ".jpeg") else []
    try:
        ok, encoded = cv2.imencode(suffix, image, options)
    except cv2.error:
        ok = False
    if not ok:
        raise InputError(f"{path}: OpenCV cannot write this image type; use .png or .jpg.")
    return write_bytes(path, encoded.tobytes())


def slug(text: str, fallback: str = "node") -> str:
    """``text`` as a file name: runs of anything but letters, digits, ``._-`` become ``_``."""
    return _UNSAFE_IN_NAMES.sub("_", text).strip("._") or fallback


def ascii_text(text: str) -> str:
    """``text`` with non-ASCII letters as ``?``: OpenCV's built-in Hershey fonts (no font
    files to download) draw ASCII only."""
    return text.encode("ascii", "replace").decode("ascii")


def put_caption(
    canvas: np.ndarray,
    text: str,
    origin: tuple[int, int],
    scale: float,
    colour: tuple[int, int, int] = (0, 0, 0),
) -> None:
    """One line of ASCII text in OpenCV's plain font, anti-aliased."""
    import cv2

    cv2.putText(
        canvas,
        ascii_text(text),
        origin,
        cv2.FONT_HERSHEY_SIMPLEX,
        scale,
        colour,
        1,
        cv2.LINE_AA,
    )


def missing_tile(width: int, height: int, text: str) -> np.ndarray:
    """A grey tile saying which image could not be read."""
    import numpy as np

    tile = np.full((height, width, 3), 96, dtype=np.uint8)
    put_caption(tile, text, (8, height // 2), 0.45, (255, 255, 255))
    return tile


def captioned(
    tile: np.ndarray, text: str, height: int, origin: tuple[int, int], scale: float
) -> np.ndarray:
    """``tile`` above a white strip of ``height`` pixels holding ``text``."""
    import numpy as np

    caption = np.full((height, tile.shape[1], 3), 255, dtype=np.uint8)
    put_caption(caption, text, origin, scale)
    return np.vstack([tile, caption])


def tile_grid(
    tiles: Sequence[Any],
    header: str,
    tile_width: int,
    columns: int,
    gap: int = 8,
    header_height: int = 40,
) -> np.ndarray:
    """Tiles of ``tile_width`` pixels, ``columns`` to a row, on a light grey sheet under a
    one-line ``header``: the layout of every contact sheet real2sim draws."""
    import math

    import numpy as np

    if not tiles:
        raise Real2SimError("tile_grid: no tiles to lay out.")
    columns = max(1, min(columns, len(tiles)))
    rows = math.ceil(len(tiles) / columns)
    row_height = max(tile.shape[0] for tile in tiles)
    sheet_width = columns * tile_width + (columns + 1) * gap
    sheet_height = header_height + rows * row_height + (rows + 1) * gap
    sheet = np.full((sheet_height, sheet_width, 3), 235, dtype=np.uint8)
    put_caption(sheet, header, (gap, 27), 0.6)
    for index, tile in enumerate(tiles):
        row, column = divmod(index, columns)
        top = header_height + gap + row * (row_height + gap)
        left = gap + column * (tile_width + gap)
        sheet[top : top + tile.shape[0], left : left + tile.shape[1]] = tile
    return sheet
