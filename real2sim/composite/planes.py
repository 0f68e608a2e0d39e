"""Surfaces from the poses: the level of the scene, a plane fitted with RANSAC to the points a
view sees (a table top, the floor), and whether a point of the view's picture lies on it."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim.composite.scene import Scene, ViewCamera, load_scene

if TYPE_CHECKING:
    import numpy as np

MIN_PLANE_INLIERS = 30
"""A plane is a support only when at least this many of the view's points lie on it."""
CAMERA_TILT = 35.0
"""Largest angle (degrees) between a plane's normal and the up the poses estimate from the
cameras: people tilt cameras down, so that estimate leans by up to ~30 degrees."""
LEVEL_TILT = 5.0
"""Largest angle between a view's support plane and the scene's dominant level plane (its
planes are drawn level, through one point each, then refined by least squares)."""
LEVEL_SHARE = 0.05
"""The level plane must hold this share of all the model's points (11% on the office desk;
1% on the fox's wall, where nothing is level), else the scene has no level and no planes."""
LEVEL_SPREAD = 0.1
"""... and spread this share of the median depth across its second direction."""
RANSAC_ITERATIONS = 400
INLIER_DISTANCE = 0.005
"""Points within this share of the view's median depth of a plane lie on it."""
SURFACE_RADIUS = 0.025
"""A point of the plane is on the surface when an inlier is within this share of the view's
median depth (about 12 cm at 5 m): between the points seen on it, not past its edge."""
MIN_LEVEL_SEEN = 5
"""The scene's level plane checks a view's detected supports only when the view sees at least
this many of its points (the surface is in the picture)."""
_MIN_HEIGHT = 0.05  # the camera must be this share of the median depth above the plane


@dataclass(frozen=True)
class Plane:
    """A support plane of one view: n . x = offset (model frame, n toward the camera)."""

    normal: np.ndarray
    offset: float
    inliers: np.ndarray
    """The view's points on the plane (M x 3)."""
    radius: float
    """How near an inlier a point must be to be on the surface (model units)."""
    height: float
    """The camera's height above the plane (model units)."""

    def on_surface(self, points: np.ndarray) -> np.ndarray:
        """For each point of the plane (K x 3), whether an inlier is within ``radius``."""
        import numpy as np

        distances = np.linalg.norm(points[:, None, :] - self.inliers[None, :, :], axis=2)
        found: np.ndarray = distances.min(axis=1) <= self.radius
        return found

    def hit(self, camera: ViewCamera, pixels: np.ndarray, scale: float) -> np.ndarray:
        """Where the rays through ``pixels`` meet the plane (K x 3; NaN where they do not,
        in front of the camera)."""
        import numpy as np

        directions = camera.rays(pixels, scale)
        centre = camera.centre
        towards = directions @ self.normal
        with np.errstate(divide="ignore", invalid="ignore"):
            distance = (self.offset - centre @ self.normal) / towards
        points = centre[None, :] + distance[:, None] * directions
        points[~(distance > 0)] = np.nan
        return points

    def record(self, metres_per_unit: float | None) -> dict[str, Any]:
        """What a composite's record says of the plane it stands on."""
        height = None if metres_per_unit is None else round(self.height * metres_per_unit, 3)
        return {
            "kind": "plane",
            "class": "plane",
            "inliers": len(self.inliers),
            "normal": [round(float(v), 6) for v in self.normal],
            "offset": round(float(self.offset), 6),
            "height_below_camera": height,
        }


def load_level_scene(
    poses: Mapping[str, Any] | None, model_dir: Path | None, detections: Mapping[str, Any]
) -> Scene | None:
    """:func:`~real2sim.composite.scene.load_scene`, levelled (:func:`level_scene`)."""
    scene = load_scene(poses, model_dir, detections)
    return level_scene(scene) if scene is not None else None


def level_scene(scene: Scene) -> Scene:
    """``scene`` with its up direction replaced by the normal of the level plane most of all
    its points lie on (a floor, a desk), when there is one: the poses' estimate, the mean of
    the cameras' up, leans with their pitch (about 25 degrees on the office frames)."""
    import numpy as np

    points = np.unique(np.vstack([camera.points for camera in scene.cameras.values()]), axis=0)
    centres = np.array([camera.centre for camera in scene.cameras.values()])
    depth = float(np.median([_median_depth(c) for c in scene.cameras.values()]))
    rng = np.random.default_rng(int.from_bytes(hashlib.sha256(points.tobytes()).digest()[:8]))
    found = _ransac(points, scene.up, CAMERA_TILT, depth, centres, rng, 5 * RANSAC_ITERATIONS)
    if found is None or int(found[2].sum()) < max(2 * MIN_PLANE_INLIERS, LEVEL_SHARE * len(points)):
        return scene
    on = points[found[2]]
    spread = np.linalg.svd(on - on.mean(axis=0), compute_uv=False) / math.sqrt(len(on))
    if spread[1] < LEVEL_SPREAD * depth:
        return scene  # a strip of points (a frame's edge), not a floor or a table
    return replace(
        scene, up=found[0], up_from="dominant plane", level_offset=found[1], level_points=on
    )


