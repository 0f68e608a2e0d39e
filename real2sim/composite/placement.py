"""Where a pasted object can rest and how big it is there: the view's supports (a detected or
marked table, a fitted plane), the object's size on each, and a free place on it."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from real2sim.composite.boxes import intersection, round_box
from real2sim.composite.config import CompositeConfig
from real2sim.composite.cutouts import Cutout
from real2sim.composite.objects import DEFAULT_OBJECT_SIZE, OBJECT_SIZES, class_name, surface_of
from real2sim.composite.planes import Plane
from real2sim.composite.scene import ViewCamera
from real2sim.composite.views import View

if TYPE_CHECKING:
    import numpy as np

LOWER_PART = (0.55, 0.98)
"""With ``anywhere`` and no support, where the object's base goes: this band of the height."""

NOMINAL_FIELD_OF_VIEW = 60.0
"""Horizontal field of view (degrees) assumed for a camera whose focal length is unknown."""

MIN_OBJECT_PIXELS = 12
"""An object is never pasted with its longest side smaller than this."""

_PLACEMENT_TRIES = 200
_MARGIN = 2
# Detections of these classes are surfaces: an object on a fitted plane inside one of their
# boxes stands on them, it is not pasted over them.
_SURFACE_CLASSES = frozenset(
    {"dining table", "desk", "table", "counter", "bench", "bed", "couch", "shelf"}
)
# The base must be on the surface at these shares of its width (both ends and the middle).
_FOOTPRINT = (0.15, 0.5, 0.85)
# Points seen within this share of the width of a base pixel, off the plane and nearer than
# it by half the surface radius, hide the surface there.
_NEAR_SHARE = 0.02

Box = tuple[int, int, int, int]


@dataclass(frozen=True)
class Support:
    """What a paste may stand on in one view."""

    kind: Literal["detection", "plane", "lower part"]
    detection: Mapping[str, Any] | None = None
    plane: Plane | None = None
    camera: ViewCamera | None = None


@dataclass(frozen=True)
class Placement:
    """Where and how big one paste is, in the pixels of the image pasted into."""

    box: Box
    """Where the transformed cutout's rectangle goes (x1, y1, x2, y2, exclusive ends)."""
    support: dict[str, Any] | None
    """What the object stands on: a detection (kind, class, confidence, box, band; a support
    marked in the capture manifest also has ``source: "manifest"``) or a plane (kind, inliers,
    normal, height_below_camera); None on the lower part."""
    size_from: str
    """"support", "capture", "focal" or "nominal": what set the size."""
    pixels_per_metre: float | None
    size: int
    """The object's longest side in pixels, before rotation."""
    depth: float | None = None
    """Metres from the camera to the object's base, on a plane with a known scale."""


def choose_supports(
    view: View, preferences: Sequence[str], plane: Plane | None, camera: ViewCamera | None,
    anywhere: bool,
) -> list[Support]:  # fmt: skip
    """What the object may stand on in ``view``, best first: the largest box of each preferred
    class the view shows (in preference order; detected, or marked in the capture manifest),
    the fitted plane, and, only with ``anywhere``, the lower part of the image."""
    supports: list[Support] = []
    for wanted in preferences:
        found = [d for d in view.boxes() if class_name(d["class"]) == class_name(wanted)]
        if found:
            largest = max(found, key=lambda d: (_area(d["box"]), d["confidence"]))
            supports.append(Support("detection", detection=largest))
    if plane is not None and camera is not None:
        supports.append(Support("plane", plane=plane, camera=camera))
    if anywhere:
        supports.append(Support("lower part"))
    return supports


def _area(box: Sequence[float]) -> float:
    return (box[2] - box[0]) * (box[3] - box[1])


def object_size(
    config: CompositeConfig, name: str, cutout: Cutout, view: View,
    support: Mapping[str, Any] | None, canvas_width: int, poses: Mapping[str, Any] | None,
    rng: np.random.Generator,
) -> tuple[int, str, float | None]:  # fmt: skip
    """The object's longest side in canvas pixels on a detected support (or, without one, from
    the capture, the focal length or the nominal camera), what set it, and pixels per metre."""
    metres = real_size(config, name)
    scale = canvas_width / view.width if view.width else 1.0
    jitter = float(rng.uniform(0.9, 1.1))
    if support is not None:
        x1, _, x2, _ = support["box"]
        ppm = (x2 - x1) * scale / surface_of(support).width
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


