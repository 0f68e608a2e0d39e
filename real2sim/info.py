"""``real2sim info``: a JSON-ready summary of any document, and its rendering as rich tables.

:func:`summarise` is pure (document in, plain dict out, deterministic) so that ``--json`` and
tests see exactly what the tables show; :func:`render` only draws an existing summary.
:func:`evaluation_results` lists a workspace's evaluations (from its index) the same way, for
``real2sim log``.

How a DOM's objects move is measured per object and averaged over episodes:

moves
    timesteps t (2..T) at which the object's node differs from its node at t-1;
distance
    the sum of the edge ``distance`` of those moves (consecutive nodes of a path are equal or
    adjacent, so every move is one edge);
visited
    the number of distinct nodes of the episode's path;
entropy
    for each timestep t, the Shannon entropy (bits) of the object's node across the episodes,
    averaged over t. It is 0 when every episode puts the object at the same node at the same
    time (the routine scenario) and can be at most log2(min(episodes, nodes)).
"""

from __future__ import annotations

import itertools
import json
import math
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import documents
from real2sim.errors import Real2SimError
from real2sim.rooms import ROOMS

if TYPE_CHECKING:
    from rich.console import Console

    from real2sim.workspace import Workspace

# How many static objects the summary lists (the most common ones).
TOP_STATIC_OBJECTS = 10

# Params values longer than this (as JSON) are replaced by their size in the summary.
_PARAM_TEXT_LIMIT = 60


def summarise(document: Mapping[str, Any]) -> dict[str, Any]:
    """Summarise any real2sim document as plain, JSON-serialisable data.

    Every document gets ``format``, ``kind``, ``version``, ``producer``, ``params`` (long values
    shortened) and ``inputs`` (a count). A document with a graph adds ``graph``; a DOM adds
    ``dom``; any other document adds ``lists``, the sizes of its top-level lists.
    """
    summary: dict[str, Any] = {
        "format": document.get("format"),
        "kind": documents.kind_of(document) if "format" in document else None,
        "version": document.get("version"),
        "producer": dict(document.get("producer") or {}),
        "params": {key: _short(value) for key, value in (document.get("params") or {}).items()},
        "inputs": len(document.get("inputs") or ()),
    }
    if "graph" in document:
        summary["graph"] = summarise_graph(document["graph"])
    else:
        summary["lists"] = {
            key: len(value)
            for key, value in document.items()
            if isinstance(value, list) and key != "inputs"
        }
    if summary["kind"] == "dom":
        summary["dom"] = summarise_dom(document)
    return summary


def _short(value: Any) -> Any:
    """``value`` itself if it reads on one short line, else a note of its size."""
    text = json.dumps(value, ensure_ascii=False, sort_keys=True)
    if len(text) <= _PARAM_TEXT_LIMIT:
        return value
    if isinstance(value, dict):
        return f"{{{len(value)} entries}}"
    if isinstance(value, list):
        return f"[{len(value)} items]"
    return text[: _PARAM_TEXT_LIMIT - 3] + "..."


def _round(value: float, digits: int = 4) -> float:
    # Rounded so that JSON output is short and stable across platforms' last-bit differences.
    return round(value, digits) + 0.0  # + 0.0 turns -0.0 into 0.0


# --------------------------------------------------------------------------- graphs


def summarise_graph(data: Mapping[str, Any]) -> dict[str, Any]:
    """Size, lengths, connectivity, rooms, regions, positions and static objects of a graph.

    ``data`` is node-link data as documents hold it (``edges`` key, string ids).
    """
    nodes: Sequence[Mapping[str, Any]] = data["nodes"]
    edges: Sequence[Mapping[str, Any]] = data["edges"]
    attributes: Mapping[str, Any] = data.get("graph") or {}
    lengths = [float(edge.get("distance", 0.0)) for edge in edges]
    total_length = math.fsum(lengths)

    room_counts = Counter(node.get("room") for node in nodes)
    rooms = {room: room_counts[room] for room in ROOMS if room_counts[room]}
    # Rooms outside the vocabulary cannot pass validation, but a summary should still show them.
    rooms.update(
        {
            str(room): count
            for room, count in sorted(room_counts.items(), key=str)
            if room and room not in rooms
        }
    )

    regions = {
        node["region"].get("index") for node in nodes if isinstance(node.get("region"), Mapping)
    } - {None}

    seen_at = Counter(name for node in nodes for name in set(node.get("objects") or ()))
    most_common = sorted(seen_at.items(), key=lambda item: (-item[1], item[0]))

    sizes = _component_sizes([str(node["id"]) for node in nodes], edges)
    directed = bool(data.get("directed"))
    return {
        "name": attributes.get("name"),
        "nodes": len(nodes),
        "edges": len(edges),
        "directed": directed,
        "distance_unit": attributes.get("distance_unit"),
        "total_edge_length": _round(total_length, 3),
        "mean_edge_length": _round(total_length / len(lengths), 3) if lengths else None,
        # Each edge adds to the degree of both ends (in + out degree for a directed graph).
        "mean_degree": _round(2 * len(edges) / len(nodes), 3) if nodes else None,
        "components": {"count": len(sizes), "sizes": sizes},
        "rooms": rooms,
        "nodes_without_room": room_counts[None],
        "regions": len(regions) if regions else None,
        "nodes_with_position": sum(1 for node in nodes if node.get("position") is not None),
        "static_objects": {
            "distinct": len(seen_at),
            "most_common": [
                {"name": name, "nodes": count} for name, count in most_common[:TOP_STATIC_OBJECTS]
            ],
        },
    }


