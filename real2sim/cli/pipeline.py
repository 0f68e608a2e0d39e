"""The pipeline commands: ingest, build, poses, tag, composite and domify.

Each builds its stage's config from the options and calls ``real2sim.build``'s runner for it
(domify on a file calls :func:`real2sim.domify.run_file`); stages are imported inside the
command so that ``--help`` stays fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, get_args

import typer

from real2sim.build import BuildConfig
from real2sim.cli.app import command
from real2sim.cli.options import (
    DeviceOption,
    EpisodesOption,
    JsonOption,
    ManifestOption,
    MaxSizeOption,
    ModelOption,
    NewWorkspaceOption,
    PhotosArgument,
    StepsOption,
    WorkspaceOption,
    check_choice,
    check_photo_folder,
    comma_list,
    described,
    parse_box,
    revision_argument,
)
from real2sim.cli.output import (
    dom_table,
    print_dom_json,
    print_stages_json,
    print_warnings,
    show_stages,
    stage_table,
    stage_warnings,
)
from real2sim.composite.config import CompositeConfig
from real2sim.console import info, warn
from real2sim.domify import DomifyConfig
from real2sim.errors import Real2SimError
from real2sim.ingest.stage import IngestConfig
from real2sim.pipeline import default_of
from real2sim.poses.stage import CameraMode, Mapper, Matcher, PosesConfig
from real2sim.tag.config import TagConfig

if TYPE_CHECKING:
    from real2sim.pipeline import StageResult
    from real2sim.workspace import Workspace


def _choices(literal: Any) -> str:
    """``Literal["a", "b"]`` -> "One of: a, b." for an option's help."""
    return f"One of: {', '.join(get_args(literal))}."


@command("Pipeline")
def ingest(
    photos: PhotosArgument,
    workspace: NewWorkspaceOption = None,
    max_size: MaxSizeOption = default_of(IngestConfig, "max_size"),
    manifest: ManifestOption = None,
    as_json: JsonOption = False,
) -> None:
    """Read a photo folder (one subfolder per location, or a manifest) into the workspace."""
    from real2sim import build
    from real2sim.console import ImageProgress

    check_photo_folder(photos)
    build.check_build_config(build.BuildConfig(photos=photos, max_size=max_size))
    found = build.open_workspace(photos, workspace)
    with found.locked(on_wait=warn):
        with ImageProgress("ingest") as progress:
            report = build.ingest_photos(found, photos, max_size, manifest, progress).report
        print_warnings(stage_warnings([report]))
        graph = build.make_graph(found)
        assert graph.revision is not None
        found.set_head(graph.revision)
    stage_table([report, graph.report], "real2sim ingest")
    if as_json:
        print_stages_json(found.root, [report, graph.report])


