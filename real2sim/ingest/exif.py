"""EXIF summary of a photo: when, with which camera, at what focal length, which way up."""

from __future__ import annotations

import math
import re
from typing import Any

from PIL import ExifTags, Image

_EXIF_DATETIME = re.compile(r"^(\d{4}):(\d{2}):(\d{2})[ T](\d{2}):(\d{2}):(\d{2})")
_EXIF_OFFSET = re.compile(r"^[+-]\d{2}:\d{2}$")


def exif_summary(image: Image.Image) -> dict[str, Any]:
    """The EXIF fields a capture records; None where absent or unreadable."""
    summary: dict[str, Any] = {
        "datetime_original": None,
        "make": None,
        "model": None,
        "focal_length_mm": None,
        "focal_length_35mm": None,
        "orientation": None,
    }
    try:
        base = image.getexif()
        sub = base.get_ifd(ExifTags.IFD.Exif)
    except Exception:
        # Camera firmware writes malformed EXIF often enough, and the pixels are still good:
        # damaged EXIF reads as absent (no warning, so that a re-run that reuses the record
        # writes the same document).
        return summary

    def tag(number: int) -> Any:
        return sub.get(number, base.get(number))

    summary["datetime_original"] = _iso_datetime(
        tag(ExifTags.Base.DateTimeOriginal), tag(ExifTags.Base.OffsetTimeOriginal)
    )
    summary["make"] = _text(base.get(ExifTags.Base.Make))
    summary["model"] = _text(base.get(ExifTags.Base.Model))
    summary["focal_length_mm"] = _positive_number(tag(ExifTags.Base.FocalLength))
    focal_35 = _positive_number(tag(ExifTags.Base.FocalLengthIn35mmFilm))
    summary["focal_length_35mm"] = None if focal_35 is None else round(focal_35)
    orientation = base.get(ExifTags.Base.Orientation)
    if isinstance(orientation, int) and 1 <= orientation <= 8:
        summary["orientation"] = orientation
    return summary


def _text(value: Any) -> str | None:
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if not isinstance(value, str):
        return None
    value = value.replace("\x00", " ").strip()
    return value or None


def _positive_number(value: Any) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError, ZeroDivisionError):
        return None
    return round(number, 4) if math.isfinite(number) and number > 0 else None


def _iso_datetime(value: Any, offset: Any) -> str | None:
    """EXIF "2024:05:01 10:00:00" -> ISO 8601 "2024-05-01T10:00:00" (plus the offset if given)."""
    match = _EXIF_DATETIME.match(_text(value) or "")
    if match is None or match.group(1) == "0000":
        return None
    year, month, day, hour, minute, second = match.groups()
    result = f"{year}-{month}-{day}T{hour}:{minute}:{second}"
    zone = _text(offset)
    return result + zone if zone and _EXIF_OFFSET.match(zone) else result
