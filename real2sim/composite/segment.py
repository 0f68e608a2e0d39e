"""Cutting an object out of a picture: OpenCV GrabCut from a rectangle, or the picture's alpha."""

from __future__ import annotations

from typing import TYPE_CHECKING

from real2sim.composite.appearance import lab_stats

if TYPE_CHECKING:
    import numpy as np

# GrabCut works on crops of at most this many pixels on the long side (it is O(pixels)).
_GRABCUT_SIZE = 480
# Cutouts are kept at most this big (long side, pixels); pastes are far smaller.
_MAX_CUTOUT_SIDE = 1024


def _clean_mask(mask: np.ndarray) -> np.ndarray:
    """The largest connected region of a binary mask (0/255), its holes filled."""
    import cv2
    import numpy as np

    count, labels, stats, _ = cv2.connectedComponentsWithStats(
        (mask > 0).astype(np.uint8), connectivity=8
    )
    if count <= 1:
        return np.zeros_like(mask)
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    region = np.where(labels == largest, 255, 0).astype(np.uint8)
    # Fill holes: everything not reachable from the border through background is the object.
    padded = cv2.copyMakeBorder(255 - region, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=255)
    flood = np.zeros((padded.shape[0] + 2, padded.shape[1] + 2), np.uint8)
    cv2.floodFill(padded, flood, (0, 0), 0)
    holes = padded[1:-1, 1:-1]
    return np.maximum(region, holes)


def grabcut(
    image: np.ndarray, rect: tuple[int, int, int, int], seed: int = 0, core: bool = False
) -> np.ndarray:
    """The object inside ``rect`` (x, y, width, height) of a BGR image, as a 0/255 mask.

    OpenCV's GrabCut (``cv2.grabCut``, five iterations) with outside the rectangle background
    and inside it probably foreground; with ``core``, an ellipse at the rectangle's centre
    (30% of its width, 50% of its height) is certainly foreground, which keeps GrabCut from
    losing a transparent or low-contrast object (a water bottle) in a detection box. It runs on
    a copy at most 480 pixels on its long side; the mask is brought back to full size and
    cleaned to its largest region with holes filled. GrabCut seeds its colour models with
    k-means, which draws from OpenCV's global generator: that is seeded with ``seed`` first,
    so the mask is reproducible.
    """
    import cv2
    import numpy as np

    height, width = image.shape[:2]
    factor = min(1.0, _GRABCUT_SIZE / max(height, width))
    small = image[:, :, :3]
    if factor < 1.0:
        size = (max(1, round(width * factor)), max(1, round(height * factor)))
        small = cv2.resize(small, size, interpolation=cv2.INTER_AREA)
    sh, sw = small.shape[:2]
    x1 = min(max(round(rect[0] * factor), 0), sw - 2)
    y1 = min(max(round(rect[1] * factor), 0), sh - 2)
    x2 = max(x1 + 2, min(round((rect[0] + rect[2]) * factor), sw))
    y2 = max(y1 + 2, min(round((rect[1] + rect[3]) * factor), sh))
    mask = np.full((sh, sw), cv2.GC_BGD, np.uint8)
    mask[y1:y2, x1:x2] = cv2.GC_PR_FGD
    if core:
        centre = (round((x1 + x2 - 1) / 2), round((y1 + y2 - 1) / 2))
        axes = (max(1, round(0.15 * (x2 - x1))), max(1, round(0.25 * (y2 - y1))))
        cv2.ellipse(mask, centre, axes, 0, 0, 360, int(cv2.GC_FGD), -1)
    background = np.zeros((1, 65), np.float64)
    foreground = np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(int(seed) & 0x7FFFFFFF)
    cv2.grabCut(
        np.ascontiguousarray(small),
        mask,
        (x1, y1, x2 - x1, y2 - y1),
        background,
        foreground,
        5,
        cv2.GC_INIT_WITH_MASK,
    )
    found: np.ndarray = np.where((mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD), 255, 0)
    found = found.astype(np.uint8)
    if factor < 1.0:
        found = cv2.resize(found, (width, height), interpolation=cv2.INTER_LINEAR)
        found = np.where(found >= 128, 255, 0).astype(np.uint8)
    return _clean_mask(found)


def has_alpha(pixels: np.ndarray) -> bool:
    """Whether a picture has an alpha channel that hides some of it."""
    return pixels.ndim == 3 and pixels.shape[2] == 4 and int(pixels[:, :, 3].min()) < 250


def cutout_from_alpha(pixels: np.ndarray) -> np.ndarray | None:
    """An RGBA picture cropped to its visible part (alpha >= 8), or None if none is."""
    import cv2

    alpha = pixels[:, :, 3]
    x, y, w, h = cv2.boundingRect((alpha >= 8).astype("uint8"))
    if w == 0 or h == 0:
        return None
    return _limit_size(pixels[y : y + h, x : x + w].copy())


def _limit_size(pixels: np.ndarray) -> np.ndarray:
    import cv2

    height, width = pixels.shape[:2]
    if max(height, width) <= _MAX_CUTOUT_SIDE:
        return pixels
    factor = _MAX_CUTOUT_SIDE / max(height, width)
    size = (max(1, round(width * factor)), max(1, round(height * factor)))
    return cv2.resize(pixels, size, interpolation=cv2.INTER_AREA)


def segment(
    image: np.ndarray, rect: tuple[int, int, int, int], seed: int, tight: bool
) -> tuple[np.ndarray, tuple[float, float, float, float], float] | None:
    """GrabCut ``rect`` of a BGR photo: (BGRA cutout, LAB context, foreground share of the
    rectangle), or None when GrabCut found almost nothing or everything, or, for a ``tight``
    rectangle (a detection box, --box), an object much smaller than it (a part of it)."""
    import cv2
    import numpy as np

    mask = grabcut(image, rect, seed, core=tight)
    x, y, w, h = rect
    share = float((mask[y : y + h, x : x + w] > 0).mean()) if w and h else 0.0
    if share < 0.05 or share > 0.995:
        return None
    bx, by, bw, bh = cv2.boundingRect(mask)
    if tight and (bw < 0.5 * w or bh < 0.75 * h):
        return None
    ring = cv2.dilate(mask, np.ones((9, 9), np.uint8)) == 0
    mean_l, mean_a, mean_b, std_l = lab_stats(image, ring)
    bgra = np.dstack([image[:, :, :3], mask])[by : by + bh, bx : bx + bw]
    return _limit_size(np.ascontiguousarray(bgra)), (mean_l, mean_a, mean_b, std_l), share