@command("Pipeline")
def build(
    photos: PhotosArgument,
    workspace: NewWorkspaceOption = None,
    max_size: MaxSizeOption = default_of(IngestConfig, "max_size"),
    manifest: ManifestOption = None,
    poses: Annotated[bool, described(BuildConfig, "poses", "--poses")] = default_of(
        BuildConfig, "poses"
    ),
    require_poses: Annotated[
        bool, described(BuildConfig, "require_poses", "--require-poses")
    ] = default_of(BuildConfig, "require_poses"),
    mapper: Annotated[
        str, described(PosesConfig, "mapper", "--mapper", extra=_choices(Mapper))
    ] = default_of(BuildConfig, "mapper"),
    camera_mode: Annotated[
        str, described(PosesConfig, "camera_mode", "--camera-mode", extra=_choices(CameraMode))
    ] = default_of(BuildConfig, "camera_mode"),
    require_tags: Annotated[
        bool, described(BuildConfig, "require_tags", "--require-tags")
    ] = default_of(BuildConfig, "require_tags"),
    model: ModelOption = None,
    device: DeviceOption = default_of(TagConfig, "device"),
    scenario: Annotated[str, described(BuildConfig, "scenario", "--scenario", "-s")] = default_of(
        BuildConfig, "scenario"
    ),
    steps: StepsOption = default_of(DomifyConfig, "steps"),
    episodes: EpisodesOption = default_of(DomifyConfig, "episodes"),
    seed: Annotated[int, described(DomifyConfig, "seed", "--seed")] = default_of(
        DomifyConfig, "seed"
    ),
    accept_low: Annotated[bool, described(BuildConfig, "accept_low", "--accept-low")] = default_of(
        BuildConfig, "accept_low"
    ),
    require_rooms: Annotated[
        bool, described(DomifyConfig, "require_rooms", "--require-rooms")
    ] = default_of(DomifyConfig, "require_rooms"),
    force: Annotated[bool, described(BuildConfig, "force", "--force")] = default_of(
        BuildConfig, "force"
    ),
    as_json: JsonOption = False,
) -> None:
    """Photos -> DOM: ingest, (poses), tag, domify; resumable, redoing only what changed."""
    from real2sim import build as stage
    from real2sim.console import ImageProgress

    check_photo_folder(photos)
    check_choice("--mapper", mapper, get_args(Mapper))
    check_choice("--camera-mode", camera_mode, get_args(CameraMode))
    config = stage.BuildConfig(
        photos=photos,
        workspace=workspace,
        max_size=max_size,
        manifest=manifest,
        poses=poses,
        require_poses=require_poses,
        mapper=mapper,  # type: ignore[arg-type]
        camera_mode=camera_mode,  # type: ignore[arg-type]
        require_tags=require_tags,
        model=model,
        device=device,
        scenario=scenario,
        steps=steps,
        episodes=episodes,
        seed=seed,
        accept_low=accept_low,
        require_rooms=require_rooms,
        force=force,
    )
    try:
        with ImageProgress() as bars:
            found, reports = stage.run(config, bars.stage, on_wait=warn)
    except Real2SimError as problem:
        if problem.stages_so_far:  # what was done before the failure, and its warnings
            show_stages(problem.stages_so_far, "real2sim build (stopped)")
        raise
    show_stages(reports, "real2sim build")
    if all(report.status in ("unchanged", "skipped") for report in reports):
        info("[cyan]nothing to do:[/] the photos and parameters did not change.")
    dom = found.root / str(next(r.output for r in reports if r.stage == "domify"))
    info(f"workspace {found.root}; DOM {dom}")
    if as_json:
        print_stages_json(found.root, reports, dom=str(dom))


@command("Pipeline")
def poses(
    revision: Annotated[str | None, revision_argument("place")] = None,
    matcher: Annotated[
        str, described(PosesConfig, "matcher", "--matcher", extra=_choices(Matcher))
    ] = default_of(PosesConfig, "matcher"),
    mapper: Annotated[
        str, described(PosesConfig, "mapper", "--mapper", extra=_choices(Mapper))
    ] = default_of(PosesConfig, "mapper"),
    max_image_size: Annotated[
        int, described(PosesConfig, "max_image_size", "--max-image-size")
    ] = default_of(PosesConfig, "max_image_size"),
    threads: Annotated[int, described(PosesConfig, "threads", "--threads")] = default_of(
        PosesConfig, "threads"
    ),
    min_shared_points: Annotated[
        int, described(PosesConfig, "min_shared_points", "--min-shared-points")
    ] = default_of(PosesConfig, "min_shared_points"),
    overlap: Annotated[int, described(PosesConfig, "sequential_overlap", "--overlap")] = default_of(
        PosesConfig, "sequential_overlap"
    ),
    camera_mode: Annotated[
        str, described(PosesConfig, "camera_mode", "--camera-mode", extra=_choices(CameraMode))
    ] = default_of(PosesConfig, "camera_mode"),
    force: Annotated[bool, typer.Option("--force", help="Reconstruct again.")] = False,
    workspace: WorkspaceOption = None,
    as_json: JsonOption = False,
) -> None:
    """Recover camera poses with pycolmap: node positions, covisibility edges with distances."""
    from real2sim import build as stage
    from real2sim import poses as recovery
    from real2sim import workspace as workspaces
    from real2sim.console import ImageProgress

    check_choice("--matcher", matcher, get_args(Matcher))
    check_choice("--mapper", mapper, get_args(Mapper))
    check_choice("--camera-mode", camera_mode, get_args(CameraMode))
    found = workspaces.discover(workspace)
    with found.locked(on_wait=warn):
        parent = found.resolve_revision(revision or "head")
        config = recovery.PosesConfig(
            matcher=matcher,  # type: ignore[arg-type]
            mapper=mapper,  # type: ignore[arg-type]
            max_image_size=max_image_size,
            threads=threads,
            min_shared_points=min_shared_points,
            sequential_overlap=overlap,
            camera_mode=camera_mode,  # type: ignore[arg-type]
        )
        with ImageProgress("poses") as progress:
            step = stage.recover_poses(found, parent, config, progress=progress, force=force)
        _finish_stage(found, step, "real2sim poses", as_json)


