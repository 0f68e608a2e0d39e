"""The command line: parse arguments into a stage's config, call the stage, show the result.

Nothing heavy is imported at module level, so ``real2sim --help`` starts fast; every command
imports its stage inside the function.
"""

from __future__ import annotations

import functools
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from real2sim import __version__
from real2sim.console import console, detail, error, info, verbosity, warn
from real2sim.errors import Real2SimError

app = typer.Typer(
    name="real2sim",
    help=(
        "Turn photos of a real place into a [bold]Dynamic Object Map[/] (DOM): a topological "
        "graph whose portable objects move the way people move them."
    ),
    rich_markup_mode="rich",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

F = TypeVar("F", bound=Callable[..., Any])


def reports_errors(function: F) -> F:
    """Turn real2sim errors into one red line and exit status 1 (a traceback only with -v)."""

    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return function(*args, **kwargs)
        except Real2SimError as problem:
            if verbosity.level >= 1:
                console.print_exception()
            error(str(problem))
            raise typer.Exit(code=1) from None
        except KeyboardInterrupt:
            error("interrupted; files already written are complete, nothing was half-written.")
            raise typer.Exit(code=130) from None
        except (typer.Exit, typer.Abort, SystemExit):
            raise
        except Exception as problem:  # a bug, not bad input: still one line unless -v
            if verbosity.level >= 1:
                console.print_exception()
            error(
                f"internal error ({type(problem).__name__}: {problem}). This is a bug in "
                "real2sim; rerun with -v for the traceback and report it."
            )
            raise typer.Exit(code=1) from None

    return wrapper  # type: ignore[return-value]


def _version(value: bool) -> None:
    if value:
        typer.echo(f"real2sim {__version__}")
        raise typer.Exit()


@app.callback()
def main_options(
    verbose: Annotated[
        int, typer.Option("--verbose", "-v", count=True, help="More detail; tracebacks on errors.")
    ] = 0,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Only errors.")] = False,
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version."),
    ] = False,
) -> None:
    verbosity.level = -1 if quiet else verbose


def _print_json(data: Any) -> None:
    sys.stdout.write(json.dumps(data, indent=2, ensure_ascii=False) + "\n")
    sys.stdout.flush()


def _print_warnings(warnings: Any) -> None:
    for message in warnings:
        warn(message)


WorkspaceOption = Annotated[
    Path | None,
    typer.Option(
        "--workspace",
        "-w",
        help="Workspace folder \\[default: found from here: ./.real2sim, a parent's, or the one "
        "in a subfolder; or $REAL2SIM_WORKSPACE].",
        show_default=False,
    ),
]


PhotosArgument = Annotated[Path, typer.Argument(help="The photo folder.", show_default=False)]
NewWorkspaceOption = Annotated[
    Path | None,
    typer.Option(
        "--workspace",
        "-w",
        help="Workspace folder \\[default: PHOTOS/.real2sim].",
        show_default=False,
    ),
]
MaxSizeOption = Annotated[
    int, typer.Option("--max-size", help="Long side of the working copies, px.")
]
ManifestOption = Annotated[
    Path | None,
    typer.Option(
        "--manifest",
        help="Capture manifest \\[default: PHOTOS/capture.yaml|json|toml].",
        show_default=False,
    ),
]
ModelOption = Annotated[
    str | None,
    typer.Option(
        "--model",
        "-m",
        help="Detector weights: a path (.pt, .onnx, .tflite, OpenVINO folder) or an ultralytics "
        "name \\[default: $REAL2SIM_MODEL, else yolov8n.pt, downloaded where there is network].",
        show_default=False,
    ),
]
DeviceOption = Annotated[
    str, typer.Option("--device", help="Where the detector runs: cpu, cuda:0, ...")
]

# --------------------------------------------------------------------------- ingest, build, log


def _stage_table(reports: list[Any], title: str = "real2sim build") -> None:
    from rich.table import Table

    if verbosity.level < 0:
        return
    table = Table(title=title)
    for column in ("stage", "status", "figures", "output / note"):
        table.add_column(column)
    colours = {"done": "green", "unchanged": "cyan", "skipped": "dim", "not available": "yellow"}
    for report in reports:
        figures = ", ".join(
            f"{key} {value}" for key, value in report.figures.items() if key != "warnings"
        )
        note = report.output or report.detail
        if report.output and report.detail:
            note = f"{report.output} ({report.detail})"
        colour = colours.get(report.status, "white")
        table.add_row(report.stage, f"[{colour}]{report.status}[/]", figures, note)
    console.print(table)


