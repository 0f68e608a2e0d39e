"""What a render draws from: the DOM, the workspace it was made in (photos, detections, poses),
each node's real views, and each object's compositing settings and pictures."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.composite.config import CompositeConfig, config_from_params
from real2sim.composite.cutouts import Cutout, find_cutouts, missing_cutout
from real2sim.composite.layers import Setting
from real2sim.composite.objects import object_classes, supports_for
from real2sim.composite.planes import load_level_scene
from real2sim.composite.scene import Scene
from real2sim.composite.views import View, collect_views
from real2sim.errors import InputError
from real2sim.rooms import object_id
from real2sim.workspace import OBJECTS_DIRNAME, Revision, Workspace


@dataclass
class ObjectSource:
    """How one DOM object is pasted: the compositing settings of its composite run (or the
    defaults) and its pictures."""

    setting: Setting
    cutouts: list[Cutout]
    record: str | None
    """The composites.json its settings came from (workspace-relative), if any."""


@dataclass
class Sources:
    """Everything a render of one DOM needs, read once."""

    workspace: Workspace
    dom: dict[str, Any]
    dom_path: Path
    revision: Revision
    views: dict[str, list[View]]
    """Each node's real (not synthetic) views, in graph order."""
    detections: dict[str, Any]
    scene: Scene | None
    objects: dict[str, ObjectSource] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def images_dir(self) -> Path:
        return self.workspace.images_dir

    @property
    def photos_dir(self) -> Path | None:
        return self.workspace.photos

    @property
    def canvas_config(self) -> CompositeConfig:
        """How every view is read: the original photo when the photo folder is known (checked
        against its sha256, else the working copy), so every layer has the same pixels."""
        if self.photos_dir is None:
            return CompositeConfig(object="view", resolution="working")
        return CompositeConfig(object="view", resolution="original")


def read_sources(workspace: Workspace, dom_path: Path, names: tuple[str, ...] | None) -> Sources:
    """The DOM at ``dom_path``, the revision of ``workspace`` it was made from, and the
    objects ``names`` (None: every object of the DOM) with their pictures.

    Raises InputError for a DOM that is not of this workspace, an untagged revision, an
    object the DOM does not hold, and objects no source has a picture of (the three ways)."""
    dom = documents.read_document(dom_path, expected="dom")
    revision = _revision_of(workspace, dom, dom_path)
    detections_path = workspace.output_in_chain(revision, "detections")
    if detections_path is None:
        raise InputError(
            f"{dom_path}: its graph ({revision.id}) is not tagged, so nothing is known of what "
            "its photos show; run 'real2sim tag' and 'real2sim domify' first."
        )
    detections = documents.read_document(detections_path, expected="detections")
    warnings: list[str] = []
    views = collect_views(dom["graph"], detections, None, warnings)
    poses_path = workspace.output_in_chain(revision, "poses")
    scene = None
    if poses_path is not None:
        poses = documents.read_document(poses_path, expected="poses")
        model = workspace.root / "colmap" / str((poses.get("model") or {}).get("path", ""))
        scene = load_level_scene(poses, model, detections)
    sources = Sources(workspace, dom, dom_path, revision, views, detections, scene, {}, warnings)
    poses_document = None if poses_path is None else documents.read_document(poses_path)
    for name in _chosen_objects(dom, names):
        sources.objects[name] = _object_source(sources, name, poses_document)
    _require_pictures(sources)
    return sources


def _revision_of(workspace: Workspace, dom: Mapping[str, Any], dom_path: Path) -> Revision:
    """The workspace revision whose scene graph the DOM was made from (its graph input)."""
    graph_inputs = [e for e in dom.get("inputs") or () if e.get("kind") == "scene-graph"]
    for entry in graph_inputs:
        for revision in workspace.revisions():
            if revision.file == entry.get("path") and revision.sha256 == entry.get("sha256"):
                return revision
    raise InputError(
        f"{dom_path}: this DOM was not made from a revision of the workspace {workspace.root} "
        "(its scene-graph input is not one of the workspace's revisions), so its photos are "
        "not known. Render a DOM that 'real2sim domify' wrote in this workspace."
    )


