"""The stages run inside a workspace, and ``build``, which chains them exactly as the CLI does.

Each ``*_stage`` function is what the single command calls (``real2sim ingest``, ``domify``,
...); ``run`` calls the same functions in order. A stage whose inputs and parameters did not
change finds its earlier result by key and does no work.
"""

from __future__ import annotations

import dataclasses
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.errors import InputError, Real2SimError, StageUnavailable
from real2sim.workspace import Revision, Workspace, default_root, stage_key

OBJECTS_DIRNAME = "objects"
"""Folder (in the workspace or the photo folder) of object cutouts: objects/<name>/*.png."""

Progress = Callable[[int, int], None]
ProgressFor = Callable[[str], Progress]
"""Gives the progress callback of a named stage (the CLI: one rich bar per stage)."""


@dataclass
class StageReport:
    """What one stage did, for the summary table and ``--json``."""

    stage: str
    status: str
    """"done", "unchanged", "skipped" or "not available"."""
    detail: str = ""
    figures: dict[str, Any] = field(default_factory=dict)
    output: str | None = None


@dataclass(frozen=True)
class BuildConfig:
    """What ``real2sim build`` was asked to do."""

    photos: Path
    """The photo folder."""
    workspace: Path | None = None
    """Workspace folder; default ``PHOTOS/.real2sim``."""
    max_size: int = 1600
    """Long side of the working copies, in pixels."""
    manifest: Path | None = None
    """Capture manifest; default ``PHOTOS/capture.{yaml,yml,json,toml}`` when present."""
    poses: bool = False
    """Recover camera poses with pycolmap (place nodes, link them by covisibility)."""
    require_poses: bool = False
    """Fail instead of going on without poses."""
    require_tags: bool = False
    """Fail instead of going on without object tags."""
    model: str | None = None
    """Detector weights (path or ultralytics name); default $REAL2SIM_MODEL, then yolov8n.pt."""
    device: str = "cpu"
    """Where the detector runs (cpu, cuda:0, ...)."""
    scenario: str = "semi-routine"
    """Scenario of the DOM that build makes."""
    steps: int = 30
    episodes: int = 20
    seed: int = 0
    force: bool = False
    """Redo every stage even when its inputs did not change."""


def open_workspace(photos: Path, workspace: Path | None) -> Workspace:
    """The workspace for ``photos`` (made on the first successful ingest, not before).

    ``--workspace PHOTOS`` means the photo folder's own ``.real2sim/``: state is never
    written loose among the photos.
    """
    root = workspace or default_root(photos)
    if root.resolve() == photos.resolve():
        root = default_root(photos)
    return Workspace.open_for(root, photos)


def check_build_config(config: BuildConfig) -> None:
    """Refuse bad option values before any work is done."""
    from real2sim import domify

    if config.max_size < 16:
        raise InputError(
            f"--max-size must be a positive number of pixels (16 or more), got {config.max_size}."
        )
    if config.steps < 1:
        raise InputError(f"--steps must be at least 1, got {config.steps}.")
    if config.episodes < 1:
        raise InputError(f"--episodes must be at least 1, got {config.episodes}.")
    domify.parse_scenario_spec(config.scenario)


def _workspace_input(workspace: Workspace, path: Path, kind: str) -> dict[str, Any]:
    # Paths inside the workspace are recorded relative to it, so documents do not depend on
    # where the workspace lives and rebuilding elsewhere gives the same bytes.
    return {"path": workspace.relative(path), "sha256": documents.sha256_file(path), "kind": kind}


