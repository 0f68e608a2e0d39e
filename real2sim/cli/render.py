"""The render command: a DOM's first-person views (one node at t, every node, or an animation)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from real2sim.cli.app import command
from real2sim.cli.options import JsonOption, WorkspaceOption, comma_list, described
from real2sim.errors import InputError
from real2sim.pipeline import default_of
from real2sim.render.config import RenderConfig

if TYPE_CHECKING:
    from real2sim.workspace import Workspace


ResultsOption = Annotated[
    Path | None, described(RenderConfig, "results", "--results", show_default=False)
]
RecordOption = Annotated[int | None, described(RenderConfig, "record", "--record")]
ObjectsOption = Annotated[
    str | None, described(RenderConfig, "objects", "--objects", extra="E.g. mug,notebook.")
]


@command("Pipeline")
def render(
    dom: Annotated[
        Path | None,
        typer.Argument(
            help="A DOM file made in this workspace \\[default: the workspace's newest DOM].",
            show_default=False,
        ),
    ] = None,
    episode: Annotated[int, described(RenderConfig, "episode", "--episode", "-e")] = default_of(
        RenderConfig, "episode"
    ),
    t: Annotated[int, described(RenderConfig, "t", "--t", "-t")] = default_of(RenderConfig, "t"),
    node: Annotated[str | None, described(RenderConfig, "node", "--node", "-n")] = None,
    output: Annotated[
        Path | None,
        typer.Option(
            "--output",
            "-o",
            help="The file to write \\[default: view.jpg, sheet.jpg, render.gif or render.mp4].",
            show_default=False,
        ),
    ] = None,
    sheet: Annotated[bool, described(RenderConfig, "sheet", "--sheet")] = False,
    gif: Annotated[bool, typer.Option("--gif", help="An animated GIF over t = 1..T.")] = False,
    mp4: Annotated[
        bool, typer.Option("--mp4", help="An MP4 over t = 1..T (needs imageio\\[ffmpeg]).")
    ] = False,
    results: ResultsOption = None,
    record: RecordOption = None,
    objects: ObjectsOption = None,
    fps: Annotated[float, described(RenderConfig, "fps", "--fps")] = default_of(
        RenderConfig, "fps"
    ),
    workspace: WorkspaceOption = None,
    as_json: JsonOption = False,
) -> None:
    """Draw the DOM's first-person views: a node's photo with the objects there at t."""
    from real2sim import render as stage
    from real2sim import workspace as workspaces
    from real2sim.cli.output import print_warnings
    from real2sim.console import info, warn

    if gif and mp4:
        raise InputError("--gif and --mp4: give one of them.")
    animate = gif or mp4
    default = {
        True: "render.mp4" if mp4 else "render.gif",
        False: "sheet.jpg" if sheet else "view.jpg",
    }
    target = output or Path(default[animate])
    drawn = comma_list(objects, "--objects")
    config = RenderConfig(output=target, episode=episode, t=t, node=node, sheet=sheet,
                          animate=animate, results=results, record=record, objects=drawn,
                          fps=fps)  # fmt: skip
    found = workspaces.discover(workspace)
    with found.locked(on_wait=warn):
        made = stage.render(config, _dom_path(dom, found), found)
    print_warnings(made.warnings)
    pasted = sum(len(entry["objects"]) for entry in made.frames)
    info(
        f"wrote {made.output}: {len(made.frames)} view(s), {pasted} object(s) pasted; "
        f"{made.layers_made} composite(s) made, the rest from the cache."
    )
    if as_json:
        summary = {"output": str(made.output), "frames": made.frames, "warnings": made.warnings}
        typer.echo(json.dumps(summary, indent=1))


def _dom_path(dom: Path | None, found: Workspace) -> Path:
    """The DOM file: as given, else the workspace's newest DOM."""
    if dom is not None:
        if not dom.is_file():
            raise InputError(f"{dom}: no such DOM file. Give a DOM that 'real2sim domify' wrote.")
        return dom
    doms = found.index.get("doms") or []
    if not doms:
        raise InputError(
            f"{found.root}: no DOM yet; run 'real2sim domify' first (after 'real2sim composite')."
        )
    return found.root / doms[-1]["file"]