def real_size(config: CompositeConfig, name: str) -> float:
    """The object's longest side in metres: ``size``, else its entry in OBJECT_SIZES."""
    if config.size is not None:
        return float(config.size)
    return OBJECT_SIZES.get(name, DEFAULT_OBJECT_SIZE)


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


def obstacles(
    view: View, canvas_shape: tuple[int, int], support: Support, avoid: Sequence[Sequence[float]]
) -> list[list[float]]:
    """The boxes (canvas pixels) a paste on ``support`` must not touch: every detection and
    marked support but the support itself (on a plane: but the tables and beds it may be the
    top of), and ``avoid`` (objects pasted before it)."""
    height, width = canvas_shape
    sx, sy = width / view.width, height / view.height
    boxes = [list(map(float, box)) for box in avoid]
    for d in view.boxes():
        if d is support.detection:
            continue
        if support.kind == "plane" and class_name(d["class"]) in _SURFACE_CLASSES:
            continue  # checked against the object's base in place_on_plane
        x1, y1, x2, y2 = d["box"]
        boxes.append([x1 * sx, y1 * sy, x2 * sx, y2 * sy])
    return boxes


def support_depth(camera: ViewCamera, detection: Mapping[str, Any], view: View) -> float | None:
    """The median depth (model units) of the points the view sees inside a detection's box:
    how far the support is, for an object's size from the poses; None with fewer than 3."""
    import numpy as np

    pixels, depth = camera.project(camera.points, 1.0)
    scale = camera.width / view.width if view.width else 1.0
    x1, y1, x2, y2 = (float(v) * scale for v in detection["box"])
    inside = (
        (pixels[:, 0] >= x1) & (pixels[:, 0] <= x2)
        & (pixels[:, 1] >= y1) & (pixels[:, 1] <= y2) & (depth > 0)
    )  # fmt: skip
    if int(inside.sum()) < 3:
        return None
    return float(np.median(depth[inside]))


def detection_record(
    support: Mapping[str, Any], view: View, canvas_shape: tuple[int, int]
) -> dict[str, Any]:
    """What the record says of the detection the object stands on, with the band (canvas
    pixels) its base was put in; a support marked in the capture manifest says so (``source:
    "manifest"``)."""
    top, bottom = _band(support, view, canvas_shape)
    marked = {"source": support["source"]} if "source" in support else {}
    return {
        "kind": "detection",
        **marked,
        "class": support["class"],
        "confidence": support["confidence"],
        "box": round_box(support["box"]),
        "band": [round(top, 2), round(bottom, 2)],
    }


def _band(
    support: Mapping[str, Any], view: View, canvas_shape: tuple[int, int]
) -> tuple[float, float]:
    """The rows (canvas pixels) of the support's surface band."""
    surface = surface_of(support)
    sy = canvas_shape[0] / view.height
    y1, y2 = support["box"][1] * sy, support["box"][3] * sy
    return y1 + surface.top * (y2 - y1), y1 + surface.bottom * (y2 - y1)


def place_on_box(
    transformed: np.ndarray, view: View, support: Support, canvas_shape: tuple[int, int],
    blocked: Sequence[Sequence[float]], rng: np.random.Generator,
    refused: Callable[[Box], bool] | None = None,
) -> Box | None:  # fmt: skip
    """A position for the transformed cutout with its base in the support's surface band and
    its whole width inside the support's inset box (or, on the lower part, the band
    LOWER_PART of the image), inside the image, clear of ``blocked`` and not ``refused``
    (off the plane that is the support's top: see :func:`off_support_plane`)."""
    height, width = canvas_shape
    obj_h, obj_w = transformed.shape[:2]
    if support.detection is not None:
        detection = support.detection
        inset = surface_of(detection).inset
        sx = width / view.width
        left, right = detection["box"][0] * sx, detection["box"][2] * sx
        pad = inset * (right - left)
        x_range = (max(_MARGIN, left + pad), min(width - _MARGIN, right - pad) - obj_w)
        base_range = _band(detection, view, canvas_shape)
    else:
        x_range = (_MARGIN, width - _MARGIN - obj_w)
        base_range = (LOWER_PART[0] * height, LOWER_PART[1] * height)
    base_range = (max(base_range[0], _MARGIN + obj_h), min(base_range[1], height - _MARGIN))
    if x_range[1] < x_range[0] or base_range[1] < base_range[0]:
        return None
    for _ in range(_PLACEMENT_TRIES):
        x = math.ceil(rng.uniform(x_range[0], x_range[1] + 1e-9))
        base = math.floor(rng.uniform(base_range[0], base_range[1] + 1e-9))
        box = (x, base - obj_h, x + obj_w, base)
        placed = x <= x_range[1] and _inside(box, canvas_shape) and _free(box, blocked)
        if placed and (refused is None or not refused(box)):
            return box
    return None