def fit_view_plane(scene: Scene, path: str, sha256: str) -> Plane | None:
    """The level plane most of the view's points lie on, with the camera above it, refined by
    least squares (within LEVEL_TILT of level); None in a scene without a level (see
    :func:`level_scene`), or when it has fewer than MIN_PLANE_INLIERS points or they lie
    along a line.

    RANSAC draws from a generator seeded by the photo's sha256 and path, so a view always gets
    the same plane, whatever else a run does."""
    import numpy as np

    camera = scene.cameras.get(path)
    if (
        scene.up_from != "dominant plane"
        or camera is None
        or len(camera.points) < MIN_PLANE_INLIERS
    ):
        return None  # without a level no plane can be told from a wall
    depth = _median_depth(camera)
    if not depth > 0:
        return None
    seed = int.from_bytes(hashlib.sha256(f"plane:{sha256}:{path}".encode()).digest()[:8], "little")
    rng = np.random.default_rng(seed)
    centre = camera.centre[None, :]
    found = _ransac(
        camera.points, scene.up, LEVEL_TILT, depth, centre, rng, RANSAC_ITERATIONS, True
    )
    if found is None or int(found[2].sum()) < MIN_PLANE_INLIERS:
        return None
    normal, offset, inside = found
    inliers = camera.points[inside]
    spread = np.linalg.svd(inliers - inliers.mean(axis=0), compute_uv=False)
    radius = SURFACE_RADIUS * depth
    if spread[1] / math.sqrt(len(inliers)) < 0.5 * radius:
        return None  # points along a line (an edge), not a surface
    height = float(normal @ camera.centre - offset)
    return Plane(normal=normal, offset=offset, inliers=inliers, radius=radius, height=height)


def level_plane(scene: Scene, path: str) -> Plane | None:
    """The scene's dominant level plane (see :func:`level_scene`) in one view, with every
    model point on it, when the camera is above it and sees at least MIN_LEVEL_SEEN of its
    points; else None. It checks what stands on a detected support where the view's own
    points are too few for a plane of its own (is the base on the desk, or on a partition's
    edge?). It is no support itself: with so few points, what hides it cannot be seen."""
    import numpy as np

    camera = scene.cameras.get(path)
    if camera is None or scene.level_points is None or scene.level_offset is None:
        return None
    depth = _median_depth(camera)
    normal, offset = scene.up, float(scene.level_offset)
    height = float(normal @ camera.centre - offset)
    seen = np.abs(camera.points @ normal - offset) < INLIER_DISTANCE * depth
    if not depth > 0 or height <= _MIN_HEIGHT * depth or int(seen.sum()) < MIN_LEVEL_SEEN:
        return None
    return Plane(
        normal=normal, offset=offset, inliers=scene.level_points,
        radius=SURFACE_RADIUS * depth, height=height,
    )  # fmt: skip


def _three_point_planes(
    points: np.ndarray, up: np.ndarray, rng: np.random.Generator, iterations: int
) -> tuple[np.ndarray, np.ndarray]:
    """Planes through three points drawn at random: normals (turned toward ``up``), offsets."""
    import numpy as np

    samples = points[rng.integers(0, len(points), (iterations, 3))]
    normals = np.cross(samples[:, 1] - samples[:, 0], samples[:, 2] - samples[:, 0])
    lengths = np.linalg.norm(normals, axis=1)
    usable = lengths > 1e-12
    normals = normals[usable] / lengths[usable, None]
    normals *= np.where(normals @ up < 0, -1.0, 1.0)[:, None]
    return normals, np.einsum("ij,ij->i", normals, samples[usable, 0])


def _median_depth(camera: ViewCamera) -> float:
    import numpy as np

    return float(np.median(camera.points @ camera.rotation[2] + camera.translation[2]))


def _ransac(
    points: np.ndarray, up: np.ndarray, tilt: float, depth: float, centres: np.ndarray,
    rng: np.random.Generator, iterations: int, level: bool = False,
) -> tuple[np.ndarray, float, np.ndarray] | None:  # fmt: skip
    """The plane through three of ``points`` (``level``: through one, normal ``up``) that most
    of them lie on (within INLIER_DISTANCE of ``depth``), among planes within ``tilt`` degrees
    of ``up`` with most ``centres`` above them; refined by least squares on its inliers.
    (normal, offset, inlier mask) or None."""
    import numpy as np

    if level:
        samples = points[rng.integers(0, len(points), iterations)]
        normals = np.repeat(up[None, :], len(samples), axis=0)
        offsets = samples @ up
    else:
        normals, offsets = _three_point_planes(points, up, rng, iterations)
    above = ((centres @ normals.T - offsets) > _MIN_HEIGHT * depth).mean(axis=0) > 0.8
    keep = (normals @ up >= math.cos(math.radians(tilt))) & above
    if not keep.any():
        return None
    normals, offsets = normals[keep], offsets[keep]
    threshold = INLIER_DISTANCE * depth
    counts = (np.abs(points @ normals.T - offsets) < threshold).sum(axis=0)
    best = int(np.argmax(counts))  # ties: the first drawn
    inside = np.abs(points @ normals[best] - offsets[best]) < threshold
    if int(inside.sum()) < 3:
        return None
    # Least squares on the inliers: the normal is the direction they spread least in.
    centroid = points[inside].mean(axis=0)
    normal = np.linalg.svd(points[inside] - centroid)[2][2]
    normal = normal if normal @ up >= 0 else -normal
    if normal @ up < math.cos(math.radians(tilt)):
        normal = normals[best]
    offset = float(normal @ centroid)
    return normal, offset, np.abs(points @ normal - offset) < threshold
