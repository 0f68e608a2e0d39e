"""The document commands: log, validate, import-mp3d, export, info and show.

A FILE argument names a document, or a revision of the workspace found from here (the newest
DOM when it is left out): :func:`_document_path` decides which.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from real2sim.cli.app import command
from real2sim.cli.options import DocumentArgument, JsonOption, WorkspaceOption
from real2sim.cli.output import log_tables, mp3d_table, print_json, print_warnings
from real2sim.console import console, error, info, warn
from real2sim.errors import InputError, Real2SimError

if TYPE_CHECKING:
    from real2sim.workspace import Revision, Workspace


@command("Documents")
def log(
    workspace: WorkspaceOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the history as JSON.")] = False,
) -> None:
    """List the workspace's scene-graph revisions and DOMs, oldest first."""
    from real2sim import info as summaries
    from real2sim import workspace as workspaces

    found = workspaces.discover(workspace)
    revisions = found.revisions()
    doms = found.index["doms"]
    results = summaries.evaluation_results(found.results_dir)
    if as_json:
        print_json(
            workspace=found.root,
            outputs=[],
            warnings=[],
            revisions=[r.__dict__ for r in revisions],
            doms=doms,
            results=results,
        )
        return
    log_tables(found, revisions, doms, results)


@command("Documents")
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


@command("Documents", "import-mp3d")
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
    as_json: JsonOption = False,
) -> None:
    """Import Matterport3D navigation graphs as scene graphs (one per scan)."""
    from real2sim import mp3d

    config = mp3d.ImportConfig(
        connectivity=tuple(connectivity),
        regions=tuple(regions or ()),
        objects=tuple(objects or ()),
        room_overrides=mp3d.parse_room_overrides(room_map) if room_map else {},
    )
    scans = mp3d.run(config)
    rows = mp3d.write_scans(scans, output)
    warnings = [message for scan in scans for message in scan.warnings]
    print_warnings(warnings)
    mp3d_table(rows)
    if as_json:
        print_json(
            workspace=None, outputs=[row["file"] for row in rows], warnings=warnings, scans=rows
        )


@command("Documents")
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

    if export_format in stage.POSE_FORMATS:
        found, poses_path = _poses_in_workspace(file, workspace)
        written = stage.run_poses(found, poses_path, export_format, output)
    else:
        path, _ = _document_path(file, workspace)
        written = stage.run(path, export_format, output, episode)
    info(f"wrote {written}")


@command("Documents", "info")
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

    path, found = _document_path(file, workspace)
    summary = stage.summarise(documents.read_document(path))
    summary["file"] = str(path)
    if as_json:
        print_json(
            workspace=found.root if found else None,
            outputs=[],
            warnings=stage.summary_warnings(summary),
            **summary,
        )
    else:
        stage.render(summary, console)


@command("Documents")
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
        written = _draw_over_points(file, output, workspace)
    else:
        path, _ = _document_path(file, workspace)
        document = documents.read_document(path)
        if documents.kind_of(document) == "composites":
            from real2sim import composite

            written = composite.draw_contact_sheet(path, output)
        else:
            written = stage.draw(document, output, episode=episode, timestep=timestep)
    info(f"wrote {written}")


# --------------------------------------------------------------------------- FILE arguments


def _document_path(value: str | None, workspace: Path | None) -> tuple[Path, Workspace | None]:
    """A file as given, else a revision (or the newest DOM) of the discovered workspace, with
    that workspace (None for a file)."""
    from real2sim import domify
    from real2sim import workspace as workspaces

    path = domify.file_argument(value)
    if path is not None:
        return path, None
    shadowed = domify.revision_name_shadows_a_file(value)
    if shadowed:
        warn(shadowed)
    found = workspaces.discover(workspace)
    if value is None:
        doms = found.index["doms"]
        if doms:
            return found.root / doms[-1]["file"], found
        value = "head"
    return found.revision_path(found.resolve_revision(value)), found


def _poses_in_workspace(
    revision_name: str | None, workspace: Path | None
) -> tuple[Workspace, Path]:
    """The discovered workspace and the poses document of its revision ``revision_name``."""
    from real2sim import build

    return _revision_output(
        revision_name,
        workspace,
        build.poses_of,
        "recovered poses; run 'real2sim poses' first.",
    )


def _revision_output(
    revision_name: str | None,
    workspace: Path | None,
    find: Callable[[Workspace, Revision], Path | None],
    missing: str,
) -> tuple[Workspace, Path]:
    """The discovered workspace and what ``find`` gives for its revision ``revision_name``
    (default head); "revision ... has no ``missing``" when it gives nothing."""
    from real2sim import workspace as workspaces

    found = workspaces.discover(workspace)
    revision = found.resolve_revision(revision_name or "head")
    path = find(found, revision)
    if path is None:
        raise InputError(f"revision {revision.id} has no {missing}")
    return found, path


def _draw_over_points(revision_name: str | None, output: Path, workspace: Path | None) -> Path:
    from real2sim import documents, poses

    found, poses_path = _poses_in_workspace(revision_name, workspace)
    document = documents.read_document(poses_path, expected="poses")
    graph = documents.read_document(
        found.revision_path(found.resolve_revision(revision_name or "head"))
    )
    return poses.draw_top_down(
        graph["graph"], found.root / "colmap" / document["model"]["path"], output
    )


def _draw_node_views(
    revision_name: str | None, node: str, output: Path, workspace: Path | None
) -> Path:
    from real2sim import build, documents, tag

    found, detections = _revision_output(
        revision_name,
        workspace,
        build.detections_of,
        "detections; run 'real2sim tag' first (or name a tag revision).",
    )
    # The revision's graph too, so the node's composites (synthetic views) are shown, marked.
    graph = documents.read_document(
        found.revision_path(found.resolve_revision(revision_name or "head")), "scene-graph"
    )["graph"]
    return tag.draw_node_views(
        documents.read_document(detections, expected="detections"),
        found.images_dir,
        node,
        output,
        graph=graph,
    )