def _report_json(report: Any) -> dict[str, Any]:
    return {
        "stage": report.stage,
        "status": report.status,
        "detail": report.detail,
        "figures": report.figures,
        "output": report.output,
    }


@app.command(rich_help_panel="Pipeline")
@reports_errors
def ingest(
    photos: PhotosArgument,
    workspace: NewWorkspaceOption = None,
    max_size: MaxSizeOption = 1600,
    manifest: ManifestOption = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print a JSON summary on stdout.")
    ] = False,
) -> None:
    """Read a photo folder (one subfolder per location, or a manifest) into the workspace."""
    from real2sim import build
    from real2sim.console import ImageProgress

    _check_photos(photos)
    build.check_build_config(build.BuildConfig(photos=photos, max_size=max_size))
    found = build.open_workspace(photos, workspace)
    with ImageProgress("ingest") as progress:
        _, report = build.ingest_stage(found, photos, max_size, manifest, progress)
    _print_warnings(report.figures.get("warnings", []))
    revision, graph_report = build.graph_stage(found)
    found.set_head(revision)
    _stage_table([report, graph_report], "real2sim ingest")
    if as_json:
        _print_json(
            {
                "workspace": str(found.root),
                "stages": [_report_json(report), _report_json(graph_report)],
            }
        )


def _check_photos(photos: Path) -> None:
    from real2sim.errors import InputError

    if not photos.exists():
        raise InputError(f"{photos}: no such folder. Give the folder that holds your photos.")
    if not photos.is_dir():
        raise InputError(f"{photos}: not a folder. Give the folder that holds your photos.")


@app.command(rich_help_panel="Pipeline")
@reports_errors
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
    steps: Annotated[int, typer.Option("--steps", "-T", help="Timesteps per episode.")] = 30,
    episodes: Annotated[int, typer.Option("--episodes", "-E", help="Number of episodes.")] = 20,
    seed: Annotated[int, typer.Option("--seed", help="Base seed of the episodes.")] = 0,
    force: Annotated[
        bool, typer.Option("--force", help="Redo every stage, even where nothing changed.")
    ] = False,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print a JSON summary on stdout.")
    ] = False,
) -> None:
    """Photos -> DOM: ingest, (poses), tag, domify; resumable, redoing only what changed."""
    from real2sim import build as stage
    from real2sim.console import ImageProgress

    _check_photos(photos)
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
    for report in reports:
        _print_warnings(report.figures.get("warnings", []))
    _stage_table(reports)
    if all(report.status in ("unchanged", "skipped", "not available") for report in reports):
        info("[cyan]nothing to do:[/] the photos and parameters did not change.")
    dom = found.root / str(next(r.output for r in reports if r.stage == "domify"))
    info(f"workspace {found.root}; DOM {dom}")
    if as_json:
        _print_json(
            {
                "workspace": str(found.root),
                "dom": str(dom),
                "stages": [_report_json(report) for report in reports],
            }
        )


@app.command(rich_help_panel="Pipeline")
@reports_errors
def poses(
    revision: Annotated[
        str | None,
        typer.Argument(
            help="The workspace revision to place (head, r0001, ...) \\[default: head].",
            show_default=False,
        ),
    ] = None,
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
    as_json: Annotated[
        bool, typer.Option("--json", help="Print a JSON summary on stdout.")
    ] = False,
) -> None:
    """Recover camera poses with pycolmap: node positions, covisibility edges with distances."""
    from real2sim import build as stage
    from real2sim import poses as recovery
    from real2sim import workspace as workspaces
    from real2sim.console import ImageProgress
    from real2sim.errors import InputError

    if matcher not in ("exhaustive", "sequential"):
        raise InputError(f"--matcher: {matcher!r}; use exhaustive or sequential.")
    if camera_mode not in ("per-folder", "per-camera-model", "single"):
        raise InputError(
            f"--camera-mode: {camera_mode!r}; use per-folder, per-camera-model or single."
        )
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
        new_revision, report = stage.poses_stage(
            found,
            parent,
            config,
            requested=True,
            required=True,
            progress=progress,
            force=force,
            phase=lambda name: progress.describe(f"poses: {name}"),
        )
    found.set_head(new_revision)
    _print_warnings(report.figures.get("warnings", []))
    _stage_table([report], "real2sim poses")
    if as_json:
        _print_json({"workspace": str(found.root), "stages": [_report_json(report)]})


