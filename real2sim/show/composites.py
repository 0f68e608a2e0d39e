"""The contact sheet of a compositing run: every composite with its object's box and where the
object came from (``real2sim show composites.json``)."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import documents
from real2sim.errors import DocumentError, InputError
from real2sim.imaging import ascii_text, captioned, missing_tile, tile_grid, write_image
from real2sim.show.views import fitted

if TYPE_CHECKING:
    import numpy as np

_TILE_WIDTH = 360
_CAPTION_HEIGHT = 24
_CAPTION_SCALE = 0.42
_BOX_COLOUR = (0, 200, 255)  # BGR orange, visible on most photos


def draw_contact_sheet(
    composites: Mapping[str, Any] | str | os.PathLike[str],
    output: Path,
    dataset_dir: Path | None = None,
    columns: int = 4,
) -> Path:
    """A contact sheet of the composites (PNG at ``output``): each composite with its object's
    box, captioned with its node and where the object came from, under a header.

    ``composites`` is a real2sim/composites document or the path of one (its folder is then
    the dataset folder); ``dataset_dir`` is the folder its ``images/`` paths are relative to,
    needed when a document is passed in memory. Raises InputError when the images are not
    there, DocumentError for another kind of document.
    """
    document, folder = _composites_document(composites, dataset_dir)
    records = list(document.get("composites") or [])
    if not records:
        raise InputError("the composites document lists no composites; nothing to draw.")
    tiles = [_tile(folder, record) for record in records]
    skipped = len(document.get("skipped") or [])
    header = (
        f"{document.get('object')}: {len(records)} composites, "
        f"{len({r['node'] for r in records})} nodes, {skipped} views skipped, "
        f"blend {records[0].get('blend')}"
    )
    width = min(columns, len(tiles)) * (_TILE_WIDTH + 8) - 8
    header = fitted(header, width, 0.6)
    return write_image(Path(output), tile_grid(tiles, header, _TILE_WIDTH, columns))


def _composites_document(
    composites: Mapping[str, Any] | str | os.PathLike[str], dataset_dir: Path | None
) -> tuple[dict[str, Any], Path]:
    """The composites document and the folder its ``images/`` paths are relative to."""
    # Imported here: real2sim.composite re-exports draw_contact_sheet, so importing it at the
    # top of this module would make the two modules import each other.
    from real2sim.composite.stage import KIND

    if isinstance(composites, (str, os.PathLike)):
        path = Path(composites)
        return documents.read_document(path, expected=KIND), dataset_dir or path.parent
    document = dict(composites)
    if document.get("format") != documents.FORMAT_PREFIX + KIND:
        raise DocumentError(
            f"the contact sheet needs a {documents.FORMAT_PREFIX}{KIND} document, got "
            f"{document.get('format')!r}."
        )
    if dataset_dir is None:
        raise InputError(
            "draw_contact_sheet: pass dataset_dir (the folder of composites.json) with a "
            "document given in memory, or pass the composites.json path."
        )
    return document, Path(dataset_dir)


def _tile(folder: Path, record: Mapping[str, Any]) -> np.ndarray:
    """One composite shrunk to the tile width with its object's box, over its caption."""
    import cv2

    pixels = cv2.imread(str(folder / record["image"]), cv2.IMREAD_COLOR)
    height = round(_TILE_WIDTH * record["height"] / record["width"])
    if pixels is None:
        tile = missing_tile(_TILE_WIDTH, height, ascii_text(f"missing: {record['image']}")[:44])
    else:
        scale = _TILE_WIDTH / pixels.shape[1]
        tile = cv2.resize(pixels, (_TILE_WIDTH, height), interpolation=cv2.INTER_AREA)
        x1, y1, x2, y2 = (round(v * scale) for v in record["box"])
        cv2.rectangle(tile, (x1 - 1, y1 - 1), (x2, y2), _BOX_COLOUR, 1, cv2.LINE_AA)
    support = (record.get("placement") or {}).get("support")
    where = support["class"] if support else "lower part"
    score = record.get("plausibility")
    scored = f", p {score:.2f}" if isinstance(score, (int, float)) else ""
    text = f"{record['id']} on {where} ({record['source']['kind']}{scored})"
    fitted_text = fitted(text, _TILE_WIDTH - 10, _CAPTION_SCALE)
    return captioned(tile, fitted_text, _CAPTION_HEIGHT, (5, 16), _CAPTION_SCALE)
