"""How a pasted object looks: LAB colour statistics and matching, feathered edges, a contact
shadow, alpha or Poisson blending."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np


def lab_stats(
    pixels: np.ndarray, mask: np.ndarray | None = None
) -> tuple[float, float, float, float]:
    """(mean L, mean a, mean b, std L) of BGR ``pixels`` in OpenCV's 8-bit LAB, where ``mask``."""
    import cv2
    import numpy as np

    # Every pixel of a small region, every n-th row and column of a big one (~40k pixels).
    step = max(1, math.isqrt(pixels.shape[0] * pixels.shape[1] // 40_000))
    pixels = pixels[::step, ::step, :3]
    lab = cv2.cvtColor(np.ascontiguousarray(pixels), cv2.COLOR_BGR2LAB)
    lab = lab.reshape(-1, 3).astype(np.float64)
    if mask is not None:
        lab = lab[mask[::step, ::step].reshape(-1)]
    if len(lab) == 0:
        return (128.0, 128.0, 128.0, 1.0)
    mean = lab.mean(axis=0)
    return (float(mean[0]), float(mean[1]), float(mean[2]), float(lab[:, 0].std()) or 1.0)


def match_colour(
    bgr: np.ndarray,
    inside: np.ndarray,
    target: tuple[float, ...],
    reference: tuple[float, ...],
    strength: float,
) -> np.ndarray:
    """``bgr`` with its LAB statistics moved toward the target region's, by ``strength``.

    The change is the difference between the target region and ``reference`` (the lighting
    the object was photographed in, else the object itself): L is shifted by ``strength`` of
    the mean difference and its contrast scaled by the same share of the std ratio; a and b
    are shifted by half of that, so an orange mug stays orange on a grey floor.
    """
    import cv2
    import numpy as np

    if strength <= 0:
        return bgr
    lab = cv2.cvtColor(bgr, cv2.COLOR_BGR2LAB).astype(np.float32)
    own = lab_stats(bgr, inside)
    shift_l = float(np.clip(strength * (target[0] - reference[0]), -40, 40))
    ratio = float(np.clip(target[3] / max(reference[3], 1.0), 0.6, 1.6))
    contrast = 1.0 + strength * 0.5 * (ratio - 1.0)
    lab[:, :, 0] = (lab[:, :, 0] - own[0]) * contrast + own[0] + shift_l
    for channel in (1, 2):
        shift = float(np.clip(0.5 * strength * (target[channel] - reference[channel]), -15, 15))
        lab[:, :, channel] += shift
    lab = np.clip(np.rint(lab), 0, 255).astype(np.uint8)
    return cv2.cvtColor(lab, cv2.COLOR_LAB2BGR)


def feather(alpha: np.ndarray, size: int) -> np.ndarray:
    """A soft edge: the alpha eroded by one pixel (GrabCut edges carry background) and blurred
    by about 1% of the object's size (at least 0.7 pixels)."""
    import cv2
    import numpy as np

    hard: np.ndarray = alpha.astype(np.float32) / 255.0
    if min(alpha.shape) > 6:
        eroded = cv2.erode(hard, np.ones((3, 3), np.uint8))
        if eroded.sum() >= 0.5 * hard.sum():  # not a thin object eroded away
            hard = eroded
    sigma = max(0.7, 0.012 * size)
    return cv2.GaussianBlur(hard, (0, 0), sigma)


SHADOW_STRENGTH = 0.45
"""How much the contact shadow darkens the surface at its centre."""


def shadow_mask(
    alpha: np.ndarray, box: tuple[int, int, int, int], canvas_shape: tuple[int, ...]
) -> tuple[tuple[int, int, int, int], np.ndarray] | None:
    """A soft ellipse under the object's base, as (the region it covers in the canvas, its
    darkening there, 0 to SHADOW_STRENGTH); None for an object with no visible base."""
    import cv2
    import numpy as np

    x1, y1 = box[0], box[1]
    height, width = canvas_shape[:2]
    rows = np.nonzero(alpha.max(axis=1) > 127)[0]
    if len(rows) == 0:
        return None
    last = int(rows[-1])
    bottom = y1 + last
    # The base: the lowest eighth of the object's rows.
    base_rows = alpha[max(0, last - max(1, len(rows) // 8)) : last + 1]
    base_cols = np.nonzero(base_rows.max(axis=0) > 127)[0]
    if len(base_cols) == 0:
        return None
    left, right = x1 + int(base_cols[0]), x1 + int(base_cols[-1])
    half_w = max(2.0, 0.6 * (right - left + 1))
    half_h = max(1.5, 0.18 * (right - left + 1))
    centre = ((left + right) / 2, bottom - 0.3 * half_h)
    pad = math.ceil(half_w + 3 * half_h)
    rx1, ry1 = max(0, math.floor(centre[0] - pad)), max(0, math.floor(centre[1] - pad))
    rx2, ry2 = min(width, math.ceil(centre[0] + pad)), min(height, math.ceil(centre[1] + pad))
    if rx2 <= rx1 or ry2 <= ry1:
        return None
    mask = np.zeros((ry2 - ry1, rx2 - rx1), np.float32)
    cv2.ellipse(
        mask,
        (round((centre[0] - rx1) * 16), round((centre[1] - ry1) * 16)),
        (round(half_w * 16), round(half_h * 16)),
        0,
        0,
        360,
        1.0,
        -1,
        cv2.LINE_AA,
        4,
    )
    soft: np.ndarray = cv2.GaussianBlur(mask, (0, 0), max(1.0, 0.5 * half_h))
    return (rx1, ry1, rx2, ry2), SHADOW_STRENGTH * soft


def darken(canvas: np.ndarray, region: tuple[int, int, int, int], mask: np.ndarray) -> None:
    """Darken ``region`` of ``canvas`` in place by ``mask`` (0: unchanged, 1: black)."""
    import numpy as np

    rx1, ry1, rx2, ry2 = region
    pixels = canvas[ry1:ry2, rx1:rx2].astype(np.float32)
    pixels *= (1.0 - mask)[:, :, None]
    canvas[ry1:ry2, rx1:rx2] = np.clip(np.rint(pixels), 0, 255).astype(np.uint8)


def blend(
    canvas: np.ndarray,
    colour: np.ndarray,
    soft: np.ndarray,
    box: tuple[int, int, int, int],
    mode: str,
) -> None:
    """Paste ``colour`` (BGR) with the soft alpha ``soft`` at ``box``, in place."""
    import numpy as np

    x1, y1, x2, y2 = box
    target = canvas[y1:y2, x1:x2]
    pasted: np.ndarray = colour.astype(np.float32)
    if mode == "poisson":
        cloned = _seamless_clone(canvas, colour, soft, box)
        if cloned is not None:
            pasted = cloned
    a = soft[:, :, None]
    mixed = a * pasted + (1.0 - a) * target.astype(np.float32)
    canvas[y1:y2, x1:x2] = np.clip(np.rint(mixed), 0, 255).astype(np.uint8)


def _seamless_clone(
    canvas: np.ndarray, colour: np.ndarray, soft: np.ndarray, box: tuple[int, int, int, int]
) -> np.ndarray | None:
    """``colour`` gradient-domain blended into ``canvas`` at ``box`` (float32, the box's
    pixels), or None when the visible object is too small for ``cv2.seamlessClone``."""
    import cv2
    import numpy as np

    x1, y1, x2, y2 = box
    height, width = canvas.shape[:2]
    pad = max(6, round(0.15 * max(x2 - x1, y2 - y1)))
    cx1, cy1 = max(0, x1 - pad), max(0, y1 - pad)
    cx2, cy2 = min(width, x2 + pad), min(height, y2 + pad)
    region = canvas[cy1:cy2, cx1:cx2]
    source = region.copy()
    inside: np.ndarray = np.zeros(region.shape[:2], np.uint8)
    ox, oy = x1 - cx1, y1 - cy1
    visible = soft > 0.02
    patch = source[oy : oy + (y2 - y1), ox : ox + (x2 - x1)]
    patch[visible] = colour[visible]
    inside[oy : oy + (y2 - y1), ox : ox + (x2 - x1)][visible] = 255
    inside = cv2.dilate(inside, np.ones((5, 5), np.uint8))
    # seamlessClone needs the mask clear of the image's border.
    inside[:2, :], inside[-2:, :], inside[:, :2], inside[:, -2:] = 0, 0, 0, 0
    bx, by, bw, bh = cv2.boundingRect(inside)
    if bw <= 2 or bh <= 2:
        return None
    # With the centre at the mask box's centre (x + w // 2), seamlessClone puts the
    # source exactly where it is (checked in tests/test_composite.py).
    cloned = cv2.seamlessClone(
        source,
        np.ascontiguousarray(region),
        inside,
        (bx + bw // 2, by + bh // 2),
        cv2.NORMAL_CLONE,
    )
    result: np.ndarray = cloned[oy : oy + (y2 - y1), ox : ox + (x2 - x1)].astype(np.float32)
    return result