@app.command(rich_help_panel="Pipeline")
@reports_errors
def tag(
    revision: Annotated[
        str | None,
        typer.Argument(
            help="The workspace revision to tag (head, r0001, ...) \\[default: head].",
            show_default=False,
        ),
    ] = None,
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
    as_json: Annotated[
        bool, typer.Option("--json", help="Print a JSON summary on stdout.")
    ] = False,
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
        classes=tuple(c.strip() for c in classes.split(",") if c.strip()) if classes else None,
        batch=batch,
    )
    with ImageProgress("tag") as progress:
        new_revision, report = stage.tag_stage(
            found,
            parent,
            config,
            required=True,
            previews=previews,
            progress=progress,
            force=force,
        )
    found.set_head(new_revision)
    _print_warnings(report.figures.get("warnings", []))
    _stage_table([report], "real2sim tag")
    if as_json:
        _print_json({"workspace": str(found.root), "stages": [_report_json(report)]})


@app.command(rich_help_panel="Documents")
@reports_errors
def log(
    workspace: WorkspaceOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the history as JSON.")] = False,
) -> None:
    """List the workspace's scene-graph revisions and DOMs, oldest first."""
    from rich.table import Table

    from real2sim import workspace as workspaces

    found = workspaces.discover(workspace)
    revisions = found.revisions()
    doms = found.index["doms"]
    results = _evaluation_results(found.results_dir)
    if as_json:
        _print_json(
            {
                "workspace": str(found.root),
                "revisions": [r.__dict__ for r in revisions],
                "doms": doms,
                "results": results,
            }
        )
        return
    table = Table(title=f"revisions in {found.root}")
    for column in ("revision", "stage", "parent", "file"):
        table.add_column(column)
    current = found.head()
    head = current.id if current is not None else None
    for revision in revisions:
        marker = " (head)" if revision.id == head else ""
        table.add_row(revision.id + marker, revision.stage, revision.parent or "-", revision.file)
    console.print(table)
    if doms:
        dom_table = Table(title="DOMs")
        for column in ("file", "scenario", "from revision"):
            dom_table.add_column(column)
        for entry in doms:
            dom_table.add_row(entry["file"], entry["scenario"], entry["revision"])
        console.print(dom_table)
    if results:
        results_table = Table(title="evaluations (real2sim evaluate)")
        for column in ("file", "agents", "scenarios", "starts x episodes"):
            results_table.add_column(column)
        for entry in results:
            results_table.add_row(
                entry["file"],
                ", ".join(entry["agents"]),
                ", ".join(entry["scenarios"]),
                entry["size"],
            )
        console.print(results_table)


def _evaluation_results(folder: Path) -> list[dict[str, Any]]:
    """What each results file in ``folder`` evaluated; unreadable files are listed as such."""
    entries: list[dict[str, Any]] = []
    for path in sorted(folder.glob("*.results.json")) if folder.is_dir() else []:
        entry: dict[str, Any] = {"file": f"results/{path.name}", "agents": [], "scenarios": []}
        try:
            params = json.loads(path.read_text(encoding="utf-8"))["params"]
            entry.update(
                agents=[str(a) for a in params["agents"]],
                scenarios=[str(s) for s in params["scenarios"]],
                size=f"{params['starts']} x {params['episodes']}",
            )
        except (OSError, ValueError, KeyError, TypeError):
            entry["size"] = "unreadable"
        entries.append(entry)
    return entries


