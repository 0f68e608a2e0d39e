"""Box arithmetic of compositing (x1, y1, x2, y2 in pixels) and how boxes are rounded in records."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

BOX_DECIMALS = 2
"""Decimals of a detection box copied into a record (a support, a capture cutout's source)."""
NORMALISED_DECIMALS = 6
"""Decimals of a box as fractions of the image size (YOLO labels, ``box_normalised``)."""


def box_iou(a: Sequence[float], b: Sequence[float]) -> float:
    """Intersection over union of two x1, y1, x2, y2 boxes."""
    inter = intersection(a, b)
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def intersection(a: Sequence[float], b: Sequence[float]) -> float:
    """The area two x1, y1, x2, y2 boxes share (0 when they do not overlap)."""
    width = min(a[2], b[2]) - max(a[0], b[0])
    height = min(a[3], b[3]) - max(a[1], b[1])
    return max(0.0, width) * max(0.0, height)


def round_box(box: Iterable[float]) -> list[float]:
    return [round(float(v), BOX_DECIMALS) for v in box]
