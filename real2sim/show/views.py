"""Drawings of detections: boxes on a photo, a run's previews, a node's contact sheet of its
real and synthetic views, and captions cut to fit."""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim.errors import InputError
from real2sim.imaging import (
    ascii_text,
    captioned,
    missing_tile,
    put_caption,
    slug,
    tile_grid,
    write_image,
)

if TYPE_CHECKING:
    import numpy as np

# BGR colours, one per class by a stable hash of its name.
_PALETTE = (
    (56, 56, 255), (151, 157, 255), (31, 112, 255), (29, 178, 255), (49, 210, 207),
    (10, 249, 72), (23, 204, 146), (134, 219, 61), (52, 147, 26), (187, 212, 0),
    (168, 153, 44), (255, 194, 0), (147, 69, 52), (255, 115, 100), (236, 24, 0),
    (255, 56, 132), (133, 0, 82), (255, 56, 203), (200, 149, 255), (199, 55, 255),
)  # fmt: skip


def _colour(name: str) -> tuple[int, int, int]:
    return _PALETTE[zlib.crc32(name.encode("utf-8")) % len(_PALETTE)]


def draw_detections(
    image: np.ndarray, detections: Iterable[Mapping[str, Any]], scale: float = 1.0
) -> np.ndarray:
    """``image`` (BGR) with each detection's box and "class confidence" label drawn on it;
    boxes are in the pixels of the original photo, ``scale`` maps them onto ``image``."""
    import cv2

    canvas = image.copy()
    height, width = canvas.shape[:2]
    thickness = max(1, round(min(width, height) / 320))
    font_scale = max(0.35, min(width, height) / 1200)
    # Lowest confidence first, so the best boxes are drawn on top.
    for detection in sorted(detections, key=lambda d: d["confidence"]):
        colour = _colour(str(detection["class"]))
        x1, y1, x2, y2 = (round(v * scale) for v in detection["box"])
        cv2.rectangle(canvas, (x1, y1), (x2, y2), colour, thickness, cv2.LINE_AA)
        label = ascii_text(f"{detection['class']} {detection['confidence']:.2f}")
        (text_width, text_height), baseline = cv2.getTextSize(
            label, cv2.FONT_HERSHEY_SIMPLEX, font_scale, 1
        )
        top = y1 - text_height - baseline - 2 if y1 - text_height - baseline - 2 >= 0 else y1
        cv2.rectangle(
            canvas, (x1, top), (x1 + text_width + 4, top + text_height + baseline + 2), colour, -1
        )
        put_caption(canvas, label, (x1 + 2, top + text_height + 1), font_scale, (255, 255, 255))
    return canvas


def preview_name(record: Mapping[str, Any]) -> str:
    """Where an image's preview goes inside ``previews_dir``: ``<node>/<photo stem>-<sha8>.jpg``."""
    stem = Path(str(record["path"])).stem or "image"
    return f"{slug(str(record['node']))}/{slug(stem)}-{str(record['sha256'])[:8]}.jpg"


def write_previews(
    detections: Mapping[str, Any], images_dir: Path, previews_dir: Path
) -> list[Path]:
    """Every image of a detections document, with its boxes drawn, as a JPEG in
    ``previews_dir`` (see :func:`preview_name`); returns the files written."""
    import cv2

    written: list[Path] = []
    for record in detections["images"]:
        pixels = cv2.imread(str(images_dir / record["working_copy"]), cv2.IMREAD_COLOR)
        if pixels is None:
            continue  # the run that made the document already warned about it
        scale = pixels.shape[1] / record["width"]
        canvas = draw_detections(pixels, record["detections"], scale)
        written.append(write_image(previews_dir / preview_name(record), canvas))
    return written


_TILE_WIDTH = 480
_COLUMNS = 3
_GAP = 8
_CAPTION_HEIGHT = 28
_SYNTHETIC_COLOUR = (255, 0, 255)  # BGR magenta: no detector class is drawn in it
_HEADER_SCALE = 0.6


def fitted(text: str, width: int, scale: float) -> str:
    """``text`` (as ASCII) cut, with "...", to what OpenCV's plain font at ``scale`` draws in
    ``width`` pixels."""
    import cv2

    text = ascii_text(text)

    def fits(candidate: str) -> bool:
        return cv2.getTextSize(candidate, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0] <= width

    if fits(text):
        return text
    while text and not fits(text + "..."):
        text = text[:-1]
    return text + "..."


