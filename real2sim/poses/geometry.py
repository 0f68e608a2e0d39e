"""The pose conventions: camera centres and matrices, the up direction, the position frame."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

if TYPE_CHECKING:
    import numpy as np

_DECIMALS = 9  # matrices and positions in documents: far below any pose's accuracy


def camera_centre(rotation: Any, translation: Any) -> np.ndarray:
    """The centre of a camera whose ``cam_from_world`` is (R, t): ``C = -R^T t``."""
    import numpy as np

    rotation = np.asarray(rotation, dtype=float)
    return cast("np.ndarray", -rotation.T @ np.asarray(translation, dtype=float))


def camera_to_world(rotation: Any, translation: Any) -> np.ndarray:
    """The 4x4 camera-to-world matrix (the inverse of ``cam_from_world`` (R, t)), same axes."""
    import numpy as np

    rotation = np.asarray(rotation, dtype=float)
    matrix = np.eye(4)
    matrix[:3, :3] = rotation.T
    matrix[:3, 3] = camera_centre(rotation, translation)
    return matrix


def opencv_to_opengl(camera_to_world_matrix: Any) -> np.ndarray:
    """A camera-to-world matrix with OpenCV camera axes (x right, y down, z forward) turned into
    OpenGL's (x right, y up, z backward), as nerfstudio and instant-ngp read them."""
    import numpy as np

    return cast("np.ndarray", np.asarray(camera_to_world_matrix, float) @ np.diag([1, -1, -1, 1]))


def rotation_between(source: Any, target: Any) -> np.ndarray:
    """The smallest rotation that turns direction ``source`` into direction ``target``."""
    import numpy as np

    a = np.asarray(source, float) / np.linalg.norm(source)
    b = np.asarray(target, float) / np.linalg.norm(target)
    axis = np.cross(a, b)
    sine, cosine = float(np.linalg.norm(axis)), float(a @ b)
    if sine < 1e-12:
        if cosine > 0:
            return np.eye(3)
        # Opposite directions: half a turn about any axis perpendicular to them.
        helper = np.eye(3)[int(np.argmin(np.abs(a)))]
        axis = np.cross(a, helper)
        axis /= np.linalg.norm(axis)
        return cast("np.ndarray", 2.0 * np.outer(axis, axis) - np.eye(3))
    axis /= sine
    skew = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    angle = math.atan2(sine, cosine)
    return cast(
        "np.ndarray", np.eye(3) + math.sin(angle) * skew + (1 - math.cos(angle)) * skew @ skew
    )


def estimate_up(rotations: Sequence[Any], centres: Sequence[Any]) -> tuple[np.ndarray, str]:
    """The up direction of the model frame, and how it was found.

    People hold cameras roughly upright, so the mean of the cameras' up vectors (``-y`` of each
    camera, ``-R^T e_y`` in the model) is a good estimate when the cameras agree ("camera up").
    When they do not (the mean is shorter than 0.5), the normal of the plane that best fits the
    camera centres is used, turned to agree with the cameras ("centre plane"); failing that,
    the model's -y axis, which is the first camera's up ("model -y").
    """
    import numpy as np

    ups = np.array([-np.asarray(r, float)[1, :] for r in rotations]).reshape(-1, 3)
    mean_up = ups.mean(axis=0) if len(ups) else np.zeros(3)
    if float(np.linalg.norm(mean_up)) >= 0.5:
        return mean_up / np.linalg.norm(mean_up), "camera up"
    points = np.asarray(centres, float).reshape(-1, 3)
    if len(points) >= 3:
        _, singular, vt = np.linalg.svd(points - points.mean(axis=0))
        if singular[1] > 1e-9 and singular[2] < 0.5 * singular[1]:
            normal = vt[2]
            if float(normal @ mean_up) < 0:
                normal = -normal
            return normal / np.linalg.norm(normal), "centre plane"
    return np.array([0.0, -1.0, 0.0]), "model -y"


def _rounded(values: Any, decimals: int = _DECIMALS) -> Any:
    """Nested lists of Python floats, rounded, without negative zeros (tidy, stable JSON)."""
    if isinstance(values, (list, tuple)) or hasattr(values, "tolist"):
        items = values.tolist() if hasattr(values, "tolist") else values
        if not isinstance(items, list):
            return _rounded(items, decimals)
        return [_rounded(item, decimals) for item in items]
    return round(float(values), decimals) + 0.0


CONVENTIONS: dict[str, str] = {
    "pose": "camera-to-world",
    "axes": "opencv",
    "camera_axes": "x right, y down, z forward (OpenCV, as COLMAP)",
    "cam_from_world": "COLMAP's: x_cam = R @ x_model + t, in the model frame and model units",
    "camera_centre": "C = -R^T t, then into the position frame: scale * rotation @ C",
    "camera_to_world": "4x4 inverse of cam_from_world, in the position frame and distance_unit",
    "position_frame": "the model frame rotated so the estimated up is +z, times scale",
    "node_position": "mean of the node's registered camera centres, in the position frame",
}


@dataclass(frozen=True)
class _Frame:
    """The position frame: ``p = scale * rotation @ x_model`` (see :mod:`real2sim.poses`)."""

    rotation: np.ndarray
    scale: float
    up_model: np.ndarray
    up_method: str

    def point(self, x_model: Any) -> np.ndarray:
        import numpy as np

        return cast("np.ndarray", self.scale * (self.rotation @ np.asarray(x_model, float)))

    def camera_to_world(self, rotation: Any, translation: Any) -> np.ndarray:
        pose = camera_to_world(rotation, translation)
        pose[:3, :3] = self.rotation @ pose[:3, :3]
        pose[:3, 3] = self.point(pose[:3, 3])
        return pose

    def describe(self) -> dict[str, Any]:
        return {
            "name": "up-z",
            "description": CONVENTIONS["position_frame"],
            "rotation": _rounded(self.rotation),
            "scale": round(self.scale, _DECIMALS),
            "translation": [0.0, 0.0, 0.0],
            "up_vector_model": _rounded(self.up_model),
            "up_method": self.up_method,
        }


def in_position_frame(points: Any, frame: Mapping[str, Any] | None) -> np.ndarray:
    """Model-frame points (N x 3) in the position ``frame`` (a ``position_frame`` entry of a
    graph or poses document, :meth:`_Frame.describe`); None leaves them in the model frame."""
    import numpy as np

    if frame is None:
        rotation, scale, translation = np.eye(3), 1.0, np.zeros(3)
    else:
        rotation = np.asarray(frame["rotation"], float)
        scale = float(frame["scale"])
        translation = np.asarray(frame.get("translation") or [0.0, 0.0, 0.0], float)
    return cast("np.ndarray", scale * np.asarray(points, float) @ rotation.T + translation)
