"""The capture's geometry for compositing: each registered view's camera and the triangulated
points it sees (from the poses document and its COLMAP model), and metres per model unit."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim.composite.objects import OBJECT_SIZES, class_name
from real2sim.rooms import object_id

if TYPE_CHECKING:
    import numpy as np

MIN_SCALE_DETECTIONS = 3
"""Metres per model unit are estimated only from at least this many detections of known size."""
_SCALE_CONFIDENCE = 0.5
_MIN_POINTS_IN_BOX = 3


@dataclass(frozen=True)
class ViewCamera:
    """A registered view: its intrinsics (SIMPLE_RADIAL, in working-copy pixels), its pose
    (COLMAP's cam_from_world, model frame) and the triangulated points it observes."""

    focal: float
    cx: float
    cy: float
    k: float
    width: int
    """The width of the picture the intrinsics are in (the working copy)."""
    rotation: np.ndarray
    translation: np.ndarray
    points: np.ndarray
    """N x 3, model frame: the points this view observes (so they are visible in it)."""

    @property
    def centre(self) -> np.ndarray:
        return -self.rotation.T @ self.translation

    def project(self, points: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N x 2, in a picture ``scale`` times the working copy's width) and depths."""
        import numpy as np

        camera = points @ self.rotation.T + self.translation
        depth = camera[:, 2]
        safe = np.where(np.abs(depth) < 1e-9, 1e-9, depth)
        x, y = camera[:, 0] / safe, camera[:, 1] / safe
        radial = 1.0 + self.k * (x * x + y * y)
        pixels = np.stack([self.focal * x * radial + self.cx, self.focal * y * radial + self.cy], 1)
        return pixels * scale, depth

    def rays(self, pixels: np.ndarray, scale: float) -> np.ndarray:
        """Unit directions (model frame) of the rays through ``pixels`` (N x 2, in a picture
        ``scale`` times the working copy's width); the distortion undone by fixed point."""
        import numpy as np

        xd = (pixels[:, 0] / scale - self.cx) / self.focal
        yd = (pixels[:, 1] / scale - self.cy) / self.focal
        x, y = xd.copy(), yd.copy()
        for _ in range(5):
            radial = 1.0 + self.k * (x * x + y * y)
            x, y = xd / radial, yd / radial
        directions = np.stack([x, y, np.ones_like(x)], 1) @ self.rotation
        norms: np.ndarray = np.linalg.norm(directions, axis=1, keepdims=True)
        return directions / norms


@dataclass(frozen=True)
class Scene:
    """Every registered view's camera, the up direction and the scale of the model."""

    cameras: dict[str, ViewCamera]
    """By photo path (the graph's and the detections' ``path``)."""
    up: np.ndarray
    """The estimated up direction, model frame (the poses document's ``up_vector_model``)."""
    metres_per_unit: float | None
    scale_from: str
    """"poses" (a measured distance), "detections" (objects of known size) or "unknown"."""
    scale_detections: int = 0
    up_from: str = "cameras"
    """"cameras" (the poses' estimate from the cameras' up, which leans with their pitch) or
    "dominant plane" (the normal of the plane most points lie on, see planes.level_scene)."""
    level_offset: float | None = None
    """With ``up_from`` "dominant plane": that plane is ``up . x = level_offset``..."""
    level_points: np.ndarray | None = None
    """... and these are the model's points on it (M x 3): the desk or the floor, seen from
    every view, for views whose own points are too few to fit a plane to."""

    def record(self) -> dict[str, Any]:
        """What the composites document says of the scale."""
        return {
            "metres_per_unit": None
            if self.metres_per_unit is None
            else round(self.metres_per_unit, 4),
            "from": self.scale_from,
            "detections": self.scale_detections,
            "views": len(self.cameras),
            "up_from": self.up_from,
        }


def load_scene(
    poses: Mapping[str, Any] | None,
    model_dir: Path | None,
    detections: Mapping[str, Any],
) -> Scene | None:
    """The scene of a poses document whose COLMAP model is in ``model_dir``; None without
    poses, without the model, or with no registered view."""
    if not poses or model_dir is None or not (Path(model_dir) / "points3D.bin").is_file():
        return None
    import numpy as np

    observed = _observed_points(Path(model_dir))
    cameras: dict[str, ViewCamera] = {}
    intrinsics = poses.get("cameras") or {}
    for entry in poses.get("images") or ():
        camera = intrinsics.get(str(entry.get("camera_id")))
        points = observed.get(str(entry.get("colmap_name")))
        if not entry.get("registered") or not camera or points is None or len(points) < 3:
            continue
        params = [float(v) for v in camera["params"]]
        pose = entry["cam_from_world"]
        cameras[str(entry["path"])] = ViewCamera(
            focal=params[0],
            cx=params[1],
            cy=params[2],
            k=params[3] if len(params) > 3 else 0.0,
            width=int(camera["width"]),
            rotation=np.array(pose["rotation"], float),
            translation=np.array(pose["translation"], float),
            points=points,
        )
    if not cameras:
        return None
    frame = poses.get("position_frame") or {}
    up = np.array(frame.get("up_vector_model") or [0.0, -1.0, 0.0], float)
    up /= np.linalg.norm(up)
    if poses.get("distance_unit") == "m" and frame.get("scale"):
        return Scene(cameras, up, float(frame["scale"]), "poses")
    estimates = _scale_estimates(cameras, detections)
    if len(estimates) < MIN_SCALE_DETECTIONS:
        return Scene(cameras, up, None, "unknown", len(estimates))
    return Scene(cameras, up, float(np.median(estimates)), "detections", len(estimates))


def _observed_points(model_dir: Path) -> dict[str, np.ndarray]:
    """Image name -> the model points (N x 3) it observes, read with pycolmap."""
    # OpenCV first: with pycolmap loaded before it, OpenCV's PNG encoder frees memory it does
    # not own (two zlib builds in one process) and the process aborts.
    import cv2  # noqa: F401
    import numpy as np
    import pycolmap

    model = pycolmap.Reconstruction(str(model_dir))
    xyz = {point_id: point.xyz for point_id, point in model.points3D.items()}
    observed: dict[str, np.ndarray] = {}
    for image in model.images.values():
        ids = [p.point3D_id for p in image.points2D if p.has_point3D()]
        observed[image.name] = np.array([xyz[i] for i in ids if i in xyz], float).reshape(-1, 3)
    return observed


def _scale_estimates(
    cameras: Mapping[str, ViewCamera], detections: Mapping[str, Any]
) -> list[float]:
    """Metres per model unit from each confident detection of a class whose real size is
    known (a bottle, a book, a cup): its size in pixels at the depth of the points in it."""
    import numpy as np

    estimates: list[float] = []
    for record in detections.get("images") or ():
        camera = cameras.get(str(record.get("path")))
        if camera is None or not record.get("width"):
            continue
        scale = camera.width / float(record["width"])  # detection pixels -> camera pixels
        pixels, depth = camera.project(camera.points, 1.0)
        for detection in record.get("detections") or ():
            metres = OBJECT_SIZES.get(object_id(class_name(detection["class"])))
            if metres is None or float(detection["confidence"]) < _SCALE_CONFIDENCE:
                continue
            x1, y1, x2, y2 = (float(v) * scale for v in detection["box"])
            inside = (
                (pixels[:, 0] >= x1) & (pixels[:, 0] <= x2)
                & (pixels[:, 1] >= y1) & (pixels[:, 1] <= y2) & (depth > 0)
            )  # fmt: skip
            if int(inside.sum()) < _MIN_POINTS_IN_BOX:
                continue
            side = max(x2 - x1, y2 - y1)
            estimate = metres * camera.focal / (side * float(np.median(depth[inside])))
            if math.isfinite(estimate) and estimate > 0:
                estimates.append(estimate)
    return estimates