def _view_tile(record: Mapping[str, Any], images_dir: Path) -> np.ndarray:
    """One view of a contact sheet: the working copy with its boxes, over its caption."""
    import cv2

    pixels = cv2.imread(str(images_dir / record["working_copy"]), cv2.IMREAD_COLOR)
    if pixels is None:
        height = round(_TILE_WIDTH * record["height"] / record["width"])
        tile = missing_tile(_TILE_WIDTH, height, f"missing: {record['working_copy']}"[:60])
    else:
        scale = _TILE_WIDTH / record["width"]
        height = max(1, round(record["height"] * scale))
        resized = cv2.resize(pixels, (_TILE_WIDTH, height), interpolation=cv2.INTER_AREA)
        tile = draw_detections(resized, record["detections"], scale)
    count = len(record["detections"])
    text = f"{Path(record['path']).name}: {count} detection{'s' if count != 1 else ''}"
    return captioned(tile, fitted(text, _TILE_WIDTH - 12, 0.5), _CAPTION_HEIGHT, (6, 19), 0.5)


def _synthetic_tile(entry: Mapping[str, Any], images_dir: Path) -> np.ndarray:
    """A composite of the node: its picture with the pasted object's box in magenta and a
    SYNTHETIC mark, over a caption naming the object and the photo it was made from."""
    import cv2

    pixels = cv2.imread(str(images_dir / str(entry.get("working_copy"))), cv2.IMREAD_COLOR)
    width, height = int(entry.get("width") or 640), int(entry.get("height") or 480)
    tile_height = max(1, round(_TILE_WIDTH * height / width))
    if pixels is None:
        tile = missing_tile(_TILE_WIDTH, tile_height, f"missing: {entry.get('path')}"[:60])
    else:
        scale = _TILE_WIDTH / pixels.shape[1]
        tile = cv2.resize(pixels, (_TILE_WIDTH, tile_height), interpolation=cv2.INTER_AREA)
        box = entry.get("box")
        if isinstance(box, list) and len(box) == 4:
            x1, y1, x2, y2 = (round(float(v) * scale) for v in box)
            cv2.rectangle(tile, (x1 - 1, y1 - 1), (x2, y2), _SYNTHETIC_COLOUR, 2, cv2.LINE_AA)
    cv2.rectangle(tile, (0, 0), (104, 22), _SYNTHETIC_COLOUR, -1)
    put_caption(tile, "SYNTHETIC", (6, 16), 0.5, (255, 255, 255))
    source = Path(str(entry.get("source_view") or "")).name
    text = f"synthetic {entry.get('object')}: pasted into {source}"
    return captioned(tile, fitted(text, _TILE_WIDTH - 12, 0.5), _CAPTION_HEIGHT, (6, 19), 0.5)


def _synthetic_entries(graph: Mapping[str, Any] | None, node: str) -> list[Mapping[str, Any]]:
    """The node's synthetic views (composites) in a scene graph's data."""
    if graph is None:
        return []
    for entry in graph.get("nodes") or ():
        if str(entry.get("id")) == node:
            images = entry.get("images") or []
            return [i for i in images if isinstance(i, Mapping) and i.get("synthetic")]
    return []


def draw_node_views(
    detections: Mapping[str, Any],
    images_dir: Path,
    node: str,
    output: Path,
    graph: Mapping[str, Any] | None = None,
) -> Path:
    """A contact sheet of ``node``'s views with their detections, written to ``output`` (PNG).

    One tile per image (the working copy with its boxes and a caption), three to a row, under
    a header naming the node and how many detections of each class its real views hold. With
    ``graph`` (a scene graph's data), the node's composites follow, each marked SYNTHETIC with
    the pasted object's box. Raises InputError for a node that has no images in ``detections``.
    """
    # Here, not at the top: real2sim.tag imports this module to re-export its drawings.
    from real2sim.tag.nodes import node_object_stats

    records = [record for record in detections["images"] if record["node"] == node]
    if not records:
        nodes = sorted({str(record["node"]) for record in detections["images"]})
        raise InputError(
            f"node {node!r} has no tagged images in this detections document (nodes with "
            f"images: {', '.join(nodes) or 'none'})."
        )
    tiles = [_view_tile(record, images_dir) for record in records]
    synthetic = _synthetic_entries(graph, node)
    tiles += [_synthetic_tile(entry, images_dir) for entry in synthetic]
    stats = node_object_stats(record["detections"] for record in records)
    seen = ", ".join(f"{name} x{entry['detections']}" for name, entry in stats.items())
    pasted = f", {len(synthetic)} synthetic" if synthetic else ""
    header = f"node {node}: {len(records)} views{pasted}; detections: {seen or 'none'}"
    columns = min(_COLUMNS, len(tiles))
    sheet_width = columns * _TILE_WIDTH + (columns + 1) * _GAP
    header = fitted(header, sheet_width - 2 * _GAP, _HEADER_SCALE)
    sheet = tile_grid(tiles, header, _TILE_WIDTH, columns, _GAP)
    return write_image(Path(output), sheet)