def place_on_plane(
    transform_at: Callable[[int], np.ndarray | None], side_at: Callable[[float], int], view: View,
    support: Support, canvas_shape: tuple[int, int], blocked: Sequence[Sequence[float]],
    rng: np.random.Generator,
) -> tuple[Box, float, np.ndarray] | None:  # fmt: skip
    """A position on the fitted plane: a base point drawn near the points seen on it, the
    object sized for that point's depth (``side_at(depth)``), its base on the surface at both
    ends and the middle, the whole of it inside the image and clear of ``blocked`` and of the
    detections it does not stand on. ``transform_at(side)`` gives the picture of that size,
    or None when that size is refused. Returns (box, depth in model units, the picture)."""
    import numpy as np

    plane, camera = support.plane, support.camera
    assert plane is not None and camera is not None
    height, width = canvas_shape
    scale = width / camera.width
    basis = _plane_basis(plane.normal)
    for _ in range(_PLACEMENT_TRIES):
        anchor = plane.inliers[int(rng.integers(0, len(plane.inliers)))]
        offset = rng.uniform(-0.5, 0.5, 2) * plane.radius
        point = anchor + offset[0] * basis[0] + offset[1] * basis[1]
        pixel, depth = camera.project(point[None, :], scale)
        if not depth[0] > 0:
            continue
        u, v = float(pixel[0, 0]), float(pixel[0, 1])
        if not (0 <= u < width and 0 <= v < height):
            continue
        picture = transform_at(side_at(float(depth[0])))
        if picture is None:  # too big a size for the cutout here: try farther away
            continue
        obj_h, obj_w = picture.shape[:2]
        x1, base = round(u - obj_w / 2), math.floor(v)
        box = (x1, base - obj_h, x1 + obj_w, base)
        if not (_inside(box, canvas_shape) and _free(box, blocked)):
            continue
        if _stands_on_plane(box, plane, camera, scale) and _clear_of_surfaces(
            box, view, canvas_shape
        ):
            return box, float(depth[0]), np.asarray(picture)
    return None


