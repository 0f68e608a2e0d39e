"""Where a pasted object goes and how big it is: its support, its size in pixels, its rotated
and scaled picture, a free place for it."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from real2sim.composite.boxes import intersection
from real2sim.composite.config import CompositeConfig
from real2sim.composite.cutouts import Cutout
from real2sim.composite.objects import DEFAULT_OBJECT_SIZE, OBJECT_SIZES, class_name, surface_of
from real2sim.composite.views import View

if TYPE_CHECKING:
    import numpy as np

LOWER_PART = (0.55, 0.98)
"""Without a support, where the object's base goes: this band of the image height."""

NOMINAL_FIELD_OF_VIEW = 60.0
"""Horizontal field of view (degrees) assumed for a camera whose focal length is unknown."""

MIN_OBJECT_PIXELS = 12
"""An object is never pasted with its longest side smaller than this."""

_PLACEMENT_TRIES = 200


@dataclass(frozen=True)
class Placement:
    """Where and how big one paste is, in the pixels of the image pasted into."""

    box: tuple[int, int, int, int]
    """Where the transformed cutout's rectangle goes (x1, y1, x2, y2, exclusive ends)."""
    support: dict[str, Any] | None
    """The detection the object stands on (class, confidence, box), or None."""
    size_from: str
    """"support", "capture", "focal" or "nominal": what set the size."""
    pixels_per_metre: float | None
    size: int
    """The object's longest side in pixels, before rotation."""


def choose_support(view: View, preferences: Sequence[str]) -> dict[str, Any] | None:
    """The detection to stand the object on: the first preferred class the view shows, its
    largest box (ties: the most confident)."""
    for wanted in preferences:
        found = [d for d in view.detections if class_name(d["class"]) == class_name(wanted)]
        if found:
            return max(
                found,
                key=lambda d: (
                    (d["box"][2] - d["box"][0]) * (d["box"][3] - d["box"][1]),
                    d["confidence"],
                ),
            )
    return None


def object_size(
    config: CompositeConfig,
    name: str,
    cutout: Cutout,
    view: View,
    support: Mapping[str, Any] | None,
    canvas_width: int,
    poses: Mapping[str, Any] | None,
    rng: np.random.Generator,
) -> tuple[int, str, float | None]:
    """The object's longest side in canvas pixels, what set it, and pixels per metre."""
    metres = (
        float(config.size)
        if config.size is not None
        else OBJECT_SIZES.get(name, DEFAULT_OBJECT_SIZE)
    )
    scale = canvas_width / view.width if view.width else 1.0
    jitter = float(rng.uniform(0.9, 1.1))
    if support is not None:
        ppm = _ppm_from_support(support, scale)
        size, source = metres * ppm, "support"
    elif cutout.width_fraction is not None and config.size is None:
        ppm, size, source = None, cutout.width_fraction * canvas_width, "capture"
    else:
        focal = _focal_pixels(view, poses)
        source = "focal" if focal is not None else "nominal"
        if focal is None:
            focal = 0.5 * view.width / math.tan(math.radians(NOMINAL_FIELD_OF_VIEW / 2))
        ppm = focal * scale / float(config.distance)
        size = metres * ppm
    return max(MIN_OBJECT_PIXELS, round(size * jitter)), source, ppm


def _ppm_from_support(support: Mapping[str, Any], scale: float) -> float:
    x1, _, x2, _ = support["box"]
    return (x2 - x1) * scale / surface_of(support).width


def _focal_pixels(view: View, poses: Mapping[str, Any] | None) -> float | None:
    """The view's focal length in original pixels, from a poses document, when registered."""
    if not poses:
        return None
    cameras = poses.get("cameras") or {}
    for entry in poses.get("images") or ():
        if entry.get("path") != view.path or not entry.get("registered", True):
            continue
        camera = cameras.get(str(entry.get("camera_id")))
        if not camera or not camera.get("params") or not camera.get("width"):
            return None
        focal = float(camera["params"][0])
        return focal * (view.width or camera["width"]) / float(camera["width"])
    return None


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


def place(
    transformed: np.ndarray,
    view: View,
    support: Mapping[str, Any] | None,
    canvas_shape: tuple[int, int],
    rng: np.random.Generator,
) -> tuple[int, int, int, int] | None:
    """A position for the transformed cutout: its base in the support's surface band (or the
    lower part of the image), the whole of it inside the image, clear of every detection but
    the support. None when no such position is found."""
    height, width = canvas_shape
    obj_h, obj_w = transformed.shape[:2]
    scale_x, scale_y = width / view.width, height / view.height
    margin = 2
    obstacles = [
        [d["box"][0] * scale_x, d["box"][1] * scale_y, d["box"][2] * scale_x, d["box"][3] * scale_y]
        for d in view.detections
        if d is not support
    ]
    if support is not None:
        surface = surface_of(support)
        sx1, sy1, sx2, sy2 = (
            support["box"][0] * scale_x,
            support["box"][1] * scale_y,
            support["box"][2] * scale_x,
            support["box"][3] * scale_y,
        )
        x_range = (max(margin, sx1), min(width - margin, sx2) - obj_w)
        base_range = (sy1 + surface.top * (sy2 - sy1), sy1 + surface.bottom * (sy2 - sy1))
    else:
        x_range = (margin, width - margin - obj_w)
        base_range = (LOWER_PART[0] * height, LOWER_PART[1] * height)
    base_range = (max(base_range[0], margin + obj_h), min(base_range[1], height - margin))
    if x_range[1] < x_range[0] or base_range[1] < base_range[0]:
        return None
    for _ in range(_PLACEMENT_TRIES):
        x = math.floor(rng.uniform(x_range[0], x_range[1] + 1e-9))
        base = math.floor(rng.uniform(base_range[0], base_range[1] + 1e-9))
        box = (x, base - obj_h, x + obj_w, base)
        if (
            box[0] < margin
            or box[1] < margin
            or box[2] > width - margin
            or box[3] > (height - margin)
        ):
            continue
        if _free(box, obstacles):
            return box
    return None


def _free(box: Sequence[float], obstacles: Sequence[Sequence[float]]) -> bool:
    return all(intersection(box, other) <= 0 for other in obstacles)