@app.command(rich_help_panel="Pipeline")
@reports_errors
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
    as_json: Annotated[
        bool, typer.Option("--json", help="Print a JSON summary on stdout.")
    ] = False,
) -> None:
    """Paste a portable object into the capture's photos: views, YOLO/COCO labels, a revision."""
    from real2sim import build as stage
    from real2sim import workspace as workspaces
    from real2sim.console import ImageProgress

    found = workspaces.discover(workspace)
    with ImageProgress("composite") as progress:
        revision, report = stage.composite_stage(
            found,
            found.resolve_revision("head"),
            object_name=object_name,
            cutout=cutout,
            box=_parse_box(box),
            nodes=tuple(n.strip() for n in nodes.split(",") if n.strip()) if nodes else None,
            per_node=per_node,
            seed=seed,
            blend=blend,
            shadow=not no_shadow,
            progress=progress,
        )
    found.set_head(revision)
    _print_warnings(report.figures.get("warnings", []))
    _stage_table([report], "real2sim composite")
    if as_json:
        _print_json({"workspace": str(found.root), "stages": [_report_json(report)]})


def _parse_box(text: str | None) -> tuple[int, int, int, int] | None:
    from real2sim.errors import InputError

    if text is None:
        return None
    parts = [part.strip() for part in text.split(",")]
    try:
        x1, y1, x2, y2 = (int(float(part)) for part in parts)
    except ValueError:
        raise InputError(f"--box: {text!r} is not x1,y1,x2,y2 (four numbers, pixels).") from None
    if x2 <= x1 or y2 <= y1:
        raise InputError(f"--box: {text!r} has no area (x2 must exceed x1, y2 must exceed y1).")
    return (x1, y1, x2, y2)


@app.command(rich_help_panel="Pipeline")
@reports_errors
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
    steps: Annotated[int, typer.Option("--steps", "-T", help="Timesteps per episode.")] = 30,
    episodes: Annotated[int, typer.Option("--episodes", "-E", help="Number of episodes.")] = 20,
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
    as_json: Annotated[
        bool, typer.Option("--json", help="Print a JSON summary on stdout.")
    ] = False,
) -> None:
    """Make a Dynamic Object Map: portable objects moving on a scene graph (paper, Algorithm 1)."""
    from real2sim import build, documents
    from real2sim import domify as stage
    from real2sim import workspace as workspaces

    default_scenario, per_object = stage.parse_scenario_spec(scenario)
    config = stage.DomifyConfig(
        scenario=default_scenario,
        object_scenarios=per_object,
        objects=tuple(filter(None, (name.strip() for name in objects.split(","))))
        if objects
        else None,
        habits=stage.read_habits(habits) if habits else None,
        steps=steps,
        episodes=episodes,
        seed=seed,
    )
    extra_inputs = [documents.file_input(habits, "habits")] if habits else []
    if graph is not None and (Path(graph).exists() or graph.endswith(".json")):
        path = Path(graph)
        source = documents.read_document(path, expected=("scene-graph", "dom"))
        inputs = [documents.file_input(path, documents.kind_of(source)), *extra_inputs]
        result = stage.run(config, source, inputs)
        if output is None:
            name = str(source["graph"]["graph"].get("name") or path.name.split(".")[0])
            safe_name = re.sub(r"[^\w.-]+", "_", name).strip("._") or "graph"
            output = Path(f"{safe_name}.{result.document['params']['scenario']}.dom.json")
        documents.write_document(result.document, output)
        written, status = output, "done"
    else:
        found = workspaces.discover(workspace)
        revision = found.resolve_revision(graph or "head")
        written, report, result = build.domify_stage(found, revision, config, extra_inputs, output)
        status = report.status
        if result is None:  # unchanged: show the stored DOM
            info(f"[green]unchanged[/] {written} is up to date (same graph and parameters).")
    if result is not None:
        _print_warnings(result.warnings)
        _show_dom_table(result.document, written)
        info(
            f"{len(result.objects)} objects, T={steps}, E={episodes}, seed={seed}; "
            f"{len(result.skipped)} skipped."
        )
    if as_json:
        document = result.document if result is not None else documents.read_document(written)
        _print_json(
            {
                "status": status,
                "output": str(written),
                "objects": [entry["name"] for entry in document["objects"]],
                "skipped": list(document.get("skipped_objects", [])),
                "warnings": list(document.get("warnings", [])),
                "steps": steps,
                "episodes": episodes,
                "seed": seed,
            }
        )


def _show_dom_table(document: dict[str, Any], written: Path) -> None:
    from rich.table import Table

    if verbosity.level < 0:
        return
    rooms_present = {node["room"] for node in document["graph"]["nodes"]}
    table = Table(title=f"DOM written to {written}")
    for column in ("object", "scenario", "places in this graph", "destinations"):
        table.add_column(column)
    for entry in document["objects"]:
        places = [room for room in entry["rooms"] if room in rooms_present] + entry["nodes"]
        if entry["scenario"] == "random":
            places = ["any node"]
        table.add_row(
            entry["name"], entry["scenario"], ", ".join(places), str(entry["destinations"])
        )
    console.print(table)


