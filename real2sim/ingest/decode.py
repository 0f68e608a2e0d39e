"""Decoding one photo (which formats may open, the full decode, why a file does not decode), and
telling whether a working copy is still what decoding made."""

from __future__ import annotations

import io
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from typing import Any

from PIL import Image

from real2sim.imaging import pillow_open
from real2sim.ingest.exif import exif_summary
from real2sim.ingest.rejections import Reason
from real2sim.ingest.working_copy import (
    SIXTEEN_BIT_MODES,
    STRETCHED_MODES,
    encoded,
    stretched,
    working_pixels,
    working_size,
)

# What Pillow may open. A closed list, because some of Pillow's readers hand the file to
# external programs (EPS runs Ghostscript) and others (GIF, ICO, PSD) are not photos.
# MPO (multi-picture JPEG from phones) is opened by the JPEG reader; HEIF needs pillow-heif.
_PHOTO_FORMATS = ("JPEG", "PNG", "WEBP", "AVIF", "HEIF", "TIFF", "BMP")

# Leading bytes of the image formats people photograph in: a file that starts like an image but
# does not decode is "corrupt", anything else that does not decode is "not an image".
_SIGNATURES = (
    b"\xff\xd8\xff",
    b"\x89PNG\r\n\x1a\n",
    b"GIF87a",
    b"GIF89a",
    b"II*\x00",
    b"MM\x00*",
    b"BM",
)
_HEIF_BRANDS = frozenset({b"heic", b"heix", b"heim", b"heis", b"hevc", b"hevx", b"mif1", b"msf1"})

# EXIF orientation -> the transposition that makes the picture upright: the table of
# PIL.ImageOps.exif_transpose. It is applied to the downscaled pixels (cheaper than turning the
# full-size image), with the orientation read from the original, which a resized copy of, say, a
# TIFF no longer carries.
_UPRIGHT = {
    2: Image.Transpose.FLIP_LEFT_RIGHT,
    3: Image.Transpose.ROTATE_180,
    4: Image.Transpose.FLIP_TOP_BOTTOM,
    5: Image.Transpose.TRANSPOSE,
    6: Image.Transpose.ROTATE_270,
    7: Image.Transpose.TRANSVERSE,
    8: Image.Transpose.ROTATE_90,
}


@cache
def photo_formats() -> tuple[str, ...]:
    """The formats of _PHOTO_FORMATS this Pillow can open (its plugins loaded once)."""
    try:  # HEIC/HEIF photos (iPhones) open where the optional pillow-heif plugin is installed
        from pillow_heif import register_heif_opener

        register_heif_opener()
    except ImportError:
        pass
    Image.init()
    return tuple(name for name in _PHOTO_FORMATS if name in Image.OPEN)


@dataclass(frozen=True)
class Decoded:
    """One photo, decoded: what it is, and its working copy's bytes."""

    format: str
    stored_size: tuple[int, int]
    """Width and height as stored, before EXIF orientation."""
    exif: dict[str, Any]
    working: bytes
    """The working copy: the original bytes when they can serve unchanged, else re-encoded."""
    extension: str


def decode_photo(data: bytes, max_size: int) -> Decoded:
    """Decode ``data`` once, fully (which is what finds truncation), and make the working copy.
    Raises whatever Pillow raises for a bad file."""
    image: Image.Image = pillow_open()(io.BytesIO(data), formats=photo_formats())
    image_format = str(image.format)
    stored_size = image.size
    target = working_size(*stored_size, max_size)
    if image_format in ("JPEG", "MPO") and target != stored_size:
        # libjpeg decodes at 1/2, 1/4 or 1/8 scale directly: most of the cost of downscaling.
        image.draft("RGB", target)
    image.load()
    # Read after load(): a PNG may keep its EXIF chunk after the image data.
    exif = exif_summary(image)
    working = stretched(image) if image.mode in STRETCHED_MODES else image
    if working.size != target:
        # Pillow's reduce() (the first, cheap part of a reducing_gap resize) has no 16-bit mode.
        gap = None if working.mode in SIXTEEN_BIT_MODES else 2.0
        working = working.resize(target, Image.Resampling.LANCZOS, reducing_gap=gap)
    if exif["orientation"] in _UPRIGHT:
        working = working.transpose(_UPRIGHT[exif["orientation"]])
    working, extension = working_pixels(working)
    if working is image and target == stored_size and image_format in ("JPEG", "PNG"):
        # Nothing to change: the original bytes are the best working copy (no re-encoding).
        return Decoded(
            image_format, stored_size, exif, data, "jpg" if image_format == "JPEG" else "png"
        )
    return Decoded(image_format, stored_size, exif, encoded(working, extension), extension)