def ingest_stage(
    workspace: Workspace,
    photos: Path,
    max_size: int = 1600,
    manifest: Path | None = None,
    progress: Progress | None = None,
    force: bool = False,
) -> tuple[dict[str, Any], StageReport]:
    """Read the photo folder into ``capture.json`` (reusing every unchanged image's record
    unless ``force``)."""
    from real2sim import ingest

    previous: dict[str, Any] | None = None
    if workspace.capture_path.exists() and not force:
        try:
            previous = documents.read_document(workspace.capture_path, expected="capture")
        except Real2SimError:
            previous = None  # unreadable: redo everything, the new document replaces it
    config = ingest.IngestConfig(
        photos=photos,
        working_dir=workspace.images_dir,
        max_size=max_size,
        manifest=manifest,
        # PHOTOS/objects/<name>/*.png are cutouts of the user's objects, not a location.
        ignore=(workspace.root, photos / OBJECTS_DIRNAME),
    )
    # Only a folder this run makes may be removed again: --workspace may name an existing one.
    created = not workspace.root.exists()
    workspace.sweep_temporary_files()
    try:
        result = ingest.run(config, previous=previous, progress=progress)
    except Real2SimError:
        # Bad input (no usable image, a bad manifest): leave the photo folder as it was. An
        # interrupt keeps the working copies made so far, for the next run to reuse.
        if created:
            shutil.rmtree(workspace.root, ignore_errors=True)
        raise
    workspace.ensure(photos)
    capture = result.document
    # Recorded relative to the workspace, so another spelling of the same folder (or the
    # same photos elsewhere) gives the same document.
    capture["photos"] = workspace.relative(photos)
    unchanged = previous is not None and documents.dumps(previous) == documents.dumps(capture)
    if not unchanged:
        documents.write_document(capture, workspace.capture_path)
    report = StageReport(
        stage="ingest",
        status="unchanged" if unchanged else "done",
        detail="nothing changed in the photos" if unchanged else "",
        figures={
            "images": len(capture["images"]),
            "rejected": len(capture["rejected"]),
            "nodes": len(capture["nodes"]),
            "edges": len(capture["edges"]),
            "decoded": result.processed,
            "reused": result.reused,
        },
        output=workspace.relative(workspace.capture_path),
    )
    report.figures["warnings"] = list(result.warnings)
    return capture, report


def graph_stage(workspace: Workspace, force: bool = False) -> tuple[Revision, StageReport]:
    """The capture as a scene-graph revision (nodes, rooms, images, edges)."""
    from real2sim import ingest

    capture_input = _workspace_input(workspace, workspace.capture_path, "capture")
    key = stage_key("ingest", {}, {"capture": capture_input["sha256"]})
    existing = None if force else workspace.find_revision("ingest", key)
    if existing is not None:
        return existing, StageReport(
            "graph",
            "unchanged",
            output=existing.file,
            detail=f"revision {existing.id} is up to date",
        )
    capture = documents.read_document(workspace.capture_path, expected="capture")
    document = documents.new_document(
        "scene-graph",
        params={"source": "capture"},
        inputs=[capture_input],
        graph=ingest.scene_graph_data(capture),
    )
    revision = workspace.add_revision("ingest", document, key, parent=None)
    graph = document["graph"]
    return revision, StageReport(
        "graph",
        "done",
        detail=f"revision {revision.id}",
        figures={"nodes": len(graph["nodes"]), "edges": len(graph["edges"])},
        output=revision.file,
    )


