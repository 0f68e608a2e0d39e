"""What a run reports: registration per node, camera and photo, and the warnings with advice."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from real2sim.poses.geometry import _rounded

if TYPE_CHECKING:
    import networkx as nx

    from real2sim.poses.cameras import _CameraGroup, _Photo
    from real2sim.poses.colmap import _CameraPoses
    from real2sim.poses.geometry import _Frame

# A node with fewer of its photos registered than these fractions gets a warning, then a loud one.
WARN_REGISTERED = 0.8
LOUD_REGISTERED = 0.4

LIKELY_CAUSES = (
    "Likely causes: too little overlap between photos, too little texture (blank walls, glass, "
    "mirrors), blur, or exposure changes."
)
WHAT_TO_TRY = (
    "Try --matcher exhaustive, take more photos with smaller steps between them, or change "
    "--max-image-size (smaller can help blurry or noisy photos, larger helps fine texture)."
)

# What to say about the mapper that ran when it found no model or registered too few photos.
_OTHER_MAPPER_ADVICE = {
    "incremental": "The incremental mapper needs a good starting pair of photos; --mapper global "
    "solves for all photos at once and may get further.",
    "global": "The global mapper depends on the focal lengths it estimates from the matches; "
    "try --mapper incremental, the most robust.",
    "hierarchical": "Try --mapper incremental: the hierarchical mapper runs it on clusters and "
    "merges them, which only pays off for thousands of photos.",
}


def other_mapper_advice(mapper: str) -> str:
    """Which mapper ran, and which other one to try."""
    return f"Mapper used: {mapper}. {_OTHER_MAPPER_ADVICE.get(mapper, '')}".strip()


def _node_report(registered: int, total: int) -> str:
    if registered == 0:
        return "unplaced"
    fraction = registered / total
    if fraction >= WARN_REGISTERED:
        return "ok"
    return "partial" if fraction >= LOUD_REGISTERED else "poor"


def _registration_warning(node: str, registered: int, total: int, edges: Sequence[str]) -> str:
    percent = f"{100 * registered / total:.0f}%"
    if registered == 0:
        kept = (
            f"it keeps its earlier edges ({', '.join(edges)})"
            if edges
            else "it has no edge to keep, so it stays unconnected"
        )
        return (
            f"node {node!r}: none of its {total} photos was registered, so it has no position; "
            f"{kept} and is flagged pose_status 'unplaced'. {LIKELY_CAUSES} {WHAT_TO_TRY}"
        )
    if registered / total < LOUD_REGISTERED:
        return (
            f"node {node!r}: only {registered} of its {total} photos ({percent}) were registered; "
            f"its position rests on those few. {LIKELY_CAUSES} {WHAT_TO_TRY}"
        )
    return (
        f"node {node!r}: {registered} of its {total} photos ({percent}) were registered; its "
        "position is the mean of those."
    )


def _node_registration(
    graph: nx.Graph, photos: Sequence[_Photo], registered: Mapping[str, Any]
) -> list[dict[str, Any]]:
    """Registered / total photos of every node, in graph order, with its status."""
    reports = []
    for node in graph.nodes:
        members = [photo for photo in photos if photo.node == node]
        count = sum(1 for photo in members if photo.colmap_name in registered)
        status = _node_report(count, len(members)) if members else "unplaced"
        reports.append(
            {"id": str(node), "registered": count, "total": len(members), "status": status}
        )
    return reports


def _report_warnings(
    reports: Sequence[Mapping[str, Any]],
    graph: nx.Graph,
    models: Sequence[Mapping[str, Any]],
    registered: int,
    total: int,
    mapper: str = "incremental",
) -> list[str]:
    """What a colleague would say about the registration: per node, models, overall."""
    warn: list[str] = []
    for report in reports:
        node, count, size = report["id"], report["registered"], report["total"]
        if not size:
            warn.append(
                f"node {node!r}: it has no photo in the capture, so it has no position "
                "(pose_status 'unplaced')."
            )
        elif count / size < WARN_REGISTERED:
            edges = [f"{node}-{other}" for other in sorted(map(str, graph.neighbors(node)))]
            warn.append(_registration_warning(node, count, size, edges))
    others = [entry for entry in models if not entry["kept"]]
    if others:
        sizes = ", ".join(str(entry["images"]) for entry in others)
        warn.append(
            f"pycolmap found {len(models)} separate models; the largest ({models[0]['images']} "
            f"photos) is kept and the other {len(others)} ({sizes} photos) are left out, their "
            "photos counted as not registered. The capture has parts with too little overlap "
            "between them: add photos that join them, or try --matcher exhaustive."
        )
    if registered < LOUD_REGISTERED * total:
        warn.append(
            f"only {registered} of {total} photos were registered in all. {LIKELY_CAUSES} "
            f"{WHAT_TO_TRY} {other_mapper_advice(mapper)}"
        )
    return warn


def _featureless_warnings(photos: Sequence[_Photo], features: Mapping[str, int]) -> list[str]:
    """A warning naming the photos that gave no SIFT feature, if any did."""
    featureless = [p.path for p in photos if not features.get(p.colmap_name)]
    if not featureless:
        return []
    return [
        f"{len(featureless)} photo(s) gave no SIFT features (e.g. {featureless[0]}): blank, "
        "very dark or tiny pictures, or files COLMAP cannot read; see colmap.log."
    ]


def _camera_entries(
    model: Any, photos: Sequence[_Photo], cameras: _CameraPoses, groups: Mapping[str, _CameraGroup]
) -> dict[str, Any]:
    import numpy as np

    group_of_camera: dict[int, str] = {}
    for photo in photos:
        if photo.colmap_name in cameras.images:
            group_of_camera.setdefault(
                int(cameras.images[photo.colmap_name].camera_id), photo.group
            )
    entries: dict[str, Any] = {}
    for camera_id, camera in sorted(model.cameras.items()):
        label = group_of_camera.get(int(camera_id))
        entries[str(camera_id)] = {
            "model": camera.model.name,
            "width": int(camera.width),
            "height": int(camera.height),
            "params": _rounded(np.asarray(camera.params)),
            "params_info": str(camera.params_info),
            "group": label,
            "focal_prior": groups[label].focal_prior if label is not None else None,
        }
    return entries


def _image_entries(
    photos: Sequence[_Photo], cameras: _CameraPoses, frame: _Frame, features: Mapping[str, int]
) -> list[dict[str, Any]]:
    entries = []
    for photo in photos:
        name = photo.colmap_name
        entry: dict[str, Any] = {
            "path": photo.path,
            "node": photo.node,
            "colmap_name": name,
            "working_copy": photo.record["working_copy"],
            "width": photo.record["width"],
            "height": photo.record["height"],
            "scale": photo.record["scale"],
            "exif_orientation": (photo.record.get("exif") or {}).get("orientation"),
            "features": int(features.get(name, 0)),
            "registered": name in cameras.images,
        }
        if name in cameras.images:
            rotation, translation = cameras.rotations[name], cameras.translations[name]
            pose = frame.camera_to_world(rotation, translation)
            entry.update(
                {
                    "camera_id": int(cameras.images[name].camera_id),
                    "observations": int(cameras.images[name].num_points3D),
                    "cam_from_world": {
                        "rotation": _rounded(rotation),
                        "translation": _rounded(translation),
                    },
                    "centre": _rounded(pose[:3, 3]),
                    "camera_to_world": _rounded(pose),
                }
            )
        entries.append(entry)
    return entries