def may_be_original_bytes(record: Mapping[str, Any]) -> bool:
    """Whether decode_photo may have kept the original's bytes as ``record``'s working copy:
    an upright JPEG or PNG small enough, stored as itself (its pixel mode is not recorded)."""
    extension = {"JPEG": ".jpg", "PNG": ".png"}.get(str(record["format"]))
    size = (record["width"], record["height"])
    return (
        extension is not None
        and str(record["working_copy"]).endswith(extension)
        and size == (record["working_width"], record["working_height"])
        and record["exif"]["orientation"] not in _UPRIGHT
    )


def is_whole_picture(data: bytes, size: tuple[int, int]) -> bool:
    """``data`` is a whole JPEG or PNG of ``size``, checked without decoding the pixels (a
    fraction of a millisecond): its header reads, a PNG's chunk checksums all hold, a JPEG
    ends with its end-of-image marker. What finds a working copy cut short or overwritten."""
    try:
        with pillow_open()(io.BytesIO(data), formats=("JPEG", "PNG")) as image:
            if image.size != size:
                return False
            if image.format == "PNG":
                image.verify()  # the CRC of every chunk, the pixel data's included
                return True
    except Exception:  # Pillow raises many kinds for bytes it cannot read
        return False
    return data.endswith(b"\xff\xd9")


def unidentified_reason(data: bytes) -> tuple[Reason, str]:
    """Why no accepted format reads ``data``: another format, a damaged header, or no image."""
    if data[4:8] == b"ftyp" and data[8:12] in _HEIF_BRANDS:
        return Reason.UNSUPPORTED_FORMAT, (
            "a HEIC/HEIF photo; install the pillow-heif plugin (pip install pillow-heif) "
            "to read it, or convert it to JPEG"
        )
    try:
        # Identifies the format from its header only: no pixels of a refused format are decoded.
        other = pillow_open()(io.BytesIO(data))
        description = getattr(other, "format_description", None) or other.format
        return Reason.UNSUPPORTED_FORMAT, f"a {other.format} file ({description})"
    except (Image.DecompressionBombError, Image.DecompressionBombWarning) as error:
        return Reason.DECOMPRESSION_BOMB, str(error)
    except Exception:
        pass  # no format at all, or damaged beyond identification: the signatures decide
    if data.startswith(_SIGNATURES) or (data[:4] == b"RIFF" and data[8:12] == b"WEBP"):
        return Reason.CORRUPT, "it starts like an image file, but its header cannot be read"
    return Reason.NOT_AN_IMAGE, "its content is not an image Pillow can read (whatever its name)"


def decode_failure_reason(data: bytes, error: Exception) -> tuple[Reason, str]:
    """Why an identified image failed to decode: cut short, or otherwise damaged."""
    message = str(error) or type(error).__name__
    if "truncated" in message:  # Pillow: "image file is truncated (N bytes not processed)"
        return Reason.TRUNCATED, message
    # WebP says only "could not create decoder object"; its RIFF header gives the full length.
    if data[:4] == b"RIFF" and int.from_bytes(data[4:8], "little") + 8 > len(data):
        declared = int.from_bytes(data[4:8], "little") + 8
        return Reason.TRUNCATED, f"the file has {len(data)} of the {declared} bytes it declares"
    return Reason.CORRUPT, f"{type(error).__name__}: {message}"