def poses_stage(
    workspace: Workspace,
    parent: Revision,
    config: Any = None,
    requested: bool = True,
    required: bool = False,
    progress: Progress | None = None,
    force: bool = False,
    phase: Callable[[str], None] | None = None,
) -> tuple[Revision, StageReport]:
    """pycolmap on the working copies: node positions and covisibility edges, a new revision.

    When no model can be made, the graph goes on with its manifest or chain edges (the
    reason is a warning) unless ``required``.
    """
    if not requested:
        return parent, StageReport("poses", "skipped", detail="not asked for (use --poses)")
    from real2sim import poses

    config = config or poses.PosesConfig()
    capture = documents.read_document(workspace.capture_path, expected="capture")
    parent_document = documents.read_document(
        workspace.revision_path(parent), expected="scene-graph"
    )
    try:
        result = poses.run(
            config,
            capture,
            parent_document,
            images_dir=workspace.images_dir,
            work_dir=workspace.root / "colmap",
            progress=progress,
            phase=phase,
            force=force,
        )
    except poses.PoseError as problem:
        if required:
            raise
        return parent, StageReport(
            "poses",
            "failed",
            detail="no pose model (see the warning above); edges stay as they were",
            figures={"warnings": [f"pose recovery failed: {problem}"]},
        )
    graph_input = {"path": parent.file, "sha256": parent.sha256, "kind": "scene-graph"}
    capture_input = _workspace_input(workspace, workspace.capture_path, "capture")
    key = stage_key("poses", poses.config_params(config), {parent.file: parent.sha256})
    totals = result.poses.get("totals", {})
    figures: dict[str, Any] = {
        "registered": f"{totals.get('registered', '?')}/{totals.get('total', '?')}",
        "edges": len(result.graph_data["edges"]),
        "warnings": list(result.warnings),
    }
    existing = None if force else workspace.find_revision("poses", key)
    if existing is not None:
        return existing, StageReport(
            "poses",
            "unchanged",
            output=existing.file,
            figures=figures,
            detail=f"revision {existing.id} is up to date",
        )
    poses_path = workspace.root / "poses" / f"{key[:16]}.poses.json"
    documents.write_document(
        poses.poses_document(result, config, [graph_input, capture_input]), poses_path
    )
    document = documents.new_document(
        "scene-graph",
        params=poses.config_params(config),
        inputs=[graph_input, _workspace_input(workspace, poses_path, "poses")],
        graph=result.graph_data,
    )
    revision = workspace.add_revision("poses", document, key, parent=parent)
    return revision, StageReport(
        "poses", "done", detail=f"revision {revision.id}", figures=figures, output=revision.file
    )


def poses_of(workspace: Workspace, revision: Revision) -> Path | None:
    """The poses document of the newest poses revision at or above ``revision``."""
    by_id = {r.id: r for r in workspace.revisions()}
    current: Revision | None = revision
    while current is not None:
        document = documents.read_document(workspace.revision_path(current), expected="scene-graph")
        for entry in document.get("inputs", []):
            if entry.get("kind") == "poses":
                return workspace.root / entry["path"]
        current = by_id.get(current.parent) if current.parent else None
    return None


def tag_stage(
    workspace: Workspace,
    parent: Revision,
    config: Any = None,
    required: bool = False,
    previews: bool = False,
    progress: Progress | None = None,
    force: bool = False,
) -> tuple[Revision, StageReport]:
    """YOLO on every view: node objects and inferred rooms in a new revision.

    Without a model (no ``--model``, no ``$REAL2SIM_MODEL``, no network for the default) the
    stage is skipped with the reason and the fix, and the graph goes on untagged, unless
    ``required``.
    """
    from real2sim import tag

    config = config or tag.TagConfig()
    parent_document = documents.read_document(
        workspace.revision_path(parent), expected="scene-graph"
    )
    graph_input = {"path": parent.file, "sha256": parent.sha256, "kind": "scene-graph"}
    try:
        result = tag.run(
            config,
            parent_document,
            images_dir=workspace.images_dir,
            cache_dir=workspace.root / "cache" / "tag",
            previews_dir=workspace.root / "previews" if previews else None,
            progress=progress,
            inputs=[graph_input],
        )
    except tag.ModelUnavailable as problem:
        if required:
            raise StageUnavailable(f"--require-tags: {problem}") from None
        # The full reason and fix go out as a warning; the table keeps a short note.
        return parent, StageReport(
            "tag",
            "skipped",
            detail="no detector weights (see the warning above); the DOM is made untagged",
            figures={"warnings": [f"tagging skipped: {problem}"]},
        )
    key = stage_key("tag", result.detections["params"], {parent.file: parent.sha256})
    figures = {
        "images": len(result.detections["images"]),
        "tagged": result.tagged,
        "cached": result.cached,
        "warnings": list(result.warnings),
    }
    existing = None if force else workspace.find_revision("tag", key)
    if existing is not None:
        return existing, StageReport(
            "tag",
            "unchanged",
            output=existing.file,
            figures=figures,
            detail=f"revision {existing.id} is up to date",
        )
    detections_path = workspace.root / "detections" / f"{key[:16]}.detections.json"
    documents.write_document(result.detections, detections_path)
    document = result.graph_document
    document["inputs"] = [
        *document["inputs"],
        _workspace_input(workspace, detections_path, "detections"),
    ]
    revision = workspace.add_revision("tag", document, key, parent=parent)
    nodes = document["graph"]["nodes"]
    figures["nodes with objects"] = sum(1 for node in nodes if node.get("objects"))
    figures["rooms inferred"] = sum(1 for node in nodes if node.get("room_source") == "inferred")
    return revision, StageReport(
        "tag", "done", detail=f"revision {revision.id}", figures=figures, output=revision.file
    )