# --------------------------------------------------------------------------- evaluate


@app.command(rich_help_panel="Pipeline")
@reports_errors
def evaluate(
    doms: Annotated[
        list[str] | None,
        typer.Argument(
            help="DOM files or folders of *.dom.json, one per scenario and graph (several graphs "
            "are pooled) \\[default: the workspace's newest DOMs].",
            show_default=False,
        ),
    ] = None,
    agents: Annotated[
        str,
        typer.Option(
            "--agents",
            "-a",
            help="Comma-separated: random, oracle (greedy, knows every position), tap "
            "(transit-aware heuristic), ppo (MaskablePPO, distance reward), tap-ppo "
            "(interception + finding rewards); your own as module:Class or file.py:Class.",
        ),
    ] = "random,oracle,tap,ppo,tap-ppo",
    starts: Annotated[int, typer.Option("--starts", "-r", help="|r|: start nodes per graph.")] = 10,
    episodes: Annotated[
        int, typer.Option("--episodes", "-E", help="E: episodes per start (the DOMs' first E).")
    ] = 20,
    scenarios: Annotated[
        str | None,
        typer.Option(
            "--scenarios",
            help="Dynamic scenarios to run, e.g. random,semi-routine,routine; those not given "
            "as DOMs are made with domify from a given one \\[default: the DOMs' scenarios]. "
            "The static baseline always runs.",
            show_default=False,
        ),
    ] = None,
    no_stay: Annotated[
        bool, typer.Option("--no-stay", help="Every move goes to a neighbour (no staying).")
    ] = False,
    train_steps: Annotated[
        int, typer.Option("--train-steps", help="MaskablePPO steps per learned agent and DOM.")
    ] = 50_000,
    seed: Annotated[
        int, typer.Option("--seed", help="Seed of the start nodes, the random agents and training.")
    ] = 0,
    sample_policies: Annotated[
        bool,
        typer.Option(
            "--sample-policies",
            help="Learned agents draw each move from the policy (seeded) instead of taking the "
            "most probable one.",
        ),
    ] = False,
    policies: Annotated[
        Path | None,
        typer.Option(
            "--policies",
            help="Where trained policies are kept and reused \\[default: the workspace's "
            "policies/, else policies/ beside the results].",
            show_default=False,
        ),
    ] = None,
    trajectories: Annotated[
        bool,
        typer.Option("--trajectories", help="Store every trajectory and an aligned optimal one."),
    ] = False,
    threads: Annotated[int, typer.Option("--threads", help="torch threads for the policies.")] = 1,
    output: Annotated[
        Path | None,
        typer.Option(
            "--output",
            "-o",
            help="Results file; the table (.table.md, .table.csv) and the figures (.rcs.png, "
            ".csr.png) go beside it \\[default: the workspace's results/, else "
            "./<graph>.results.json].",
            show_default=False,
        ),
    ] = None,
    workspace: WorkspaceOption = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print a JSON summary on stdout.")
    ] = False,
) -> None:
    """Run agents on DOMs and score them against the exact optimum: SR, TA and RCS in the layout
    of the paper's Table of navigation results (static baseline + each transit scenario)."""
    from real2sim.console import ImageProgress
    from real2sim.evaluate import protocol
    from real2sim.evaluate import stage as evaluation
    from real2sim.evaluate.agents import Agent, load_user_agent

    chosen: list[str | Agent] = []
    for spec in filter(None, (name.strip() for name in agents.split(","))):
        chosen.append(load_user_agent(spec, seed) if ":" in spec else spec.lower())
    config = protocol.EvaluationConfig(
        agents=tuple(chosen),
        starts=starts,
        episodes=episodes,
        seed=seed,
        scenarios=tuple(filter(None, (s.strip() for s in scenarios.split(","))))
        if scenarios
        else None,
        no_stay=no_stay,
        train_steps=train_steps,
        policy_dir=policies,
        keep_trajectories=trajectories,
        threads=threads,
        sample_policies=sample_policies,
    )
    sources = evaluation.load(doms or [], workspace)
    with ImageProgress("agent episodes") as bar:
        outcome = evaluation.run(
            config, sources, output, progress=bar, log=detail, training_progress=bar.stage
        )
    results = outcome.results
    _print_warnings(results["warnings"])
    _show_navigation_table(results)
    training = results["training"]
    if training:
        trained = [entry for entry in training if not entry["reused"]]
        info(
            f"policies: {len(trained)} trained ({sum(e['seconds'] for e in trained):.0f} s, "
            f"{sum(e['steps'] for e in trained)} steps), {len(training) - len(trained)} reused, "
            f"in {_shown(outcome.policy_dir) if outcome.policy_dir else '-'}"
        )
    timing = results["timing"]
    info(
        f"optimum: {timing['optimum_solves']} exact solves, "
        f"{timing['optimum_ms_per_solve'] or 0:.1f} ms each; exact TA: "
        f"{timing['alignment_solves']} solves, {timing['alignment_ms_per_solve'] or 0:.1f} ms each"
    )
    info("wrote " + ", ".join(_shown(path) for path in outcome.written.values()))
    if as_json:
        _print_json(
            {
                "output": str(outcome.written["results"]),
                "report": {key: str(path) for key, path in outcome.written.items()},
                "table": results["table"],
                "training": training,
                "timing": timing,
                "warnings": results["warnings"],
            }
        )


