"""Exports of real2sim documents into the forms other tools read.

- ``paper``: a DOM as the paper's nested dictionaries ``{t: {node_id: [objects]}}`` per episode.
- ``graphml``: the graph for Gephi, yEd, igraph; list attributes become JSON strings and
  ``position`` becomes ``x``, ``y``, ``z``, since GraphML holds only scalars.
- ``node-link``: the bare networkx node-link data (``edges="edges"``), no real2sim header.
- ``transforms`` and ``ply``: a workspace's recovered poses as a nerfstudio/instant-ngp
  ``transforms.json`` (with ``points.ply`` beside it), or the points alone as PLY.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, get_args

from real2sim import documents
from real2sim.domify import timeline
from real2sim.errors import InputError

if TYPE_CHECKING:
    from real2sim.workspace import Workspace

ExportFormat = Literal["paper", "graphml", "node-link"]
EXPORT_FORMATS: tuple[str, ...] = get_args(ExportFormat)
SUFFIXES = {"paper": ".timeline.json", "graphml": ".graphml", "node-link": ".node-link.json"}
POSE_FORMATS: tuple[str, ...] = ("transforms", "ply")


def paper_timeline(
    document: Mapping[str, Any], source: Mapping[str, Any], episode: int | None = None
) -> dict[str, Any]:
    """The paper's form of a DOM: a dom-timeline document, or with ``episode`` (1-based) the
    bare nested dictionary of that one episode, exactly as the supplement describes it."""
    count = len(document["episodes"])
    if episode is not None:
        if not 1 <= episode <= count:
            raise InputError(f"--episode must be between 1 and {count}, got {episode}.")
        return timeline(document, episode - 1)
    return documents.new_document(
        "dom-timeline",
        params={"format": "paper"},
        inputs=[source],
        steps=document["steps"],
        objects=[entry["name"] for entry in document["objects"]],
        episodes=[
            {"episode": entry["episode"], "seed": entry["seed"], "timeline": timeline(document, i)}
            for i, entry in enumerate(document["episodes"])
        ],
    )


def _graphml_safe(graph: Any) -> Any:
    safe = graph.copy()
    for _, attributes in safe.nodes(data=True):
        position = attributes.pop("position", None)
        if position is not None:
            attributes["x"], attributes["y"], attributes["z"] = position
        for key, value in list(attributes.items()):
            if value is None:
                del attributes[key]
            elif isinstance(value, (list, dict)):
                attributes[key] = json.dumps(value, ensure_ascii=False, sort_keys=True)
    for key, value in list(safe.graph.items()):
        if value is None or isinstance(value, (list, dict)):
            safe.graph[key] = json.dumps(value, ensure_ascii=False, sort_keys=True)
    for _, _, attributes in safe.edges(data=True):
        for key, value in list(attributes.items()):
            if isinstance(value, (list, dict)):
                attributes[key] = json.dumps(value, ensure_ascii=False, sort_keys=True)
    return safe


def run(
    path: Path, export_format: str, output: Path | None = None, episode: int | None = None
) -> Path:
    """Export the document at ``path``; returns the file written."""
    import networkx as nx

    if export_format not in EXPORT_FORMATS:
        raise InputError(
            f"--format: {export_format!r} is not a format; use one of {', '.join(EXPORT_FORMATS)}."
        )
    document = documents.read_document(path)
    kind = documents.kind_of(document)
    if output is None:
        stem = path.name.removesuffix(".json")
        output = path.with_name(stem + SUFFIXES[export_format])
    source = documents.file_input(path, kind)
    if export_format == "paper":
        if kind != "dom":
            raise InputError(f"{path}: --format paper exports a DOM, this is a {kind} document.")
        data = paper_timeline(document, source, episode)
        with documents.atomic_writer(output) as handle:
            handle.write(documents.dumps(data))
        return output
    if "graph" not in document:
        raise InputError(f"{path}: a {kind} document holds no graph to export.")
    if export_format == "node-link":
        with documents.atomic_writer(output) as handle:
            handle.write(documents.dumps(document["graph"]))
        return output
    graph = documents.graph_of(document)
    with documents.atomic_writer(output, "wb") as handle:
        nx.write_graphml(_graphml_safe(graph), handle)
    return output


def run_poses(
    workspace: Workspace, poses_path: Path, export_format: str, output: Path | None = None
) -> Path:
    """Export the poses document ``poses_path`` of ``workspace`` as one of
    :data:`POSE_FORMATS` (default output ./transforms.json or ./points.ply); returns the file
    written."""
    from real2sim import poses

    document = documents.read_document(poses_path, expected="poses")
    model_dir = workspace.root / "colmap" / document["model"]["path"]
    if export_format == "ply":
        return poses.write_ply(model_dir, output or Path("points.ply"), document["position_frame"])
    target = output or Path("transforms.json")
    ply = poses.write_ply(model_dir, target.with_name("points.ply"), document["position_frame"])
    return poses.write_transforms(document, target, workspace.images_dir, ply=ply)