def _component_sizes(node_ids: Sequence[str], edges: Sequence[Mapping[str, Any]]) -> list[int]:
    """Sizes of the (weakly) connected components, largest first, by union-find.

    Union-find on the raw edge list avoids building a networkx graph just to count.
    """
    parent = {node: node for node in node_ids}

    def root(node: str) -> str:
        while parent[node] != node:
            parent[node] = parent[parent[node]]
            node = parent[node]
        return node

    for edge in edges:
        a, b = root(str(edge["source"])), root(str(edge["target"]))
        if a != b:
            parent[a] = b
    sizes = Counter(root(node) for node in node_ids)
    return sorted(sizes.values(), reverse=True)


# --------------------------------------------------------------------------- DOMs


def summarise_dom(document: Mapping[str, Any]) -> dict[str, Any]:
    """Steps, episodes, seed and scenario of a DOM, and how each of its objects moves."""
    graph = document["graph"]
    edge_length: dict[tuple[str, str], float] = {}
    for edge in graph["edges"]:
        source, target = str(edge["source"]), str(edge["target"])
        distance = float(edge.get("distance", 0.0))
        edge_length[source, target] = distance
        if not graph.get("directed"):
            edge_length[target, source] = distance

    episodes: Sequence[Mapping[str, Any]] = document["episodes"]
    steps = int(document["steps"])
    objects = []
    jumps = 0
    for entry in document["objects"]:
        name = entry["name"]
        paths = [episode["paths"][name] for episode in episodes]
        movement = _movement(paths, edge_length)
        jumps += movement.pop("jumps")
        objects.append(
            {
                "name": name,
                "label": entry.get("label", name),
                "scenario": entry.get("scenario"),
                "rooms": list(entry.get("rooms") or ()),
                "nodes": list(entry.get("nodes") or ()),
                "destinations": entry.get("destinations"),
                **movement,
                "entropy": _round(position_entropy(paths)),
            }
        )

    def mean_of(key: str) -> float | None:
        values = [obj[key] for obj in objects]
        return _round(math.fsum(values) / len(values)) if values else None

    node_count = len(graph["nodes"])
    return {
        "scenario": (document.get("params") or {}).get("scenario"),
        "steps": steps,
        "episodes": len(episodes),
        "seed": document.get("seed"),
        "objects": objects,
        "skipped_objects": [entry["name"] for entry in document.get("skipped_objects") or ()],
        "warnings": list(document.get("warnings") or ()),
        "mean_moves": mean_of("moves"),
        "mean_distance": mean_of("distance"),
        "mean_entropy": mean_of("entropy"),
        # The largest entropy any object could reach: one distinct node per episode.
        "max_entropy": _round(math.log2(min(len(episodes), node_count)))
        if episodes and node_count
        else 0.0,
        # Moves between nodes that are not adjacent: none in a DOM that domify wrote.
        "jumps": jumps,
    }


def _movement(
    paths: Sequence[Sequence[str]], edge_length: Mapping[tuple[str, str], float]
) -> dict[str, Any]:
    """Mean moves, distance and distinct nodes per episode of one object's paths."""
    moves = 0
    distance = 0.0
    visited = 0
    jumps = 0
    for path in paths:
        visited += len(set(path))
        for before, after in itertools.pairwise(path):
            if before != after:
                moves += 1
                length = edge_length.get((before, after))
                if length is None:
                    jumps += 1
                else:
                    distance += length
    count = len(paths) or 1
    return {
        "moves": _round(moves / count),
        "distance": _round(distance / count, 3),
        "visited": _round(visited / count),
        "jumps": jumps,
    }