def detections_of(workspace: Workspace, revision: Revision) -> Path | None:
    """The detections document a tag revision was made with (None for other revisions)."""
    document = documents.read_document(workspace.revision_path(revision), expected="scene-graph")
    for entry in document.get("inputs", []):
        if entry.get("kind") == "detections":
            return workspace.root / entry["path"]
    return None


def composite_stage(
    workspace: Workspace,
    parent: Revision,
    object_name: str,
    cutout: Path | None = None,
    box: tuple[int, int, int, int] | None = None,
    nodes: tuple[str, ...] | None = None,
    per_node: int = 2,
    seed: int = 0,
    blend: str = "alpha",
    shadow: bool = True,
    progress: Progress | None = None,
) -> tuple[Revision, StageReport]:
    """Paste an object into the views of ``parent``: composites, labels, a new revision."""
    from real2sim import composite
    from real2sim.rooms import object_id

    name = object_id(object_name)
    graph_document = documents.read_document(
        workspace.revision_path(parent), expected="scene-graph"
    )
    # Compositing the same object again redoes it on the graph it was pasted into (its
    # views are replaced anyway), so an unchanged re-run finds its revision by key.
    while parent.stage == "composite" and graph_document["params"].get("object") == name:
        grandparent = next((r for r in workspace.revisions() if r.id == parent.parent), None)
        if grandparent is None:
            break
        parent = grandparent
        graph_document = documents.read_document(
            workspace.revision_path(parent), expected="scene-graph"
        )
    inputs: list[dict[str, Any]] = [
        {"path": parent.file, "sha256": parent.sha256, "kind": "scene-graph"}
    ]
    warnings: list[str] = []
    detections_path = detections_of(workspace, parent)
    if detections_path is not None:
        detections = documents.read_document(detections_path, expected="detections")
        inputs.append(_workspace_input(workspace, detections_path, "detections"))
    else:
        detections = None
        warnings.append(
            f"revision {parent.id} is not tagged: no support surfaces are known, so the "
            f"{name} goes on the lower part of each view, and the capture's own views cannot "
            "give a cutout. Run 'real2sim tag' first for both."
        )
    assets = workspace.root / OBJECTS_DIRNAME
    photos = workspace.photos
    if not (assets / name).is_dir() and photos is not None:
        assets = photos / OBJECTS_DIRNAME
    config = composite.CompositeConfig(
        object=name,
        cutout=cutout,
        box=box,
        nodes=nodes,
        per_node=per_node,
        seed=seed,
        blend=blend,  # type: ignore[arg-type]
        shadow=shadow,
    )
    result = composite.run(
        config,
        graph_document,
        detections,
        images_dir=workspace.images_dir,
        output_dir=workspace.composites_dir / name,
        assets_dir=assets,
        photos_dir=photos,
        inputs=inputs,
        progress=progress,
    )
    key = stage_key(
        "composite", composite.config_params(config), {e["path"]: e["sha256"] for e in inputs}
    )
    existing = workspace.find_revision("composite", key)
    figures = {
        "composites": len(result.composites.get("composites", [])),
        "warnings": [*warnings, *result.warnings],
    }
    if existing is not None:
        return existing, StageReport(
            "composite",
            "unchanged",
            output=existing.file,
            figures=figures,
            detail=f"revision {existing.id} is up to date",
        )
    revision = workspace.add_revision("composite", result.graph_document, key, parent=parent)
    return revision, StageReport(
        "composite",
        "done",
        detail=f"revision {revision.id}; labels in {workspace.relative(result.output_dir)}",
        figures=figures,
        output=revision.file,
    )


