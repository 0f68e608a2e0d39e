"""The cutout as it is pasted: flipped, rotated and scaled, resampled premultiplied by alpha."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np


def transform(pixels: np.ndarray, size: int, angle: float, flip: bool) -> np.ndarray:
    """The cutout flipped, rotated by ``angle`` degrees and scaled so that its longest side
    (before rotation) is ``size`` pixels; colour is resampled premultiplied by alpha, so no
    dark or light fringe comes from the pixels around the object."""
    import cv2
    import numpy as np

    image = pixels[:, ::-1] if flip else pixels
    height, width = image.shape[:2]
    factor = size / max(height, width)
    alpha = image[:, :, 3:4].astype(np.float32) / 255.0
    premultiplied = np.concatenate([image[:, :, :3].astype(np.float32) * alpha, alpha], axis=2)
    new_w, new_h = max(1, round(width * factor)), max(1, round(height * factor))
    interpolation = cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR
    resized = cv2.resize(premultiplied, (new_w, new_h), interpolation=interpolation)
    if resized.ndim == 2:  # pragma: no cover - a 1x1 image loses its channel axis
        resized = resized[:, :, None]
    if abs(angle) > 1e-6:
        resized = _rotate(resized, angle)
    alpha_out = np.clip(resized[:, :, 3], 0.0, 1.0)
    colour = resized[:, :, :3] / np.maximum(alpha_out[:, :, None], 1e-6)
    colour = np.where(alpha_out[:, :, None] > 1e-4, colour, 0.0)
    result = np.dstack([np.clip(colour, 0, 255), alpha_out * 255.0])
    result = np.rint(result).astype(np.uint8)
    # Crop to what is visible.
    x, y, w, h = cv2.boundingRect((result[:, :, 3] >= 8).astype(np.uint8))
    if w == 0 or h == 0:
        return result
    return np.ascontiguousarray(result[y : y + h, x : x + w])


def _rotate(premultiplied: np.ndarray, angle: float) -> np.ndarray:
    """A premultiplied picture rotated by ``angle`` degrees on a canvas that holds all of it."""
    import cv2

    new_h, new_w = premultiplied.shape[:2]
    radians = math.radians(angle)
    cos, sin = abs(math.cos(radians)), abs(math.sin(radians))
    out_w = math.ceil(new_w * cos + new_h * sin) + 2
    out_h = math.ceil(new_w * sin + new_h * cos) + 2
    matrix = cv2.getRotationMatrix2D((new_w / 2, new_h / 2), angle, 1.0)
    matrix[0, 2] += out_w / 2 - new_w / 2
    matrix[1, 2] += out_h / 2 - new_h / 2
    return cv2.warpAffine(
        premultiplied,
        matrix,
        (out_w, out_h),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(0, 0, 0, 0),
    )
