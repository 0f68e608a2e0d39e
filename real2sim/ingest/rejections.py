"""Why a file or node was rejected, what the user can do about it, and the rejection entry."""

from __future__ import annotations

from collections.abc import Mapping
from enum import StrEnum
from typing import Any


class Reason(StrEnum):
    """Why a file or node was rejected (the ``reason`` of ``rejected`` entries).

    A duplicate's reason is ``"duplicate of <kept path>"``, which is not a member.
    """

    EMPTY_FILE = "empty file"
    TRUNCATED = "truncated"
    CORRUPT = "corrupt"
    NOT_AN_IMAGE = "not an image"
    DECOMPRESSION_BOMB = "decompression bomb"
    UNREADABLE = "unreadable"
    UNSUPPORTED_FORMAT = "unsupported format"
    EMPTY_NODE_FOLDER = "empty node folder"


DUPLICATE_PREFIX = "duplicate of "

# What the user can do about each reason; the end of each rejection's warning.
ADVICE: dict[str, str] = {
    Reason.EMPTY_FILE: "Copy the photo again from the camera or phone, or delete the file.",
    Reason.TRUNCATED: "The file ends early (an interrupted copy or download); copy it again.",
    Reason.CORRUPT: "The image data is damaged; copy it again or delete it.",
    Reason.NOT_AN_IMAGE: "Move it out of the photo folder if it does not belong there.",
    Reason.DECOMPRESSION_BOMB: (
        "It has more pixels than Pillow's safety limit (PIL.Image.MAX_IMAGE_PIXELS); "
        "downscale it if it is a genuine photo."
    ),
    Reason.UNREADABLE: "Check the file's permissions, link target or name.",
    Reason.UNSUPPORTED_FORMAT: "Convert it to JPEG or PNG.",
    Reason.EMPTY_NODE_FOLDER: "Add photos of that location, or remove the node.",
    DUPLICATE_PREFIX: "The same photo is in the capture twice; delete one copy.",
}

# Rejections that depend only on the file's bytes, so an unchanged file keeps its rejection on
# a re-run without being read. "unreadable" is always checked again (permissions change without
# touching mtime), "unsupported format" once pillow-heif has been installed.
REUSABLE_REJECTIONS = frozenset(
    {Reason.TRUNCATED, Reason.CORRUPT, Reason.NOT_AN_IMAGE, Reason.DECOMPRESSION_BOMB}
)


def rejection_entry(
    path: str | None,
    node: str | None,
    reason: str,
    detail: str,
    *,
    size: int | None = None,
    mtime_ns: int | None = None,
    sha256: str | None = None,
) -> dict[str, Any]:
    """One entry of the capture document's ``rejected``."""
    return {
        "path": path,
        "node": node,
        "reason": str(reason),
        "detail": detail,
        "bytes": size,
        "mtime_ns": mtime_ns,
        "sha256": sha256,
    }


def warning_for(entry: Mapping[str, Any]) -> str:
    """The warning a rejection gives: where, why, and what to do."""
    reason = entry["reason"]
    advice = ADVICE[DUPLICATE_PREFIX if reason.startswith(DUPLICATE_PREFIX) else reason]
    where = entry["path"] if entry["path"] is not None else f"node {entry['node']!r}"
    return f"{where}: rejected ({reason}): {entry['detail']}. {advice}"