def _shown(path: Path) -> str:
    """A path as the user would type it from here: relative when it lies below the cwd."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _show_navigation_table(results: dict[str, Any]) -> None:
    from rich.table import Table

    if verbosity.level < 0:
        return
    cells = {(r["agent"], r["metric"], r["scenario"]): r for r in results["table"]}
    present = {key[2] for key in cells}
    columns = [s for s in ("random", "semi-routine", "routine") if s in present]
    if len(columns) > 1:  # with one scenario the average repeats it
        columns.append("average")
    params = results["params"]
    table = Table(
        title="Navigation results (%)",
        caption=f"{len(results['graphs'])} graph(s), "
        f"{'/'.join(sorted({str(len(g['starts'])) for g in results['graphs']}))} starts x "
        f"{params['episodes']} episodes per scenario. RCS = (DOM - Static) / max(DOM, Static) "
        "x 100: 0 means the agent copes with moving objects as well as with static ones.",
    )
    table.add_column("agent", no_wrap=True)
    table.add_column("scenario", no_wrap=True)
    for metric in ("SR", "TA"):
        for part in ("Static", "DOM", "RCS"):
            table.add_column(f"{metric}\n{part}", justify="right", no_wrap=True)
    for agent in params["agents"]:
        for scenario in columns:
            row = [agent, scenario]
            for metric in ("SR", "TA"):
                cell = cells.get((agent, metric, scenario))
                if cell is None or cell["static"] is None or cell["dom"] is None:
                    row += ["-", "-", "-"]
                    continue
                colour = "green" if abs(cell["rcs"]) < 10 else "yellow"
                row += [
                    f"{cell['static']:.1f}",
                    f"{cell['dom']:.1f}",
                    f"[{colour}]{cell['rcs']:+.1f}[/]",
                ]
            table.add_row(*row, end_section=scenario == columns[-1])
    console.print(table)


# --------------------------------------------------------------------------- validate


@app.command(rich_help_panel="Documents")
@reports_errors
def validate(
    files: Annotated[list[Path], typer.Argument(help="Documents to check.", show_default=False)],
) -> None:
    """Check documents against their JSON Schema and real2sim's rules."""
    from real2sim import documents

    failed = 0
    for path in files:
        try:
            document = documents.read_document(path)
        except Real2SimError as problem:
            error(str(problem))
            failed += 1
            continue
        info(f"[green]ok[/] {path} ({document['format']} version {document['version']})")
    if failed:
        raise typer.Exit(code=1)


# --------------------------------------------------------------------------- import-mp3d


