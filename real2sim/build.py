"""The stages inside a workspace: what each command runs, and ``build``, a loop over them.

Each function below finds a stage's inputs in the workspace (the head revision, the documents
recorded with it), then hands the stage and its full ``Config`` to :func:`pipeline.run_stage`,
which keys, skips, runs and records. ``real2sim tag`` and ``build`` call the same
:func:`tag_revision`, so a build and the single commands are one code path.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import pipeline
from real2sim.domify import DomifyConfig
from real2sim.errors import InputError, PoseError, Real2SimError
from real2sim.ingest.stage import IngestConfig
from real2sim.pipeline import Input, Progress, StageReport, StageResult, Status
from real2sim.workspace import OBJECTS_DIRNAME, Revision, Workspace, default_root

if TYPE_CHECKING:
    from real2sim.composite import CompositeConfig
    from real2sim.poses import PosesConfig
    from real2sim.poses.stage import CameraMode, Mapper
    from real2sim.tag import TagConfig

ProgressFor = Callable[[str], Progress]
"""Gives the progress callback of a named stage (the CLI: one rich bar per stage)."""

__all__ = ["OBJECTS_DIRNAME", "BuildConfig", "StageReport", "Status", "run"]


# Defaults are written once, in each stage's Config; build's flat fields repeat none.
_INGEST_DEFAULTS = IngestConfig(photos=Path("."), working_dir=Path("."))
_DOMIFY_DEFAULTS = DomifyConfig()


@dataclass(frozen=True)
class BuildConfig:
    """What ``real2sim build`` was asked to do: each stage's full config, or the few options
    the command line sets (used where a stage's config is not given)."""

    photos: Path
    """The photo folder."""
    workspace: Path | None = None
    """Workspace folder; default ``PHOTOS/.real2sim``."""
    max_size: int = _INGEST_DEFAULTS.max_size
    """Long side of the working copies, in pixels."""
    manifest: Path | None = None
    """Capture manifest; default ``PHOTOS/capture.{yaml,yml,json,toml}`` when present."""
    poses: bool = False
    """Recover camera poses with pycolmap (place nodes, link them by covisibility)."""
    require_poses: bool = False
    """Fail instead of going on without poses."""
    mapper: Mapper = "incremental"
    """The pose stage's mapper (see PosesConfig.mapper)."""
    camera_mode: CameraMode = "auto"
    """Which photos share one camera in pose recovery (see PosesConfig.camera_mode)."""
    require_tags: bool = False
    """Fail instead of going on without object tags."""
    model: str | None = None
    """Detector weights (path or ultralytics name); default $REAL2SIM_MODEL, then yolov8n.pt."""
    device: str = "cpu"
    """Where the detector runs (cpu, cuda:0, ...)."""
    scenario: str = "semi-routine"
    """Scenario of the DOM that build makes."""
    steps: int = _DOMIFY_DEFAULTS.steps
    """T, timesteps per episode of the DOM."""
    episodes: int = _DOMIFY_DEFAULTS.episodes
    """E, episodes of the DOM."""
    seed: int = _DOMIFY_DEFAULTS.seed
    """S: episode e uses seed S+e."""
    accept_low: bool = False
    """Apply tagging's low-confidence room guesses too (see TagConfig.accept_low)."""
    require_rooms: bool = False
    """Fail instead of the room fallback (see DomifyConfig.require_rooms)."""
    force: bool = False
    """Redo every stage even when its inputs did not change."""
    poses_config: PosesConfig | None = None
    """The pose stage's full config (default: PosesConfig(mapper=mapper, camera_mode=...))."""
    tag_config: TagConfig | None = None
    """The tag stage's full config (default: TagConfig(model=model, device=device))."""
    domify_config: DomifyConfig | None = None
    """The domify stage's full config (default: from scenario, steps, episodes, seed)."""


def open_workspace(photos: Path, workspace: Path | None) -> Workspace:
    """The workspace for ``photos`` (made on the first successful ingest, not before).

    ``--workspace PHOTOS`` means the photo folder's own ``.real2sim/``: state is never
    written loose among the photos.
    """
    root = workspace or default_root(photos)
    if root.resolve() == photos.resolve():
        root = default_root(photos)
    return Workspace.open_for(root, photos)


def check_photos(photos: Path) -> None:
    if not photos.exists():
        raise InputError(f"{photos}: no such folder. Give the folder that holds your photos.")
    if not photos.is_dir():
        raise InputError(f"{photos}: not a folder. Give the folder that holds your photos.")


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
    domify.check_counts(config.steps, config.episodes)  # before ingest, poses and tag run
    domify.parse_scenario_spec(config.scenario)


# --------------------------------------------------------------------------- one stage each


def ingest_photos(
    workspace: Workspace,
    photos: Path,
    max_size: int = _INGEST_DEFAULTS.max_size,
    manifest: Path | None = None,
    progress: Progress | None = None,
    force: bool = False,
) -> StageResult:
    """Read the photo folder into ``capture.json`` (unchanged images reuse their records)."""
    from real2sim import ingest

    config = ingest.IngestConfig(
        photos=photos, working_dir=workspace.images_dir, max_size=max_size, manifest=manifest
    )
    skip = (workspace.root, photos / OBJECTS_DIRNAME)
    inputs: dict[str, Input] = {
        "photos": Input(
            "photos", photos, pipeline.folder_fingerprint(photos, skip), workspace.relative(photos)
        )
    }
    if manifest is not None and manifest.is_file():
        inputs["manifest"] = pipeline.workspace_input(workspace, manifest, "manifest")
    if workspace.capture_path.is_file() and not force:
        inputs["previous"] = replace(
            pipeline.workspace_input(workspace, workspace.capture_path, "capture"), keyed=False
        )
    with workspace.locked():
        # Only a folder this run makes may be removed again: --workspace may name an existing
        # one. Under the lock: no other run is writing there.
        created = workspace.made_by_this_run and not workspace.exists
        workspace.sweep_temporary_files()
        try:
            return pipeline.run_stage(workspace, ingest.INGEST, config, inputs, force=force)
        except Real2SimError:
            # Bad input (no usable image, a bad manifest): leave the photo folder as it was. An
            # interrupt keeps the working copies made so far, for the next run to reuse.
            if created:
                shutil.rmtree(workspace.root, ignore_errors=True)
            raise


def make_graph(workspace: Workspace, force: bool = False) -> StageResult:
    """The capture as the first scene-graph revision (nodes, rooms, images, edges)."""
    from real2sim import ingest
    from real2sim.room_choices import choices_path

    inputs = {"capture": pipeline.workspace_input(workspace, workspace.capture_path, "capture")}
    if choices_path(workspace).is_file():  # the user's room decisions (real2sim rooms set)
        inputs["choices"] = pipeline.workspace_input(
            workspace, choices_path(workspace), "room-choices"
        )
    return pipeline.run_stage(workspace, ingest.GRAPH, None, inputs, force=force)


def recover_poses(
    workspace: Workspace,
    parent: Revision,
    config: PosesConfig | None = None,
    required: bool = True,
    progress: Progress | None = None,
    force: bool = False,
) -> StageResult:
    """pycolmap on the working copies: node positions and covisibility edges, a new revision."""
    from real2sim import poses

    stage = poses.PosesStage(required=required, reuse_reconstruction=not force)
    inputs = {
        "graph": pipeline.revision_input(workspace, parent),
        "capture": pipeline.workspace_input(workspace, workspace.capture_path, "capture"),
    }
    return pipeline.run_stage(
        workspace,
        stage,
        config or poses.PosesConfig(),
        inputs,
        parent=parent,
        force=force,
        progress=progress,
    )


def tag_revision(
    workspace: Workspace,
    parent: Revision,
    config: TagConfig | None = None,
    required: bool = True,
    progress: Progress | None = None,
    force: bool = False,
) -> StageResult:
    """YOLO on every view: node objects and inferred rooms in a new revision.

    Without a model (no ``--model``, no ``$REAL2SIM_MODEL``, no network for the default) the
    stage is skipped with the reason and the fix, and the graph goes on untagged, unless
    ``required``.
    """
    from real2sim import tag

    return pipeline.run_stage(
        workspace,
        tag.TagStage(required=required, fresh=force),
        config or tag.TagConfig(),
        {"graph": pipeline.revision_input(workspace, parent)},
        parent=parent,
        force=force,
        progress=progress,
    )


def composite_parent(workspace: Workspace, revision: Revision, name: str) -> Revision:
    """The revision to paste ``name`` into: compositing the same object again redoes it on
    the graph it was pasted into (its views are replaced anyway), not on top of itself."""
    from real2sim import documents

    current = revision
    while current.stage == "composite" and current.parent:
        document = documents.read_document(workspace.revision_path(current), "scene-graph")
        grandparent = workspace.revision_by_id(current.parent)
        if document["params"].get("object") != name or grandparent is None:
            break
        current = grandparent
    return current


def composite_object(
    workspace: Workspace,
    revision: Revision,
    config: CompositeConfig,
    progress: Progress | None = None,
    force: bool = False,
) -> StageResult:
    """Paste an object into the views of ``revision``: composites, labels, a new revision."""
    from real2sim import composite
    from real2sim.rooms import object_id

    name = object_id(config.object)
    parent = composite_parent(workspace, revision, name)
    inputs: dict[str, Input] = {"graph": pipeline.revision_input(workspace, parent)}
    warnings: list[str] = []
    detections = workspace.output_in_chain(parent, "detections")
    if detections is not None:
        inputs["detections"] = pipeline.workspace_input(workspace, detections, "detections")
    else:
        warnings.append(
            f"revision {parent.id} is not tagged: no detected support is known, so only the "
            "supports marked in the capture manifest and planes fitted to the poses' points "
            f"hold the {name} (the lower part of each view only with --anywhere), and the "
            "capture's own views cannot give a cutout. Run 'real2sim tag' first for both."
        )
    poses = workspace.output_in_chain(parent, "poses")
    if poses is not None:
        inputs["poses"] = pipeline.workspace_input(workspace, poses, "poses")
    # The newest DOM of this very revision: objects go to the nodes it puts them at, and the
    # composite revision names the DOM it was made for.
    dom = next((d for d in reversed(workspace.index["doms"]) if d["revision"] == parent.id), None)
    if dom is not None:
        inputs["dom"] = pipeline.workspace_input(workspace, workspace.root / dom["file"], "dom")
    assets = workspace.root / OBJECTS_DIRNAME
    photos = workspace.photos
    if not (assets / name).is_dir() and photos is not None:
        assets = photos / OBJECTS_DIRNAME
    if (assets / name).is_dir():
        folder = assets / name
        inputs["assets"] = Input(
            "cutouts", assets, pipeline.folder_fingerprint(folder), workspace.relative(folder)
        )
    if config.cutout is not None and Path(config.cutout).is_file():
        inputs["cutout"] = pipeline.workspace_input(workspace, Path(config.cutout), "cutout")
    if photos is not None:
        inputs["photos"] = Input("photos", photos, "", workspace.relative(photos), keyed=False)
    result = pipeline.run_stage(
        workspace,
        composite.COMPOSITE,
        config,
        inputs,
        parent=parent,
        force=force,
        progress=progress,
    )
    result.report.warnings[:0] = warnings
    return result


def domify_revision(
    workspace: Workspace,
    revision: Revision,
    config: DomifyConfig,
    habits: Path | None = None,
    output: Path | None = None,
    force: bool = False,
) -> StageResult:
    """Domify a revision into ``doms/`` (or ``output``); the DOM found again when unchanged."""
    from real2sim import domify

    inputs = {"graph": pipeline.revision_input(workspace, revision)}
    if habits is not None:
        inputs["habits"] = pipeline.workspace_input(workspace, habits, "habits")
    return pipeline.run_stage(
        workspace, domify.DOMIFY, config, inputs, parent=revision, output=output, force=force
    )


def write_previews(workspace: Workspace, step: StageResult) -> list[Path]:
    """Every view of a tag run with its boxes, as JPEGs in the workspace's ``previews/``."""
    from real2sim import documents
    from real2sim.show.views import write_previews as draw

    detections = step.paths.get("detections")
    if detections is None:
        return []
    document = documents.read_document(detections, expected="detections")
    return draw(document, workspace.images_dir, workspace.root / "previews")


# --------------------------------------------------------------------------- build


def run(
    config: BuildConfig,
    progress_for: ProgressFor | None = None,
    on_wait: Callable[[str], None] | None = None,
) -> tuple[Workspace, list[StageReport]]:
    """ingest -> graph -> (poses) -> tag -> domify through the one runner, each stage with its
    full config, each skipped before any work when its inputs and parameters did not change.

    The whole build holds the workspace's lock: another run is waited for (``on_wait`` is told
    whom for), or refused at once with ``$REAL2SIM_NO_WAIT=1``."""
    check_build_config(config)
    workspace = open_workspace(config.photos, config.workspace)
    reports: list[StageReport] = []
    with workspace.locked(on_wait=on_wait):
        try:
            _build_stages(workspace, config, progress_for, reports)
        except Real2SimError as problem:
            failed = _BUILD_ORDER[min(len(reports), len(_BUILD_ORDER) - 1)]
            shown = str(problem) if len(str(problem)) <= 120 else str(problem)[:117] + "..."
            problem.stages_so_far = [*reports, StageReport(failed, Status.FAILED, shown)]
            raise
    return workspace, reports


# The stages of a build in the order they report (a failure is the stage after the last report).
_BUILD_ORDER = ("ingest", "graph", "poses", "tag", "domify")


def _build_stages(
    workspace: Workspace,
    config: BuildConfig,
    progress_for: ProgressFor | None,
    reports: list[StageReport],
) -> None:
    from real2sim import tag

    def bar(name: str) -> Progress | None:
        return progress_for(name) if progress_for else None

    step = ingest_photos(
        workspace, config.photos, config.max_size, config.manifest, bar("ingest"), config.force
    )
    reports.append(step.report)
    step = make_graph(workspace, config.force)
    reports.append(step.report)
    revision = _revision(step)
    if config.poses or config.require_poses:
        from real2sim import poses

        try:
            step = recover_poses(
                workspace,
                revision,
                config.poses_config
                or poses.PosesConfig(mapper=config.mapper, camera_mode=config.camera_mode),
                required=config.require_poses,
                progress=bar("poses"),
                force=config.force,
            )
        except PoseError as problem:
            raise PoseError(f"--require-poses: {problem}") from None
        revision = _revision(step, revision)
        reports.append(step.report)
        if step.report.status in (Status.DONE, Status.UNCHANGED):
            _drop_chain_warning(reports[0])
    else:
        reports.append(StageReport("poses", Status.SKIPPED, "not asked for (use --poses)"))
    tag_config = config.tag_config or tag.TagConfig(
        model=config.model, device=config.device, accept_low=config.accept_low
    )
    step = _tag_for_build(workspace, revision, tag_config, config, bar("tag"))
    revision = _revision(step, revision)
    reports.append(step.report)
    head = settle_head(workspace, revision, config.force)
    step = domify_revision(workspace, head, _domify_config(config), force=config.force)
    if head != revision:  # said, so that a kept head is never a surprise
        kept = f"of head {head.id}, made on top of {revision.id}"
        step.report.detail = "; ".join(part for part in (step.report.detail, kept) if part)
    reports.append(step.report)


def settle_head(workspace: Workspace, built: Revision, force: bool = False) -> Revision:
    """Where a build leaves ``head``, and the revision it domifies: ``built`` (the revision its
    stages ended on), unless ``head`` is already a newer revision made on top of it (a
    composite): a later build keeps that one, so the composites stay in what later commands
    read. ``force`` (a build redone from scratch) always ends on ``built``."""
    head = workspace.head()
    if not force and head is not None and workspace.descends_from(head, built):
        return head
    workspace.set_head(built)
    return built


def _drop_chain_warning(ingest_report: StageReport) -> None:
    """Poses placed the edges: ingest's "no edges given, linked in a chain" is no longer true."""
    ingest_report.warnings = [
        line for line in ingest_report.warnings if not line.startswith("no edges given")
    ]


def _tag_for_build(
    workspace: Workspace,
    revision: Revision,
    tag_config: TagConfig,
    config: BuildConfig,
    progress: Progress | None,
) -> StageResult:
    from real2sim.errors import ModelUnavailable, StageUnavailable

    # A model the user named (--model, $REAL2SIM_MODEL) that cannot be had is an error with its
    # own cause, never a silent skip; only the default may be skipped (then the graph goes on).
    from real2sim.tag.model import names_a_model

    named = names_a_model(tag_config.model)
    try:
        return tag_revision(
            workspace,
            revision,
            tag_config,
            required=config.require_tags or named,
            progress=progress,
            force=config.force,
        )
    except ModelUnavailable as problem:
        if config.require_tags:
            raise StageUnavailable(f"--require-tags: {problem}") from None
        raise


def _domify_config(config: BuildConfig) -> DomifyConfig:
    from real2sim import domify

    if config.domify_config is not None:
        return config.domify_config
    default, per_object = domify.parse_scenario_spec(config.scenario)
    return domify.DomifyConfig(
        scenario=default,
        object_scenarios=per_object,
        steps=config.steps,
        episodes=config.episodes,
        seed=config.seed,
        require_rooms=config.require_rooms,
    )


def _revision(step: StageResult, fallback: Revision | None = None) -> Revision:
    revision = step.revision or fallback
    if revision is None:  # pragma: no cover - every revision stage returns one or its parent
        raise Real2SimError(f"{step.report.stage}: no scene-graph revision to go on from.")
    return revision


def report_figures(report: StageReport) -> dict[str, Any]:
    """The figures of a report with its warnings, as ``--json`` and older callers saw them."""
    return {**report.figures, "warnings": list(report.warnings)}


def poses_of(workspace: Workspace, revision: Revision) -> Path | None:
    """The poses document of the newest poses revision at or above ``revision`` (the index)."""
    return workspace.output_in_chain(revision, "poses")


def detections_of(workspace: Workspace, revision: Revision) -> Path | None:
    """The detections document ``revision``'s views were tagged with (the index)."""
    return workspace.output_in_chain(revision, "detections")