@command("Pipeline")
def tag(
    revision: Annotated[str | None, revision_argument("tag")] = None,
    model: ModelOption = None,
    device: DeviceOption = default_of(TagConfig, "device"),
    imgsz: Annotated[int, described(TagConfig, "imgsz", "--imgsz")] = default_of(
        TagConfig, "imgsz"
    ),
    conf: Annotated[float, described(TagConfig, "conf", "--conf")] = default_of(TagConfig, "conf"),
    iou: Annotated[float, described(TagConfig, "iou", "--iou")] = default_of(TagConfig, "iou"),
    classes: Annotated[
        str | None,
        described(TagConfig, "classes", "--classes", extra="E.g. --classes cup,bottle,chair."),
    ] = None,
    batch: Annotated[int, described(TagConfig, "batch", "--batch")] = default_of(
        TagConfig, "batch"
    ),
    accept_low: Annotated[bool, described(TagConfig, "accept_low", "--accept-low")] = default_of(
        TagConfig, "accept_low"
    ),
    previews: Annotated[
        bool, typer.Option("--previews", help="Write each image with its boxes to previews/.")
    ] = False,
    force: Annotated[bool, typer.Option("--force", help="Tag again even if unchanged.")] = False,
    workspace: WorkspaceOption = None,
    as_json: JsonOption = False,
) -> None:
    """Run YOLO on every view: node objects, per-image detections, inferred rooms."""
    from real2sim import build as stage
    from real2sim import tag as tagging
    from real2sim import workspace as workspaces
    from real2sim.console import ImageProgress

    found = workspaces.discover(workspace)
    with found.locked(on_wait=warn):
        parent = found.resolve_revision(revision or "head")
        if parent.stage == "tag":  # tag the untagged graph again, not the tags on top of tags
            parent = found.resolve_revision(parent.parent or parent.id)
        config = tagging.TagConfig(
            model=model,
            device=device,
            imgsz=imgsz,
            conf=conf,
            iou=iou,
            classes=comma_list(classes, "--classes"),
            batch=batch,
            accept_low=accept_low,
        )
        with ImageProgress("tag") as progress:
            step = stage.tag_revision(found, parent, config, progress=progress, force=force)
        if previews:
            stage.write_previews(found, step)
        _finish_stage(found, step, "real2sim tag", as_json)


@command("Pipeline")
def composite(
    object_name: Annotated[str, described(CompositeConfig, "object", "--object")],
    cutout: Annotated[
        Path | None,
        described(
            CompositeConfig,
            "cutout",
            "--cutout",
            extra="The asset folder is objects/<name>/*.png in the workspace.",
            show_default=False,
        ),
    ] = None,
    box: Annotated[
        str | None, described(CompositeConfig, "box", "--box", extra="E.g. --box 10,20,200,260.")
    ] = None,
    nodes: Annotated[
        str | None, described(CompositeConfig, "nodes", "--nodes", extra="E.g. --nodes desk,sofa.")
    ] = None,
    per_node: Annotated[int, described(CompositeConfig, "per_node", "--per-node")] = default_of(
        CompositeConfig, "per_node"
    ),
    seed: Annotated[int, described(CompositeConfig, "seed", "--seed")] = default_of(
        CompositeConfig, "seed"
    ),
    blend: Annotated[str, described(CompositeConfig, "blend", "--blend")] = default_of(
        CompositeConfig, "blend"
    ),
    no_shadow: Annotated[
        bool, described(CompositeConfig, "shadow", "--no-shadow", extra="--no-shadow turns it off.")
    ] = not default_of(CompositeConfig, "shadow"),
    anywhere: Annotated[bool, described(CompositeConfig, "anywhere", "--anywhere")] = default_of(
        CompositeConfig, "anywhere"
    ),
    min_source_conf: Annotated[
        float, described(CompositeConfig, "min_source_conf", "--min-source-conf")
    ] = default_of(CompositeConfig, "min_source_conf"),
    workspace: WorkspaceOption = None,
    as_json: JsonOption = False,
) -> None:
    """Paste a portable object into the capture's photos: views, YOLO/COCO labels, a revision."""
    from real2sim import build as stage
    from real2sim import workspace as workspaces
    from real2sim.composite import CompositeConfig
    from real2sim.console import ImageProgress

    found = workspaces.discover(workspace)
    config = CompositeConfig(
        object=object_name,
        cutout=cutout,
        box=parse_box(box),
        nodes=comma_list(nodes, "--nodes"),
        per_node=per_node,
        seed=seed,
        blend=blend,  # type: ignore[arg-type]
        shadow=not no_shadow,
        anywhere=anywhere,
        min_source_conf=min_source_conf,
    )
    with found.locked(on_wait=warn):
        with ImageProgress("composite") as progress:
            step = stage.composite_object(found, found.resolve_revision("head"), config, progress)
        _finish_stage(found, step, "real2sim composite", as_json)


