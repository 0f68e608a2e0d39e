"""The photos to reconstruct and their camera groups (which photos share intrinsics)."""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import networkx as nx

CAMERA_MODEL = "SIMPLE_RADIAL"
"""The COLMAP camera model every camera starts from (f, cx, cy, k): what COLMAP uses by default
for photos, and what nerfstudio reads as OPENCV with k1 only."""

# The 35 mm film frame's diagonal: "35 mm equivalent" focal lengths are defined on it (CIPA).
_FILM_DIAGONAL_MM = math.hypot(36.0, 24.0)


@dataclass(frozen=True)
class _Photo:
    path: str
    """The photo's path in the capture."""
    node: str
    record: Mapping[str, Any]
    """Its capture record (sha256, sizes, exif, working_copy)."""
    colmap_name: str
    """Its name in the COLMAP database and model (a link in the staging folder)."""
    group: str
    """The camera group it belongs to (photos of a group share intrinsics)."""


@dataclass(frozen=True)
class _CameraGroup:
    label: str
    width: int
    height: int
    focal_prior: dict[str, Any] | None
    """{"focal_px", "focal_length_35mm", "source"} from EXIF, or None (COLMAP's default)."""


def _image_entry_path(entry: Any) -> str:
    return str(entry["path"]) if isinstance(entry, Mapping) else str(entry)


def _safe_name(path: str, limit: int = 60) -> str:
    stem = re.sub(r"[^A-Za-z0-9._-]+", "-", Path(path).with_suffix("").as_posix().replace("/", "_"))
    return stem.strip("-.")[:limit] or "photo"


def resolved_camera_mode(mode: str, mapper: str) -> str:
    """The camera mode ``auto`` stands for with ``mapper`` (see PosesConfig.camera_mode)."""
    if mode != "auto":
        return mode
    # Global SfM calibrates each camera's focal length from the matches of its photos alone:
    # with a camera per node (a few photos each) it placed fox's cameras a third of the scene
    # off; with one camera for the phone it was right (docs/poses.md).
    return "per-camera-model" if mapper == "global" else "per-folder"


def _group_label(record: Mapping[str, Any], mode: str) -> str:
    size = f"{record['working_width']}x{record['working_height']}"
    if mode == "single":
        return f"all {size}"
    if mode == "per-folder":
        folder = Path(record["path"]).parent.as_posix()
        return f"{folder if folder != '.' else '(top)'} {size}"
    exif = record.get("exif") or {}
    name = " ".join(str(exif[key]) for key in ("make", "model") if exif.get(key)) or "unknown"
    # The focal length tells zoom settings (and a phone's several cameras) apart.
    focal = exif.get("focal_length_35mm") or exif.get("focal_length_mm")
    lens = f" {float(focal):g} mm" if focal else ""
    return f"{name}{lens} {size}"


def _photos(capture: Mapping[str, Any], graph: nx.Graph, mode: str, order: str) -> list[_Photo]:
    """The capture photos of the graph's nodes, in the order COLMAP should see them."""
    records = {record["path"]: record for record in capture["images"]}
    node_of: dict[str, str] = {}
    for node, attributes in graph.nodes(data=True):
        entries = attributes.get("images")
        if entries is None:
            paths = [path for path, record in records.items() if record["node"] == node]
        else:
            paths = [_image_entry_path(entry) for entry in entries]
        for path in paths:
            if path in records:  # composited views are not photos of the place
                node_of.setdefault(path, str(node))
    chosen = [record for record in capture["images"] if record["path"] in node_of]
    dated = [(record.get("exif") or {}).get("datetime_original") for record in chosen]
    if order == "time" and chosen and all(dated):
        # A walk-through is a sequence in time; file names need not follow it.
        chosen = sorted(chosen, key=lambda r: (r["exif"]["datetime_original"], r["path"]))
    width = max(5, len(str(len(chosen))))
    photos: list[_Photo] = []
    for index, record in enumerate(chosen, start=1):
        suffix = Path(str(record["working_copy"])).suffix.lower() or ".jpg"
        photos.append(
            _Photo(
                path=record["path"],
                node=node_of[record["path"]],
                record=record,
                colmap_name=f"{index:0{width}d}-{_safe_name(record['path'])}{suffix}",
                group=_group_label(record, mode),
            )
        )
    return photos


def _camera_groups(photos: Sequence[_Photo]) -> tuple[dict[str, _CameraGroup], list[str]]:
    """One camera per group, with the EXIF focal length as its prior where the photos give one."""
    members: dict[str, list[_Photo]] = {}
    for photo in photos:
        members.setdefault(photo.group, []).append(photo)
    groups: dict[str, _CameraGroup] = {}
    warn: list[str] = []
    for label, group in members.items():
        width = int(group[0].record["working_width"])
        height = int(group[0].record["working_height"])
        focals: Counter[float] = Counter(
            float(value)
            for photo in group
            if (value := (photo.record.get("exif") or {}).get("focal_length_35mm")) is not None
        )
        prior: dict[str, Any] | None = None
        if focals:
            focal_35mm, _ = max(focals.items(), key=lambda item: (item[1], -item[0]))
            # A 35 mm equivalent focal length is defined on the film diagonal.
            focal_px = focal_35mm * math.hypot(width, height) / _FILM_DIAGONAL_MM
            prior = {
                "focal_px": round(focal_px, 3),
                "focal_length_35mm": round(focal_35mm, 3),
                "source": "EXIF FocalLengthIn35mmFilm",
            }
            if len(focals) > 1:
                warn.append(
                    f"camera {label!r}: its photos have different focal lengths "
                    f"({', '.join(f'{f:g} mm' for f in sorted(focals))}) but share one camera; "
                    f"{focal_35mm:g} mm is the prior. Use camera mode per-camera-model for zoomed "
                    "photos."
                )
        groups[label] = _CameraGroup(label, width, height, prior)
    return groups, warn
