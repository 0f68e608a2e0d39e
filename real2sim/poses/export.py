"""Exports of a recovered model: its points (PLY) and nerfstudio's transforms.json."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, cast

from real2sim import documents
from real2sim.errors import InputError, PoseError
from real2sim.poses.colmap import read_model
from real2sim.poses.geometry import _rounded, in_position_frame, opencv_to_opengl

if TYPE_CHECKING:
    import numpy as np


def model_points(
    model_dir: Path, frame: Mapping[str, Any] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The model's 3D points (N x 3, in ``frame`` when given, else the model frame) and their
    colours (N x 3, uint8), in point-id order."""
    import numpy as np

    model = read_model(model_dir)
    ids = sorted(model.points3D)
    xyz = np.array([model.points3D[i].xyz for i in ids], float).reshape(-1, 3)
    rgb = np.array([model.points3D[i].color for i in ids], np.uint8).reshape(-1, 3)
    return in_position_frame(xyz, frame), rgb


def write_ply(model_dir: Path, output: Path, frame: Mapping[str, Any] | None = None) -> Path:
    """The model's points as a binary PLY (x, y, z float32; red, green, blue uchar), in the
    position ``frame`` (``graph["position_frame"]`` or ``poses["position_frame"]``) when given,
    which is what transforms.json and the graph use. Written atomically; returns ``output``."""
    import numpy as np

    xyz, rgb = model_points(model_dir, frame)
    vertices = np.empty(
        len(xyz),
        dtype=[
            ("x", "<f4"),
            ("y", "<f4"),
            ("z", "<f4"),
            ("red", "u1"),
            ("green", "u1"),
            ("blue", "u1"),
        ],
    )
    vertices["x"], vertices["y"], vertices["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    vertices["red"], vertices["green"], vertices["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    where = "position frame (z up)" if frame is not None else "COLMAP model frame"
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"comment real2sim: COLMAP points in the {where}\n"
        f"element vertex {len(vertices)}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    with documents.atomic_writer(output, "wb") as raw:
        handle = cast(BinaryIO, raw)
        handle.write(header.encode("ascii"))
        handle.write(vertices.tobytes())
    return Path(output)


def _nerfstudio_intrinsics(camera: Mapping[str, Any], factor: float) -> dict[str, Any]:
    """nerfstudio/instant-ngp intrinsics (OPENCV model) of a COLMAP camera, for an image
    ``factor`` times the camera's size."""
    model, params = camera["model"], [float(value) for value in camera["params"]]
    if model == "SIMPLE_PINHOLE":
        fx = fy = params[0]
        cx, cy, distortion = params[1], params[2], [0.0, 0.0, 0.0, 0.0]
    elif model == "PINHOLE":
        fx, fy, cx, cy = params[:4]
        distortion = [0.0, 0.0, 0.0, 0.0]
    elif model == "SIMPLE_RADIAL":
        fx = fy = params[0]
        cx, cy, distortion = params[1], params[2], [params[3], 0.0, 0.0, 0.0]
    elif model == "RADIAL":
        fx = fy = params[0]
        cx, cy, distortion = params[1], params[2], [params[3], params[4], 0.0, 0.0]
    elif model == "OPENCV":
        fx, fy, cx, cy = params[:4]
        distortion = params[4:8]
    else:
        raise PoseError(
            f"camera model {model} cannot be written to transforms.json (nerfstudio's OPENCV "
            "model takes SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL and OPENCV cameras)."
        )
    width, height = camera["width"] * factor, camera["height"] * factor
    fx, fy = fx * factor, fy * factor
    # Pixel centres: COLMAP's image corner is (0, 0), as nerfstudio's, so cx scales directly.
    cx, cy = cx * factor, cy * factor
    return {
        "fl_x": round(fx, 6),
        "fl_y": round(fy, 6),
        "cx": round(cx, 6),
        "cy": round(cy, 6),
        "w": round(width),
        "h": round(height),
        "k1": round(distortion[0], 9),
        "k2": round(distortion[1], 9),
        "p1": round(distortion[2], 9),
        "p2": round(distortion[3], 9),
    }


def write_transforms(
    poses: Mapping[str, Any],
    output: Path,
    images_dir: Path,
    *,
    photos_dir: Path | None = None,
    ply: Path | None = None,
) -> Path:
    """A nerfstudio / instant-ngp ``transforms.json`` of the registered photos.

    ``poses`` is :attr:`PosesResult.poses` or a ``real2sim/poses`` document. Each frame's
    ``transform_matrix`` is camera-to-world with OpenGL camera axes (x right, y up, z back), in
    the position frame (z up, ``distance_unit``). File paths are relative to ``output``'s folder:
    the working copies under ``images_dir`` (upright, intrinsics as recovered), or with
    ``photos_dir`` the original photos (intrinsics scaled to their size; refused for photos
    stored rotated, whose EXIF orientation nerfstudio does not apply). ``ply`` (written by
    :func:`write_ply` with the same frame) becomes ``ply_file_path``. Returns ``output``.
    """
    import json

    output = Path(output)
    base = output.parent.resolve()
    frames: list[dict[str, Any]] = []
    intrinsics: list[dict[str, Any]] = []
    rotated = []
    for entry in poses["images"]:
        if not entry.get("registered"):
            continue
        camera = poses["cameras"][str(entry["camera_id"])]
        if photos_dir is None:
            target = Path(images_dir) / str(entry["working_copy"])
            factor = 1.0
        else:
            if entry.get("exif_orientation") not in (None, 1):
                rotated.append(entry["path"])
            target = Path(photos_dir) / str(entry["path"])
            factor = 1.0 / float(entry["scale"])
        camera_intrinsics = _nerfstudio_intrinsics(camera, factor)
        pose = opencv_to_opengl(entry["camera_to_world"])
        frames.append(
            {
                "file_path": Path(os.path.relpath(target.resolve(), base)).as_posix(),
                "transform_matrix": _rounded(pose),
                **camera_intrinsics,
            }
        )
        intrinsics.append(camera_intrinsics)
    if rotated:
        raise InputError(
            f"{len(rotated)} original photos (e.g. {rotated[0]}) are stored rotated (EXIF "
            "orientation), which nerfstudio does not undo; export the working copies instead "
            "(they are upright), i.e. without photos_dir."
        )
    if not frames:
        raise PoseError("no registered photo to write into transforms.json; run poses first.")
    data: dict[str, Any] = {"camera_model": "OPENCV"}
    if all(item == intrinsics[0] for item in intrinsics):
        # One camera: nerfstudio and instant-ngp read the intrinsics once, at the top.
        data.update(intrinsics[0])
        data["camera_angle_x"] = round(2 * math.atan(data["w"] / (2 * data["fl_x"])), 9)
        data["camera_angle_y"] = round(2 * math.atan(data["h"] / (2 * data["fl_y"])), 9)
        for frame in frames:
            for name in intrinsics[0]:
                del frame[name]
    if ply is not None:
        data["ply_file_path"] = Path(os.path.relpath(Path(ply).resolve(), base)).as_posix()
    data["frames"] = frames
    # Keys nerfstudio ignores: what the numbers mean, for the next person who reads the file.
    data["real2sim"] = {
        "pose": "camera-to-world",
        "axes": "opengl",
        "camera_axes": "x right, y up, z backward (OpenGL, as nerfstudio and instant-ngp)",
        "distance_unit": poses["distance_unit"],
        "up_axis": "z",
        "position_frame": poses["position_frame"],
        "images": "working copies" if photos_dir is None else "original photos",
    }
    with documents.atomic_writer(output) as handle:
        handle.write(json.dumps(data, indent=2) + "\n")
    return output