@command("Pipeline")
def domify(
    graph: Annotated[
        str | None,
        typer.Argument(
            help="A scene-graph or DOM file, or a workspace revision (head, r0002, ...) "
            "\\[default: the workspace's newest revision].",
            show_default=False,
        ),
    ] = None,
    scenario: Annotated[
        str,
        described(
            DomifyConfig,
            "scenario",
            "--scenario",
            "-s",
            extra="One of static, random, semi-routine or routine; or per object, e.g. "
            "'mug=routine,phone=random' (add a bare scenario for the other objects).",
        ),
    ] = str(default_of(DomifyConfig, "scenario")),
    objects: Annotated[
        str | None, described(DomifyConfig, "objects", "--objects", extra="Comma-separated.")
    ] = None,
    habits: Annotated[
        Path | None,
        typer.Option("--habits", help="YAML/JSON file: your objects and where each one lives."),
    ] = None,
    steps: StepsOption = default_of(DomifyConfig, "steps"),
    episodes: EpisodesOption = default_of(DomifyConfig, "episodes"),
    seed: Annotated[int, described(DomifyConfig, "seed", "--seed")] = default_of(
        DomifyConfig, "seed"
    ),
    require_rooms: Annotated[
        bool, described(DomifyConfig, "require_rooms", "--require-rooms")
    ] = default_of(DomifyConfig, "require_rooms"),
    output: Annotated[
        Path | None,
        typer.Option(
            "--output",
            "-o",
            help="Where to write the DOM \\[default: the workspace's doms/, or "
            "./<graph>.<scenario>.dom.json for a file].",
            show_default=False,
        ),
    ] = None,
    workspace: WorkspaceOption = None,
    as_json: JsonOption = False,
) -> None:
    """Make a Dynamic Object Map: portable objects moving on a scene graph (paper, Algorithm 1)."""
    from real2sim import build, documents
    from real2sim import domify as stage
    from real2sim import workspace as workspaces

    default_scenario, per_object = stage.parse_scenario_spec(scenario)
    config = stage.DomifyConfig(
        scenario=default_scenario,
        object_scenarios=per_object,
        objects=comma_list(objects, "--objects"),
        habits=stage.read_habits(habits) if habits else None,
        steps=steps,
        episodes=episodes,
        seed=seed,
        require_rooms=require_rooms,
    )
    path = stage.file_argument(graph)
    shadowed = stage.revision_name_shadows_a_file(graph)
    if shadowed:
        warn(shadowed)
    if path is not None:
        extra_inputs = [documents.file_input(habits, "habits")] if habits else []
        written, result = stage.run_file(config, path, output, extra_inputs)
        root, status, warnings = None, "done", list(result.warnings)
    else:
        found = workspaces.discover(workspace)
        with found.locked(on_wait=warn):
            revision = found.resolve_revision(graph or "head")
            step = build.domify_revision(found, revision, config, habits, output)
        written = step.paths["dom"]
        root, status, warnings = found.root, str(step.report.status), step.report.warnings
        if step.report.status == "unchanged":  # show the stored DOM
            info(f"[green]unchanged[/] {written} is up to date (same graph and parameters).")
    document = documents.read_document(written, expected="dom")
    if status == "done":
        print_warnings(warnings)
        dom_table(document, written)
        info(
            f"{len(document['objects'])} objects, T={steps}, E={episodes}, seed={seed}; "
            f"{len(document.get('skipped_objects', []))} skipped."
        )
    if as_json:
        print_dom_json(root, status, written, document, steps=steps, episodes=episodes, seed=seed)


def _finish_stage(found: Workspace, step: StageResult, title: str, as_json: bool) -> None:
    """After a one-stage command: its revision becomes the head; the stage's warnings, its
    table and, with --json, its summary."""
    if step.revision is not None:
        found.set_head(step.revision)
    show_stages([step.report], title)
    if as_json:
        print_stages_json(found.root, [step.report])
