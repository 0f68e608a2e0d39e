"""The pipeline commands: ingest, build, poses, tag, composite and domify.

Each builds its stage's config from the options and calls ``real2sim.build``'s runner for it
(domify on a file calls :func:`real2sim.domify.run_file`); stages are imported inside the
command so that ``--help`` stays fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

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
from real2sim.console import info

if TYPE_CHECKING:
    from real2sim.pipeline import StageResult
    from real2sim.workspace import Workspace


@command("Pipeline")
def ingest(
    photos: PhotosArgument,
    workspace: NewWorkspaceOption = None,
    max_size: MaxSizeOption = 1600,
    manifest: ManifestOption = None,
    as_json: JsonOption = False,
) -> None:
    """Read a photo folder (one subfolder per location, or a manifest) into the workspace."""
    from real2sim import build
    from real2sim.console import ImageProgress

    check_photo_folder(photos)
    build.check_build_config(build.BuildConfig(photos=photos, max_size=max_size))
    found = build.open_workspace(photos, workspace)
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
    max_size: MaxSizeOption = 1600,
    manifest: ManifestOption = None,
    poses: Annotated[
        bool, typer.Option("--poses", help="Recover camera poses (pycolmap).")
    ] = False,
    require_poses: Annotated[
        bool, typer.Option("--require-poses", help="Fail if poses cannot be recovered.")
    ] = False,
    require_tags: Annotated[
        bool, typer.Option("--require-tags", help="Fail if objects cannot be tagged.")
    ] = False,
    model: ModelOption = None,
    device: DeviceOption = "cpu",
    scenario: Annotated[
        str, typer.Option("--scenario", "-s", help="Scenario of the DOM build makes.")
    ] = "semi-routine",
    steps: StepsOption = 30,
    episodes: EpisodesOption = 20,
    seed: Annotated[int, typer.Option("--seed", help="Base seed of the episodes.")] = 0,
    force: Annotated[
        bool, typer.Option("--force", help="Redo every stage, even where nothing changed.")
    ] = False,
    as_json: JsonOption = False,
) -> None:
    """Photos -> DOM: ingest, (poses), tag, domify; resumable, redoing only what changed."""
    from real2sim import build as stage
    from real2sim.console import ImageProgress

    check_photo_folder(photos)
    config = stage.BuildConfig(
        photos=photos,
        workspace=workspace,
        max_size=max_size,
        manifest=manifest,
        poses=poses,
        require_poses=require_poses,
        require_tags=require_tags,
        model=model,
        device=device,
        scenario=scenario,
        steps=steps,
        episodes=episodes,
        seed=seed,
        force=force,
    )
    with ImageProgress() as bars:
        found, reports = stage.run(config, bars.stage)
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
        str,
        typer.Option(
            "--matcher", help="exhaustive (small captures) or sequential (ordered captures)."
        ),
    ] = "exhaustive",
    max_image_size: Annotated[
        int, typer.Option("--max-image-size", help="Long side for SIFT extraction, px.")
    ] = 1600,
    threads: Annotated[int, typer.Option("--threads", help="CPU threads; -1 uses all.")] = -1,
    min_shared_points: Annotated[
        int,
        typer.Option("--min-shared-points", help="3D points two nodes must share to be linked."),
    ] = 15,
    overlap: Annotated[
        int, typer.Option("--overlap", help="sequential: photos matched ahead of each one.")
    ] = 10,
    camera_mode: Annotated[
        str,
        typer.Option(
            "--camera-mode", help="per-folder, per-camera-model or single set of intrinsics."
        ),
    ] = "per-folder",
    force: Annotated[bool, typer.Option("--force", help="Reconstruct again.")] = False,
    workspace: WorkspaceOption = None,
    as_json: JsonOption = False,
) -> None:
    """Recover camera poses with pycolmap: node positions, covisibility edges with distances."""
    from real2sim import build as stage
    from real2sim import poses as recovery
    from real2sim import workspace as workspaces
    from real2sim.console import ImageProgress

    check_choice("--matcher", matcher, ("exhaustive", "sequential"))
    check_choice("--camera-mode", camera_mode, ("per-folder", "per-camera-model", "single"))
    found = workspaces.discover(workspace)
    parent = found.resolve_revision(revision or "head")
    config = recovery.PosesConfig(
        matcher=matcher,  # type: ignore[arg-type]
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
    device: DeviceOption = "cpu",
    imgsz: Annotated[int, typer.Option("--imgsz", help="Inference size, px.")] = 640,
    conf: Annotated[float, typer.Option("--conf", help="Minimum detection confidence.")] = 0.25,
    iou: Annotated[float, typer.Option("--iou", help="NMS IoU threshold.")] = 0.7,
    classes: Annotated[
        str | None,
        typer.Option("--classes", help="Only these classes, e.g. 'cup,bottle,chair'."),
    ] = None,
    batch: Annotated[int, typer.Option("--batch", help="Images per inference call.")] = 8,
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
    parent = found.resolve_revision(revision or "head")
    if parent.stage == "tag":  # tag the untagged graph again, not the tags on top of tags
        parent = found.resolve_revision(parent.parent or parent.id)
    config = tagging.TagConfig(
        model=model,
        device=device,
        imgsz=imgsz,
        conf=conf,
        iou=iou,
        classes=comma_list(classes),
        batch=batch,
    )
    with ImageProgress("tag") as progress:
        step = stage.tag_revision(found, parent, config, progress=progress, force=force)
    if previews:
        stage.write_previews(found, step)
    _finish_stage(found, step, "real2sim tag", as_json)


@command("Pipeline")
def composite(
    object_name: Annotated[
        str, typer.Option("--object", help="The portable object to paste into the photos.")
    ],
    cutout: Annotated[
        Path | None,
        typer.Option(
            "--cutout",
            help="An RGBA PNG of the object, or a photo of it (segmented with GrabCut) "
            "\\[default: objects/<name>/*.png in the workspace, else the capture's own views].",
            show_default=False,
        ),
    ] = None,
    box: Annotated[
        str | None,
        typer.Option("--box", help="With a photo --cutout: the object's box x1,y1,x2,y2."),
    ] = None,
    nodes: Annotated[
        str | None, typer.Option("--nodes", help="Only these nodes, e.g. 'desk,sofa'.")
    ] = None,
    per_node: Annotated[int, typer.Option("--per-node", help="Composites per node.")] = 2,
    seed: Annotated[int, typer.Option("--seed", help="Seed of placement and jitter.")] = 0,
    blend: Annotated[
        str, typer.Option("--blend", help="alpha (feathered) or poisson (cv2.seamlessClone).")
    ] = "alpha",
    no_shadow: Annotated[bool, typer.Option("--no-shadow", help="No soft contact shadow.")] = False,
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
        nodes=comma_list(nodes),
        per_node=per_node,
        seed=seed,
        blend=blend,  # type: ignore[arg-type]
        shadow=not no_shadow,
    )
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
        typer.Option(
            "--scenario",
            "-s",
            help="static, random, semi-routine or routine; or per object, "
            "e.g. 'mug=routine,phone=random' (add a bare scenario for the other objects).",
        ),
    ] = "semi-routine",
    objects: Annotated[
        str | None,
        typer.Option(
            "--objects", help="Comma-separated objects (default: the paper's 21, or the habits')."
        ),
    ] = None,
    habits: Annotated[
        Path | None,
        typer.Option("--habits", help="YAML/JSON file: your objects and where each one lives."),
    ] = None,
    steps: StepsOption = 30,
    episodes: EpisodesOption = 20,
    seed: Annotated[
        int, typer.Option("--seed", help="Episode e uses seed+e (routine: seed+1 always).")
    ] = 0,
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
        objects=comma_list(objects),
        habits=stage.read_habits(habits) if habits else None,
        steps=steps,
        episodes=episodes,
        seed=seed,
    )
    path = stage.file_argument(graph)
    if path is not None:
        extra_inputs = [documents.file_input(habits, "habits")] if habits else []
        written, result = stage.run_file(config, path, output, extra_inputs)
        root, status, warnings = None, "done", list(result.warnings)
    else:
        found = workspaces.discover(workspace)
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