def position_entropy(paths: Sequence[Sequence[str]]) -> float:
    """Mean over timesteps of the entropy (bits) of one object's node across episodes.

    ``paths[e][t]`` is the object's node in episode e at timestep t+1. Identical episodes give
    exactly 0.
    """
    if not paths or not paths[0]:
        return 0.0
    episodes = len(paths)
    total = 0.0
    columns = list(zip(*paths, strict=True))
    for column in columns:
        counts = Counter(column).values()
        if len(counts) > 1:
            # H = log2(E) - sum(c log2 c) / E, with one log per distinct node rather than per
            # episode.
            total += math.log2(episodes) - math.fsum(c * math.log2(c) for c in counts) / episodes
    return max(total / len(columns), 0.0)


def evaluation_results(source: Path | Workspace) -> list[dict[str, Any]]:
    """What each evaluation of a workspace scored (file, agents, scenarios, size "starts x
    episodes"), oldest first, as the index records it (its outputs of kind "results");
    ``source`` is the workspace or its ``results/`` folder. A results file the index does not
    list (written before evaluate recorded its runs) is read as a document; one that cannot be
    read is listed with size "unreadable"."""
    from real2sim.workspace import Workspace

    workspace = source if isinstance(source, Workspace) else Workspace(Path(source).parent)
    entries: list[dict[str, Any]] = []
    for output in workspace.outputs_of_kind("results"):
        figures = output["run"].get("figures", {})
        if {"agents", "scenarios", "starts", "episodes"} <= set(figures):
            entries.append(_results_entry(output["file"], figures))
        else:
            entries.append(_read_results_entry(workspace.root / output["file"], output["file"]))
    listed = {entry["file"] for entry in entries}
    folder = workspace.results_dir
    for path in sorted(folder.glob("*.results.json")) if folder.is_dir() else []:
        if workspace.relative(path) not in listed:
            entries.append(_read_results_entry(path, workspace.relative(path)))
    return entries


def _results_entry(file: str, params: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "file": file,
        "agents": [str(a) for a in params["agents"]],
        "scenarios": [str(s) for s in params["scenarios"]],
        "size": f"{params['starts']} x {params['episodes']}",
    }


def _read_results_entry(path: Path, file: str) -> dict[str, Any]:
    try:
        return _results_entry(file, documents.read_document(path, expected="results")["params"])
    except (Real2SimError, KeyError, TypeError):
        return {"file": file, "agents": [], "scenarios": [], "size": "unreadable"}


# --------------------------------------------------------------------------- rendering


def render(summary: Mapping[str, Any], console: Console) -> None:
    """Print ``summary`` (from :func:`summarise`) as rich tables that fit 80 columns."""
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    console.print(_header_table(summary))
    graph = summary.get("graph")
    if graph:
        console.print(_graph_table(graph))
        side_by_side = Table.grid(padding=(0, 4))
        side_by_side.add_row(_rooms_table(graph), _static_objects_table(graph))
        console.print(side_by_side)
    lists = summary.get("lists")
    if lists:
        table = Table(title="Contents", box=box.SIMPLE, title_justify="left")
        table.add_column("list")
        table.add_column("items", justify="right")
        for key, size in lists.items():
            table.add_row(key, str(size))
        console.print(table)
    dom = summary.get("dom")
    if dom:
        _render_dom(dom, graph or {}, console)
    for message in summary_warnings(summary):
        console.print(f"[yellow]warning:[/] {escape(message)}")


def summary_warnings(summary: Mapping[str, Any]) -> list[str]:
    """What is wrong with the summarised document: a DOM's own warnings, and its paths'
    jumps between nodes that are not adjacent."""
    dom = summary.get("dom")
    if not dom:
        return []
    warnings = list(dom.get("warnings") or ())
    if dom.get("jumps"):
        warnings.insert(
            0,
            f"{dom['jumps']} moves are between nodes that are not adjacent; their distance is "
            "not counted. Re-run domify on this graph to get walkable paths.",
        )
    return warnings


def _key_values(title: str, rows: Sequence[tuple[str, str]]) -> Any:
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=title, box=box.SIMPLE, show_header=False, title_justify="left")
    table.add_column(style="bold")
    table.add_column(overflow="fold")
    for key, value in rows:
        table.add_row(key, escape(value))
    return table


def _header_table(summary: Mapping[str, Any]) -> Any:
    producer = summary.get("producer") or {}
    made_by = f"{producer.get('name', '?')} {producer.get('version', '?')}"
    libraries = [
        f"{key} {value}" for key, value in producer.items() if key not in ("name", "version")
    ]
    if libraries:
        made_by += f" ({', '.join(libraries)})"
    params = summary.get("params") or {}
    rows = []
    if summary.get("file"):
        rows.append(("file", str(summary["file"])))
    rows += [
        ("format", f"{summary.get('format')} version {summary.get('version')}"),
        ("producer", made_by),
        ("inputs", str(summary.get("inputs", 0))),
        ("params", ", ".join(f"{key}={_text(value)}" for key, value in params.items()) or "none"),
    ]
    return _key_values("Document", rows)


