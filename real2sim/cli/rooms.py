"""``real2sim rooms``: every node's room with its source, tagging's guess and the evidence;
``rooms set`` / ``rooms unset`` / ``rooms accept`` record the user's decisions."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any

import typer

from real2sim.cli.app import app, reports_errors
from real2sim.cli.options import JsonOption, WorkspaceOption
from real2sim.console import info, warn

if TYPE_CHECKING:
    from real2sim.pipeline import StageResult
    from real2sim.workspace import Workspace

rooms_app = typer.Typer(
    help="Each node's room: where it came from, tagging's guess and its evidence; set, unset "
    "or accept rooms (kept in the workspace, applied to every later revision and rebuild).",
    invoke_without_command=True,
    no_args_is_help=False,
)
app.add_typer(rooms_app, name="rooms", rich_help_panel="Pipeline")

NodeArgument = Annotated[str, typer.Argument(help="The node's id.", show_default=False)]


@rooms_app.callback()
@reports_errors
def rooms(
    context: typer.Context,
    workspace: WorkspaceOption = None,
    as_json: JsonOption = False,
) -> None:
    """List every node of the head revision: room, source (name, manifest, inferred,
    confirmed), tagging's guess with its confidence, and the classes behind it."""
    if context.invoked_subcommand is not None:
        context.obj = workspace
        return
    from real2sim import workspace as workspaces
    from real2sim.cli.output import print_json, rooms_table
    from real2sim.room_choices import node_rooms

    found = workspaces.discover(workspace)
    rows = node_rooms(_head_graph(found))
    rooms_table(rows)
    if as_json:
        print_json(workspace=found.root, outputs=[], warnings=[], nodes=rows)


@rooms_app.command("set")
@reports_errors
def set_room(
    context: typer.Context,
    node: NodeArgument,
    room: Annotated[
        str,
        typer.Argument(
            help="The room (Kitchen, office, ...), or 'none' for no room.", show_default=False
        ),
    ],
    workspace: WorkspaceOption = None,
) -> None:
    """Decide NODE's room: tagging never overrides it, rebuilds keep it."""
    from real2sim.room_choices import parse_room

    chosen = parse_room(room)
    _decide(workspace or context.obj, lambda graph, choices: _set(graph, choices, node, chosen))


@rooms_app.command("unset")
@reports_errors
def unset_room(
    context: typer.Context, node: NodeArgument, workspace: WorkspaceOption = None
) -> None:
    """Forget the decision about NODE (its room comes from its name, manifest or tags again
    at the next build or tag)."""

    def forget(graph: dict[str, Any], choices: dict[str, str | None]) -> str:
        if node not in choices:
            raise _no_decision(node, choices)
        del choices[node]
        return (
            f"{node}: decision removed; 'real2sim build' (or 'real2sim tag') gives it a room again"
        )

    _decide(workspace or context.obj, forget)


@rooms_app.command("accept")
@reports_errors
def accept_rooms(
    context: typer.Context,
    low: Annotated[
        bool, typer.Option("--low", help="Accept low-confidence guesses too (ties, weak evidence).")
    ] = False,
    workspace: WorkspaceOption = None,
) -> None:
    """Confirm tagging's guesses for every node without a given room (its inferred rooms; with
    --low, the low-confidence guesses too)."""

    def accept(graph: dict[str, Any], choices: dict[str, str | None]) -> str:
        accepted = []
        for node in graph["nodes"]:
            guess = node.get("room_inferred") or {}
            given = node.get("room_source") in ("name", "manifest", "confirmed", "import")
            if given or not guess.get("room") or (guess.get("low_confidence") and not low):
                continue
            choices[str(node["id"])] = guess["room"]
            accepted.append(f"{node['id']}={guess['room']}")
        if not accepted:
            return "no guesses to accept (every node has a given room, or no confident guess)"
        return f"accepted {len(accepted)}: {', '.join(accepted)}"

    _decide(workspace or context.obj, accept)


# --------------------------------------------------------------------------- helpers


def _head_graph(found: Workspace) -> dict[str, Any]:
    from real2sim import documents

    head = found.resolve_revision("head")
    return dict(documents.read_document(found.revision_path(head), "scene-graph")["graph"])


def _set(graph: dict[str, Any], choices: dict[str, str | None], node: str, room: str | None) -> str:
    from real2sim.errors import InputError

    ids = [str(entry["id"]) for entry in graph["nodes"]]
    if node not in ids:
        raise InputError(
            f"NODE: {node[:60]!r} is not a node of the head revision; its nodes are "
            f"{', '.join(ids[:12])}{' ...' if len(ids) > 12 else ''}."
        )
    choices[node] = room
    return f"{node}: {room or 'no room'} (confirmed)"


def _no_decision(node: str, choices: dict[str, str | None]) -> Exception:
    from real2sim.errors import InputError

    known = ", ".join(sorted(choices)) or "none yet"
    return InputError(f"NODE: no room decision about {node[:60]!r} (decisions: {known}).")


def _decide(workspace_option: Any, change: Any) -> None:
    """Under the workspace lock: change the decisions, store them, and make a head revision
    with them applied (so the next domify or composite sees them at once)."""
    from real2sim import pipeline
    from real2sim import workspace as workspaces
    from real2sim.room_choices import ROOMS_STAGE, choices_path, read_choices, write_choices

    found = workspaces.discover(workspace_option)
    with found.locked(on_wait=warn):
        choices = read_choices(found)
        said = change(_head_graph(found), choices)
        if not choices and not choices_path(found).exists():
            info(said)
            return
        write_choices(found, choices)
        head = found.resolve_revision("head")
        if head.stage == "rooms" and head.parent:  # decide again on the graph, not on top
            head = found.resolve_revision(head.parent)
        step: StageResult = pipeline.run_stage(
            found,
            ROOMS_STAGE,
            None,
            {
                "graph": pipeline.revision_input(found, head),
                "choices": pipeline.workspace_input(found, choices_path(found), "room-choices"),
            },
            parent=head,
        )
        if step.revision is not None:
            found.set_head(step.revision)
    info(said)
    for line in step.report.warnings:
        warn(line)