def _chosen_objects(dom: Mapping[str, Any], names: tuple[str, ...] | None) -> list[str]:
    held = [str(entry["name"]) for entry in dom["objects"]]
    if names is None:
        return held
    wanted = [object_id(name) for name in names]
    unknown = [name for name in wanted if name not in held]
    if unknown:
        raise InputError(
            f"--objects: {', '.join(unknown)} not in this DOM (its objects: {', '.join(held)})."
        )
    return list(dict.fromkeys(wanted))


def _object_source(sources: Sources, name: str, poses: Mapping[str, Any] | None) -> ObjectSource:
    """The settings of the object's newest composite run in the DOM's graph (or defaults)
    and its pictures from the three sources."""
    record_path = _composite_record(sources, name)
    config = CompositeConfig(object=name)
    if record_path is not None:
        params = documents.read_document(record_path, expected="composites").get("params") or {}
        config = config_from_params({**params, "object": name, "nodes": None})
    setting = Setting(
        config=config,
        name=name,
        preferences=tuple(supports_for(name, config.supports)),
        poses=poses,
        scene=sources.scene,
        anywhere=bool(config.anywhere),
    )
    cutouts = find_cutouts(
        config, name, object_classes(name), sources.views, sources.images_dir,
        sources.photos_dir, _assets_dir(sources.workspace, name), sources.warnings,
    )  # fmt: skip
    relative = None if record_path is None else sources.workspace.relative(record_path)
    return ObjectSource(setting, cutouts, relative)


def _composite_record(sources: Sources, name: str) -> Path | None:
    """The composites.json of the object's synthetic views in the DOM's graph, if any."""
    for node in reversed(sources.dom["graph"]["nodes"]):
        for entry in reversed(node.get("images") or []):
            if (
                isinstance(entry, Mapping)
                and entry.get("synthetic")
                and entry.get("object") == name
            ):
                folder = (sources.images_dir / str(entry["working_copy"])).parent.parent
                record = folder / "composites.json"
                if record.is_file():
                    return record
    return None


def _assets_dir(workspace: Workspace, name: str) -> Path | None:
    """Where the object's asset pictures are: the workspace's objects/, else the photos'."""
    assets = workspace.root / OBJECTS_DIRNAME
    photos = workspace.photos
    if not (assets / name).is_dir() and photos is not None:
        assets = Path(os.path.normpath(photos / OBJECTS_DIRNAME))  # no "..": it is shown
    return assets


def _require_pictures(sources: Sources) -> None:
    """InputError naming every object no source has a picture of, with the three ways."""
    missing = [name for name, source in sources.objects.items() if not source.cutouts]
    if not missing:
        return
    first = missing[0]
    ways = str(missing_cutout(first, object_classes(first), _assets_dir(sources.workspace, first),
                              None))  # fmt: skip
    have = [name for name in sources.objects if name not in missing]
    choose = f" Or draw only the objects that have one: --objects {','.join(have)}." if have else ""
    raise InputError(
        f"render: no picture of {', '.join(missing)} (the DOM puts them in the views). For "
        f"{first}: {ways[0].lower()}{ways[1:]}{choose}"
    )


def object_places(dom: Mapping[str, Any], names: list[str]) -> dict[str, list[str]]:
    """For each node, the objects ``names`` the DOM ever puts there (in ``names`` order)."""
    at: dict[str, set[str]] = {}
    for episode in dom["episodes"]:
        for name in names:
            for node in episode["paths"].get(name) or ():
                at.setdefault(str(node), set()).add(name)
    return {node: [n for n in names if n in objects] for node, objects in at.items()}


def dom_digest(dom: Mapping[str, Any]) -> str:
    """A short hash of what the DOM is (graph and objects), for cache keys."""
    return documents.sha256_json(
        json.loads(json.dumps({"graph": dom["graph"], "objects": dom["objects"]}))
    )[:16]