def _text(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value, ensure_ascii=False)


def _number(value: Any, unit: str | None = None) -> str:
    if value is None:
        return "-"
    text = f"{value:,.2f}" if isinstance(value, float) else f"{value:,}"
    return f"{text} {unit}" if unit else text


def _display_unit(unit: Any) -> str:
    # "unknown" distances are placeholder 1.0 per edge: they count hops, say so.
    return "hops" if unit == "unknown" else str(unit or "")


def _graph_table(graph: Mapping[str, Any]) -> Any:
    unit = _display_unit(graph.get("distance_unit"))
    components = graph["components"]
    sizes = components["sizes"]
    shown = ", ".join(map(str, sizes[:8])) + (", ..." if len(sizes) > 8 else "")
    rows = [
        ("name", str(graph.get("name") or "-")),
        ("nodes", _number(graph["nodes"])),
        ("edges", _number(graph["edges"]) + (" (directed)" if graph.get("directed") else "")),
        (
            "edge length",
            f"{_number(graph['total_edge_length'], unit)} in total, "
            f"{_number(graph['mean_edge_length'], unit)} on average",
        ),
        ("mean degree", _number(graph["mean_degree"])),
        ("components", f"{components['count']} (sizes {shown})" if sizes else "0"),
        ("regions", _number(graph["regions"])),
        ("positions", f"{graph['nodes_with_position']} of {graph['nodes']} nodes"),
    ]
    return _key_values("Graph", rows)


def _rooms_table(graph: Mapping[str, Any]) -> Any:
    from rich import box
    from rich.table import Table

    table = Table(title="Rooms", box=box.SIMPLE, title_justify="left")
    table.add_column("room")
    table.add_column("nodes", justify="right")
    for room, count in graph["rooms"].items():
        table.add_row(room, str(count))
    table.add_row("[dim](no room)[/]", f"[dim]{graph['nodes_without_room']}[/]")
    return table


def _static_objects_table(graph: Mapping[str, Any]) -> Any:
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    static = graph["static_objects"]
    table = Table(title="Static objects", box=box.SIMPLE, title_justify="left")
    table.add_column(
        f"most common of {static['distinct']}", max_width=24, overflow="ellipsis", no_wrap=True
    )
    table.add_column("nodes", justify="right")
    for entry in static["most_common"]:
        table.add_row(escape(entry["name"]), str(entry["nodes"]))
    if not static["most_common"]:
        table.add_row("[dim]none recorded[/]", "")
    return table


def _render_dom(dom: Mapping[str, Any], graph: Mapping[str, Any], console: Console) -> None:
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    unit = _display_unit(graph.get("distance_unit"))
    objects = dom["objects"]
    scenarios = {obj["scenario"] for obj in objects}
    rows = [
        ("scenario", str(dom.get("scenario"))),
        ("steps (T)", str(dom["steps"])),
        ("episodes (E)", str(dom["episodes"])),
        ("seed", str(dom.get("seed"))),
        (
            "objects",
            f"{len(objects)} placed, {len(dom['skipped_objects'])} skipped"
            + (f" ({', '.join(dom['skipped_objects'])})" if dom["skipped_objects"] else ""),
        ),
    ]
    console.print(_key_values("Dynamic Object Map", rows))

    table = Table(
        title="Portable objects (means per episode)",
        box=box.SIMPLE_HEAD,
        title_justify="left",
        show_footer=True,
    )
    table.add_column("object", "mean", max_width=24, overflow="ellipsis", no_wrap=True)
    if len(scenarios) > 1:
        table.add_column("scenario", "")
    table.add_column("dest.", "", justify="right")
    table.add_column("moves", _number(dom["mean_moves"]), justify="right")
    table.add_column(
        f"distance ({unit})" if unit else "distance", _number(dom["mean_distance"]), justify="right"
    )
    table.add_column("visited", "", justify="right")
    table.add_column("entropy", _number(dom["mean_entropy"]), justify="right")
    for obj in objects:
        cells = [escape(obj["name"])]
        if len(scenarios) > 1:
            cells.append(str(obj["scenario"]))
        cells += [
            _number(obj["destinations"]),
            _number(obj["moves"]),
            _number(obj["distance"]),
            _number(obj["visited"]),
            _number(obj["entropy"]),
        ]
        table.add_row(*cells)
    console.print(table)
    console.print(
        "[dim]entropy: bits, of an object's node across episodes at a timestep, averaged over "
        f"timesteps; 0 = the same every episode, {_number(dom['max_entropy'])} = the most "
        "these episodes allow.[/]"
    )
