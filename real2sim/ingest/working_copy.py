"""Working copies: their size and scale, their 8-bit pixels and bytes, their one atomic write."""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING

from PIL import Image

from real2sim import documents
from real2sim.errors import InputError
from real2sim.imaging import JPEG_QUALITY

if TYPE_CHECKING:
    import numpy as np

# Working copies feed feature matching and detection, so JPEGs keep the detail (JPEG_QUALITY).
_PNG_COMPRESS_LEVEL = 3  # working copies with alpha: quick to write, still compact

SIXTEEN_BIT_MODES = ("I;16", "I;16B", "I;16L", "I;16N")
# 32-bit integer and float pixels: no range that cameras and programs agree on.
STRETCHED_MODES = ("I", "F")


def working_size(width: int, height: int, max_size: int) -> tuple[int, int]:
    """The size of a working copy: long side at most ``max_size``, never upscaled."""
    long_side = max(width, height)
    if long_side <= max_size:
        return width, height
    factor = max_size / long_side
    return max(1, round(width * factor)), max(1, round(height * factor))


def working_scale(width: int, height: int, max_size: int) -> float:
    """The factor from the original's pixels to the working copy's: 1.0, or less when it is
    downscaled."""
    long_side = max(width, height)
    return 1.0 if long_side <= max_size else max_size / long_side


def stretched(image: Image.Image) -> Image.Image:
    """A 32-bit integer (I) or float (F) image as 8-bit greyscale, darkest to brightest.

    Such images have no agreed range (floats may be 0..1, 0..255 or radiance; 32-bit integers
    use any part of theirs), so the darkest finite value becomes 0 and the brightest 255. NaN
    becomes 0 and infinities the extremes; an image of one value becomes black.
    """
    import numpy as np

    values = np.asarray(image, dtype=np.float64)
    finite = np.isfinite(values)
    if not finite.any():
        return Image.fromarray(np.zeros(values.shape, dtype=np.uint8), "L")
    low, high = float(values[finite].min()), float(values[finite].max())
    values = np.nan_to_num(values, nan=low, posinf=high, neginf=low)
    spread = high - low if high > low else 1.0  # one value: all become 0
    return Image.fromarray(_rounded((values - low) * (255.0 / spread)), "L")


def _rounded(values: np.ndarray) -> np.ndarray:
    import numpy as np

    return np.clip(np.rint(values), 0, 255).astype(np.uint8)


def working_pixels(image: Image.Image) -> tuple[Image.Image, str]:
    """8-bit RGB for a JPEG working copy, or RGBA for a PNG one when the image has alpha."""
    if image.mode in SIXTEEN_BIT_MODES:
        import numpy as np

        # 16-bit images: keep the top 8 bits (the full 0..65535 range) rather than clip at 255.
        values = np.asarray(image)
        image = Image.fromarray((values >> 8).astype(np.uint8), "L")
    if image.has_transparency_data:
        return (image if image.mode == "RGBA" else image.convert("RGBA")), "png"
    return (image if image.mode == "RGB" else image.convert("RGB")), "jpg"


def encoded(image: Image.Image, extension: str) -> bytes:
    """``image`` as the bytes of a working copy: PNG for "png", else JPEG at JPEG_QUALITY."""
    buffer = io.BytesIO()
    if extension == "png":
        image.save(buffer, format="PNG", compress_level=_PNG_COMPRESS_LEVEL)
    else:
        image.save(buffer, format="JPEG", quality=JPEG_QUALITY)
    return buffer.getvalue()


def write_working_copy(target: Path, data: bytes) -> bool:
    """Write ``data`` atomically, unless ``target`` already holds exactly these bytes.

    Working copies are named by the original's hash and their own size, so an existing one
    should be this very picture; one whose bytes differ was changed after it was made (or made
    by another Pillow) and is replaced. Returns True when a different file was replaced.
    """
    try:
        existing = _bytes_of(target, len(data))
        if existing == data:
            return False
        with documents.atomic_writer(target, "wb") as handle:
            handle.write(data)
    except OSError as error:
        raise InputError(
            f"{target}: cannot write a working copy ({error.strerror or error}). Check that the "
            "workspace is writable and has free space, or choose another with --workspace."
        ) from None
    return existing is not None


def _bytes_of(path: Path, expected_size: int) -> bytes | None:
    """The bytes of the file at ``path`` (b"" for one of another size), or None if none."""
    try:
        if path.stat().st_size != expected_size:
            return b""
        return path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError:
        return b""  # there, but unreadable (or a folder): replace it, or say why not