@app.command("import-mp3d", rich_help_panel="Documents")
@reports_errors
def import_mp3d(
    connectivity: Annotated[
        list[Path],
        typer.Argument(
            help="R2R connectivity JSON files, directories of them, or an MP3D data folder "
            "holding connectivity/ (its regions/ and objects/ are then used too).",
            show_default=False,
        ),
    ],
    output: Annotated[
        Path,
        typer.Option("--output", "-o", help="Output directory (or a .json file for one scan)."),
    ],
    regions: Annotated[
        list[Path] | None,
        typer.Option("--regions", help="panorama_to_region.txt files or a directory of them."),
    ] = None,
    objects: Annotated[
        list[Path] | None,
        typer.Option("--objects", help="Per-viewpoint object lists (JSON) or a directory of them."),
    ] = None,
    room_map: Annotated[
        str | None,
        typer.Option(
            "--room-map",
            help="Override region code -> room, e.g. 'c=Bedroom,C=Office,h=none'.",
        ),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print a JSON summary on stdout.")
    ] = False,
) -> None:
    """Import Matterport3D navigation graphs as scene graphs (one per scan)."""
    from rich.table import Table

    from real2sim import documents, mp3d
    from real2sim.errors import InputError

    config = mp3d.ImportConfig(
        connectivity=tuple(connectivity),
        regions=tuple(regions or ()),
        objects=tuple(objects or ()),
        room_overrides=mp3d.parse_room_overrides(room_map) if room_map else {},
    )
    scans = mp3d.run(config)
    single_file = len(scans) == 1 and output.suffix == ".json"
    if len(scans) > 1 and output.suffix == ".json":
        raise InputError(
            f"-o {output}: {len(scans)} scans need an output folder, not a .json file."
        )
    table = Table(title="Imported Matterport3D scans")
    for column in ("scan", "nodes", "edges", "nodes with room", "regions", "file"):
        table.add_column(column, justify="left" if column in ("scan", "file") else "right")
    summary = []
    for scan in scans:
        target = output if single_file else output / f"{scan.scan}.scene-graph.json"
        documents.write_document(scan.document, target)
        _print_warnings(scan.warnings)
        nodes = scan.document["graph"]["nodes"]
        with_room = sum(1 for node in nodes if node["room"])
        region_ids = {node["region"]["index"] for node in nodes if node.get("region")} - {None}
        row = {
            "scan": scan.scan,
            "nodes": len(nodes),
            "edges": len(scan.document["graph"]["edges"]),
            "nodes_with_room": with_room,
            "regions": len(region_ids),
            "file": str(target),
        }
        summary.append(row)
        table.add_row(*(str(value) for value in row.values()))
    if verbosity.level >= 0:
        console.print(table)
    if as_json:
        _print_json({"scans": summary})


# --------------------------------------------------------------------------- domify


# --------------------------------------------------------------------------- export, info, show

DocumentArgument = Annotated[
    str | None,
    typer.Argument(
        help="A document file, or a workspace revision (head, r0002, ...) "
        "\\[default: the workspace's newest DOM, else its newest revision].",
        show_default=False,
    ),
]


def _document_path(value: str | None, workspace: Path | None) -> Path:
    """A file as given, else a revision (or the newest DOM) of the discovered workspace."""
    from real2sim import workspace as workspaces

    if value is not None and (Path(value).exists() or value.endswith(".json")):
        return Path(value)
    found = workspaces.discover(workspace)
    if value is None:
        doms = found.index["doms"]
        if doms:
            return found.root / doms[-1]["file"]
        value = "head"
    return found.revision_path(found.resolve_revision(value))


@app.command(rich_help_panel="Documents")
@reports_errors
def export(
    file: DocumentArgument = None,
    export_format: Annotated[
        str,
        typer.Option(
            "--format",
            "-f",
            help="paper (DOM timelines), graphml or node-link (graphs); transforms "
            "(nerfstudio/instant-ngp, with points.ply) or ply (a workspace's poses).",
        ),
    ] = "paper",
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="Output file \\[default: beside FILE].")
    ] = None,
    episode: Annotated[
        int | None,
        typer.Option(
            "--episode", help="paper: write only this episode's bare {t: {node: [objects]}}."
        ),
    ] = None,
    workspace: WorkspaceOption = None,
) -> None:
    """Export: the paper's nested DOM form, GraphML, node-link JSON; a workspace's poses as a
    nerfstudio/instant-ngp transforms.json or its points as PLY."""
    from real2sim import export as stage

    if export_format in ("transforms", "ply"):
        written = _export_poses(file, export_format, output, workspace)
    else:
        written = stage.run(_document_path(file, workspace), export_format, output, episode)
    info(f"wrote {written}")