def _plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane with ``normal``."""
    import numpy as np

    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    first = np.cross(normal, helper)
    first /= np.linalg.norm(first)
    return first, np.cross(normal, first)


def _stands_on_plane(box: Box, plane: Plane, camera: ViewCamera, scale: float) -> bool:
    """Whether the base of ``box`` (its bottom row at both ends and the middle) is on the
    plane's surface: near the points seen on it, not past its edge, and not hidden there by
    something nearer the camera (the front of a cabinet below a desk's edge)."""
    points = _base_on_surface(box, plane, camera, scale)
    return points is not None and not _hidden_from(box, points, plane, camera, scale)


def off_support_plane(
    box: Box, plane: Plane, camera: ViewCamera, scale: float, depths: tuple[float, float]
) -> bool:
    """For an object on a detected support in a view with a plane: whether it is refused
    because the plane is the support's top (the ray through its base meets the plane within
    ``depths``, the middle 80% of the depths of the points seen in the support's box: see
    :func:`support_depths`) and the base is not on the plane's surface or stands behind
    something nearer the camera. A YOLO table box holds whatever stands on the table (a
    partition, its top edge in the box's surface band). A plane that is not the support's (the
    floor under a table) is not judged."""
    import numpy as np

    x1, _, x2, y2 = box
    hit = plane.hit(camera, np.array([[(x1 + x2) / 2, y2 - 0.5]], float), scale)
    if np.isnan(hit).any():
        return False
    hit_depth = float((hit[0] - camera.centre) @ camera.rotation[2])
    inside = depths[0] <= hit_depth <= depths[1]
    return inside and not _stands_on_plane(box, plane, camera, scale)


def support_depths(
    camera: ViewCamera, scale: float, support_box: Sequence[float]
) -> tuple[float, float] | None:
    """The 10% and 90% quantiles of the depths of the points seen in ``support_box`` (pixels
    of a picture ``scale`` times the camera's width); None with fewer than 3."""
    import numpy as np

    seen, depth = camera.project(camera.points, scale)
    sx1, sy1, sx2, sy2 = support_box
    inside = (seen[:, 0] >= sx1) & (seen[:, 0] <= sx2) & (seen[:, 1] >= sy1) & (seen[:, 1] <= sy2)
    inside &= depth > 0
    if int(inside.sum()) < 3:
        return None
    low, high = np.quantile(depth[inside], (0.1, 0.9))
    return float(low), float(high)


def _base_on_surface(
    box: Box, plane: Plane, camera: ViewCamera, scale: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """The base pixels of ``box`` (both ends and the middle of its bottom row) and where
    they meet the plane, when all three are on its surface; else None."""
    import numpy as np

    x1, _, x2, y2 = box
    pixels = np.array([[x1 + share * (x2 - x1), y2 - 0.5] for share in _FOOTPRINT], float)
    points = plane.hit(camera, pixels, scale)
    if np.isnan(points).any() or not bool(plane.on_surface(points).all()):
        return None
    return pixels, points


def _hidden_from(
    box: Box, base: tuple[np.ndarray, np.ndarray], plane: Plane, camera: ViewCamera,
    scale: float,
) -> bool:  # fmt: skip
    """Whether points off the plane, nearer the camera, hide the base or the body of an
    object whose base pixels meet the plane at ``base``."""
    import numpy as np

    x1, _, x2, y2 = box
    pixels, points = base
    seen, depth = camera.project(camera.points, scale)
    hit_depth = (points - camera.centre) @ camera.rotation[2]
    reach = max(6.0, _NEAR_SHARE * camera.width * scale)
    off_plane = np.abs(camera.points @ plane.normal - plane.offset) > 0.25 * plane.radius
    for pixel, expected in zip(pixels, hit_depth, strict=True):
        near = np.linalg.norm(seen - pixel, axis=1) <= reach
        if near.any() and _hidden(near, off_plane, depth, expected - 0.5 * plane.radius):
            return True
    # Nor is the object's body behind something: points seen inside its box, off the plane
    # and nearer than its base by more than the surface radius.
    inside = (seen[:, 0] >= x1) & (seen[:, 0] <= x2) & (seen[:, 1] >= box[1]) & (seen[:, 1] < y2)
    front = float(hit_depth.min()) - plane.radius
    return bool(inside.any() and _hidden(inside, off_plane, depth, front))


def _hidden(among: np.ndarray, off_plane: np.ndarray, depth: np.ndarray, limit: float) -> bool:
    """Whether at least 2, and 30%, of the points ``among`` are off the plane and nearer
    than ``limit``: something stands between the camera and the surface there."""
    nearer = among & off_plane & (depth < limit)
    return int(nearer.sum()) >= 2 and nearer.sum() >= 0.3 * among.sum()


def _clear_of_surfaces(box: Box, view: View, canvas_shape: tuple[int, int]) -> bool:
    """An object on a plane may overlap a table's box only if its base is inside that box
    (it stands on the table); a table it would cover from the outside is in the way."""
    height, width = canvas_shape
    sx, sy = width / view.width, height / view.height
    base_x, base_y = (box[0] + box[2]) / 2, box[3]
    for d in view.boxes():
        if class_name(d["class"]) not in _SURFACE_CLASSES:
            continue
        x1, y1, x2, y2 = d["box"][0] * sx, d["box"][1] * sy, d["box"][2] * sx, d["box"][3] * sy
        overlaps = intersection(box, (x1, y1, x2, y2)) > 0
        if overlaps and not (x1 <= base_x <= x2 and y1 <= base_y <= y2):
            return False
    return True


def _inside(box: Sequence[float], canvas_shape: tuple[int, int]) -> bool:
    height, width = canvas_shape
    return (
        box[0] >= _MARGIN
        and box[1] >= _MARGIN
        and box[2] <= width - _MARGIN
        and box[3] <= height - _MARGIN
    )


def _free(box: Sequence[float], blocked: Sequence[Sequence[float]]) -> bool:
    return all(intersection(box, other) <= 0 for other in blocked)
