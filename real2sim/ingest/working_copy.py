"""Working copies: their size and scale, their 8-bit pixels, and their one atomic write."""

from __future__ import annotations

from pathlib import Path
from typing import BinaryIO, cast

from PIL import Image

from real2sim import documents
from real2sim.errors import InputError
from real2sim.imaging import JPEG_QUALITY

# Working copies feed feature matching and detection, so JPEGs keep the detail (JPEG_QUALITY).
_PNG_COMPRESS_LEVEL = 3  # working copies with alpha: quick to write, still compact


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


def working_pixels(image: Image.Image) -> tuple[Image.Image, str]:
    """8-bit RGB for a JPEG working copy, or RGBA for a PNG one when the image has alpha."""
    if image.mode in ("I;16", "I;16B", "I;16L", "I;16N", "I", "F"):
        import numpy as np

        # 16-bit and float images: keep the top 8 bits rather than clip everything at 255.
        values = np.asarray(image)
        if image.mode != "F":
            values = np.clip(values, 0, 65535) >> 8
        image = Image.fromarray(np.clip(values, 0, 255).astype(np.uint8), "L")
    if image.has_transparency_data:
        return (image if image.mode == "RGBA" else image.convert("RGBA")), "png"
    return (image if image.mode == "RGB" else image.convert("RGB")), "jpg"


def write_working_copy(target: Path, content: Image.Image | bytes, extension: str) -> None:
    """Write atomically, unless the copy is already there: working copies are named by the
    original's hash and their own size, so an existing one is this very picture."""
    try:
        if target.is_file() and target.stat().st_size > 0:
            return
        with documents.atomic_writer(target, "wb") as raw:
            handle = cast(BinaryIO, raw)
            if isinstance(content, bytes):
                handle.write(content)
            elif extension == "png":
                content.save(handle, format="PNG", compress_level=_PNG_COMPRESS_LEVEL)
            else:
                content.save(handle, format="JPEG", quality=JPEG_QUALITY)
    except OSError as error:
        raise InputError(
            f"{target}: cannot write a working copy ({error.strerror or error}). Check that the "
            "workspace is writable and has free space, or choose another with --workspace."
        ) from None