def _poses_in_workspace(revision_name: str | None, workspace: Path | None) -> tuple[Any, Path]:
    from real2sim import build
    from real2sim import workspace as workspaces
    from real2sim.errors import InputError

    found = workspaces.discover(workspace)
    revision = found.resolve_revision(revision_name or "head")
    poses_path = build.poses_of(found, revision)
    if poses_path is None:
        raise InputError(
            f"revision {revision.id} has no recovered poses; run 'real2sim poses' first."
        )
    return found, poses_path


def _export_poses(
    revision_name: str | None, export_format: str, output: Path | None, workspace: Path | None
) -> Path:
    from real2sim import documents, poses

    found, poses_path = _poses_in_workspace(revision_name, workspace)
    document = documents.read_document(poses_path, expected="poses")
    model_dir = found.root / "colmap" / document["model"]["path"]
    if export_format == "ply":
        return poses.write_ply(model_dir, output or Path("points.ply"), document["position_frame"])
    target = output or Path("transforms.json")
    ply = poses.write_ply(model_dir, target.with_name("points.ply"), document["position_frame"])
    return poses.write_transforms(document, target, found.images_dir, ply=ply)


@app.command("info", rich_help_panel="Documents")
@reports_errors
def info_command(
    file: DocumentArgument = None,
    workspace: WorkspaceOption = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the summary as JSON on stdout.")
    ] = False,
) -> None:
    """Summarise a document: nodes, edges, rooms, objects; for a DOM, how objects move."""
    from real2sim import documents
    from real2sim import info as stage

    path = _document_path(file, workspace)
    document = documents.read_document(path)
    summary = stage.summarise(document)
    summary["file"] = str(path)
    if as_json:
        _print_json(summary)
    else:
        stage.render(summary, console)


@app.command(rich_help_panel="Documents")
@reports_errors
def show(
    file: DocumentArgument = None,
    output: Annotated[
        Path, typer.Option("--output", "-o", help="Image to write (.png, .svg, .pdf).")
    ] = Path("graph.png"),
    timestep: Annotated[
        int, typer.Option("--timestep", "-t", help="DOM: timestep to draw (1..T).")
    ] = 1,
    episode: Annotated[
        int, typer.Option("--episode", "-e", help="DOM: episode to draw (1..E).")
    ] = 1,
    node: Annotated[
        str | None,
        typer.Option("--node", help="Draw this node's views with their detections instead."),
    ] = None,
    points: Annotated[
        bool,
        typer.Option("--points", help="Draw the graph top-down over the recovered point cloud."),
    ] = False,
    workspace: WorkspaceOption = None,
) -> None:
    """Draw a graph (nodes coloured by room, a DOM's objects at a timestep) or a node's views."""
    from real2sim import documents
    from real2sim import show as stage

    if node is not None:
        written = _draw_node_views(file, node, output, workspace)
    elif points:
        from real2sim import poses

        found, poses_path = _poses_in_workspace(file, workspace)
        document = documents.read_document(poses_path, expected="poses")
        graph = documents.read_document(found.revision_path(found.resolve_revision(file or "head")))
        written = poses.draw_top_down(
            graph["graph"], found.root / "colmap" / document["model"]["path"], output
        )
    else:
        path = _document_path(file, workspace)
        document = documents.read_document(path)
        if documents.kind_of(document) == "composites":
            from real2sim import composite

            written = composite.draw_contact_sheet(path, output)
        else:
            written = stage.draw(document, output, episode=episode, timestep=timestep)
    info(f"wrote {written}")


def _draw_node_views(
    revision_name: str | None, node: str, output: Path, workspace: Path | None
) -> Path:
    from real2sim import build, tag
    from real2sim import workspace as workspaces
    from real2sim.errors import InputError

    found = workspaces.discover(workspace)
    revision = found.resolve_revision(revision_name or "head")
    detections = build.detections_of(found, revision)
    if detections is None:
        raise InputError(
            f"revision {revision.id} has no detections; run 'real2sim tag' first "
            "(or name a tag revision)."
        )
    from real2sim import documents

    return tag.draw_node_views(
        documents.read_document(detections, expected="detections"), found.images_dir, node, output
    )


def main() -> None:
    """The console-script entry point."""
    app()


if __name__ == "__main__":
    main()