def domify_stage(
    workspace: Workspace,
    revision: Revision,
    config: Any,
    extra_inputs: list[dict[str, Any]] | None = None,
    output: Path | None = None,
    force: bool = False,
) -> tuple[Path, StageReport, Any]:
    """Domify a revision into ``doms/`` (or ``output``); reuse the DOM when nothing changed."""
    from real2sim import domify

    graph_input = {"path": revision.file, "sha256": revision.sha256, "kind": "scene-graph"}
    inputs = [graph_input, *(extra_inputs or [])]
    params = dataclasses.asdict(config)
    key = stage_key("domify", params, {entry["path"]: entry["sha256"] for entry in inputs})
    existing = workspace.find_dom(key) if output is None and not force else None
    if existing is not None:
        return (
            existing,
            StageReport(
                "domify",
                "unchanged",
                output=workspace.relative(existing),
                detail="the DOM is up to date",
            ),
            None,
        )
    source = documents.read_document(workspace.revision_path(revision), expected="scene-graph")
    result = domify.run(config, source, inputs)
    scenario = result.document["params"]["scenario"]
    target = output or workspace.dom_path(scenario, revision, key)
    documents.write_document(result.document, target)
    if output is None:
        workspace.add_dom(target, key, revision, scenario)
    report = StageReport(
        "domify",
        "done",
        detail=f"{scenario}, from revision {revision.id}",
        figures={
            "objects": len(result.objects),
            "skipped_objects": len(result.skipped),
            "steps": config.steps,
            "episodes": config.episodes,
            "warnings": list(result.warnings),
        },
        output=str(target) if output else workspace.relative(target),
    )
    return target, report, result


def run(
    config: BuildConfig, progress_for: ProgressFor | None = None
) -> tuple[Workspace, list[StageReport]]:
    """ingest -> (poses) -> tag -> domify, each skipped when its inputs did not change."""
    from real2sim import domify

    check_build_config(config)
    workspace = open_workspace(config.photos, config.workspace)
    reports: list[StageReport] = []
    _, report = ingest_stage(
        workspace,
        config.photos,
        config.max_size,
        config.manifest,
        progress_for("ingest") if progress_for else None,
        config.force,
    )
    reports.append(report)
    revision, report = graph_stage(workspace, config.force)
    reports.append(report)
    from real2sim import poses

    try:
        revision, report = poses_stage(
            workspace,
            revision,
            requested=config.poses or config.require_poses,
            required=config.require_poses,
            progress=progress_for("poses") if progress_for else None,
            force=config.force,
        )
    except poses.PoseError as problem:
        raise poses.PoseError(f"--require-poses: {problem}") from None
    reports.append(report)
    from real2sim import tag

    tag_config = tag.TagConfig(model=config.model, device=config.device)
    revision, report = tag_stage(
        workspace,
        revision,
        tag_config,
        config.require_tags,
        progress=progress_for("tag") if progress_for else None,
        force=config.force,
    )
    reports.append(report)
    workspace.set_head(revision)
    default, per_object = domify.parse_scenario_spec(config.scenario)
    domify_config = domify.DomifyConfig(
        scenario=default,
        object_scenarios=per_object,
        steps=config.steps,
        episodes=config.episodes,
        seed=config.seed,
    )
    _, report, _ = domify_stage(workspace, revision, domify_config, force=config.force)
    reports.append(report)
    return workspace, reports
