"""The one way real2sim saves a matplotlib figure: atomically, and byte-identical for the same
drawing (no dates in the metadata, fixed SVG ids)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, cast

from real2sim import documents
from real2sim.errors import InputError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

IMAGE_FORMATS: dict[str, str] = {".png": "png", ".svg": "svg", ".pdf": "pdf"}
"""The image formats drawings are written in, by file suffix."""

DPI = 150
FIGURE_SIZE = (10.0, 7.5)  # inches

_NO_DATES = {"png": {}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}


def image_format_of(output: Path) -> str:
    """The format named by ``output``'s suffix; InputError naming the accepted ones otherwise."""
    image_format = IMAGE_FORMATS.get(output.suffix.lower())
    if image_format is None:
        raise InputError(
            f"{output}: cannot write a {output.suffix or 'suffix-less'!r} image; "
            f"name the output with one of {', '.join(IMAGE_FORMATS)}."
        )
    return image_format


def save_figure(
    figure: Figure,
    output: Path,
    image_format: str = "png",
    dpi: float = DPI,
    tight: bool = True,
) -> Path:
    """Write ``figure`` to ``output`` atomically, with the same bytes for the same drawing."""
    import matplotlib

    with (
        matplotlib.rc_context({"svg.hashsalt": "real2sim"}),
        documents.atomic_writer(output, "wb") as handle,
    ):
        figure.savefig(
            cast("BinaryIO", handle),
            format=image_format,
            dpi=dpi,
            bbox_inches="tight" if tight else None,
            metadata=_NO_DATES[image_format],
        )
    return output
