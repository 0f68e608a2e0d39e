"""The capture document's parts: images without duplicates, nodes, edges, scale, marked
supports; its scene graph."""

from __future__ import annotations

import itertools
import os
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.errors import InputError
from real2sim.ingest.examine import Outcome
from real2sim.ingest.names import inside, natural_key, node_id_of, path_key, plural
from real2sim.ingest.rejections import DUPLICATE_PREFIX, Reason, rejection_entry
from real2sim.ingest.walk import Plan
from real2sim.strict_json import shown
from real2sim.userfiles import field_path


def keep_first_copies(
    outcomes: Sequence[Outcome], rejected: list[dict[str, Any]]
) -> list[dict[str, Any]]:
    """The image records, without exact duplicates: the first in sorted path order is kept,
    the others are rejected (onto ``rejected``) pointing at it."""
    records: list[dict[str, Any]] = []
    kept: dict[str, str] = {}
    for outcome in outcomes:
        if outcome.rejection is not None:
            rejected.append(outcome.rejection)
        if outcome.record is None:
            continue
        record = outcome.record
        first = kept.setdefault(record["sha256"], record["path"])
        if first == record["path"]:
            records.append(record)
            continue
        rejected.append(
            rejection_entry(
                record["path"],
                record["node"],
                DUPLICATE_PREFIX + first,
                f"the same bytes (sha256 {record['sha256'][:12]}...) as {first}",
                size=record["bytes"],
                mtime_ns=record["mtime_ns"],
                sha256=record["sha256"],
            )
        )
    return records


def capture_nodes(
    plan: Plan, records: Sequence[Mapping[str, Any]], rejected: list[dict[str, Any]]
) -> tuple[list[dict[str, Any]], set[str]]:
    """The nodes with at least one usable image, and the ids of those without (rejected)."""
    images_of: dict[str, list[str]] = {node: [] for node in plan.nodes}
    for record in records:
        images_of[record["node"]].append(record["path"])
    entries = Counter(candidate.node for candidate in plan.candidates)
    entries.update(entry["node"] for entry in plan.rejected)
    nodes: list[dict[str, Any]] = []
    dropped: set[str] = set()
    for node in plan.nodes:
        if images_of[node]:
            room, source = plan.rooms[node]
            nodes.append(
                {"id": node, "room": room, "room_source": source, "images": images_of[node]}
            )
            continue
        dropped.add(node)
        if node in plan.unlistable:
            continue  # its folder could not be listed, and that rejection says so
        detail = (
            f"none of its {plural(entries[node], 'file')} is a usable image (see above)"
            if entries[node]
            else "no files"
        )
        rejected.append(
            rejection_entry(plan.folders.get(node), node, Reason.EMPTY_NODE_FOLDER, detail)
        )
    return nodes, dropped


def capture_edges(
    manifest: Mapping[str, Any] | None, nodes: Sequence[str], dropped: set[str], warn: list[str]
) -> list[dict[str, Any]]:
    """The manifest's edges between the nodes kept, or else a chain in sorted order."""
    if manifest is not None and "edges" in manifest:
        edges: list[dict[str, Any]] = []
        for edge in manifest["edges"]:
            lost = [end for end in (edge["source"], edge["target"]) if end in dropped]
            if lost:
                warn.append(
                    f"{manifest['file']}: edge {edge['source']} - {edge['target']} left out: "
                    f"node {lost[0]!r} has no usable image."
                )
                continue
            edges.append({**edge, "origin": "manifest"})
        if not edges and len(nodes) > 1:
            warn.append(
                f"{manifest['file']}: no edges between the {len(nodes)} nodes; the graph has no "
                "walkable links until you add some (or run pose recovery)."
            )
        return sorted(edges, key=lambda e: (natural_key(e["source"]), natural_key(e["target"])))
    edges = [
        {"source": a, "target": b, "distance": None, "origin": "chain"}
        for a, b in itertools.pairwise(nodes)
    ]
    if edges:
        shown = " - ".join(nodes[:6]) + (" - ..." if len(nodes) > 6 else "")
        warn.append(
            f"no edges given, so the {len(nodes)} nodes are linked in a chain in sorted order "
            f"({shown}) with unknown distances. Give the real ones under 'edges:' in a manifest "
            "(capture.yaml, see docs/ingest.md), or recover them from the photos "
            "('real2sim poses', or 'real2sim build --poses')."
        )
    return edges


def capture_scale(
    manifest: Mapping[str, Any] | None,
    photos: str,
    plan: Plan,
    dropped: set[str],
    images: Mapping[str, Any],
    rejected: Mapping[str, Any],
    warn: list[str],
) -> dict[str, Any] | None:
    """The manifest's known distance between two nodes or images, checked against the capture."""
    if manifest is None or "scale" not in manifest:
        return None
    base = os.path.dirname(os.path.abspath(manifest["file"]))
    between: list[str] = []
    for index, name in enumerate(manifest["scale"]["between"]):
        where = f"{manifest['file']}: field 'scale.between[{index}]'"
        relative = Path(os.path.relpath(os.path.join(base, name), photos)).as_posix()
        if node_id_of(name) in plan.nodes:
            lost = node_id_of(name) in dropped
            between.append(node_id_of(name))
        elif relative in images:
            lost = False
            between.append(relative)
        elif relative in rejected:
            lost = True
        else:
            raise InputError(f"{where}: {name!r} is neither a node nor an image of the capture.")
        if lost:
            warn.append(f"{where}: {name!r} was rejected, so the capture has no known scale.")
            return None
    return {"between": between, "distance": manifest["scale"]["distance"], "unit": "m"}


def capture_supports(
    manifest: Mapping[str, Any] | None,
    photos: str,
    images: Mapping[str, Any],
    rejected: Mapping[str, Any],
    warn: list[str],
) -> dict[str, list[dict[str, Any]]] | None:
    """The supports the manifest marks, by photo path (sorted), each with ``source:
    "manifest"``; None when it marks none. A photo must be one of the capture's, a box inside
    it; the supports of a rejected or missing photo are left out with a warning."""
    if manifest is None or "supports" not in manifest:
        return None
    file = manifest["file"]
    base = os.path.dirname(os.path.abspath(file))
    marked: dict[str, list[dict[str, Any]]] = {}
    for view, marks in manifest["supports"].items():
        where = f"{file}: field '{field_path(('supports', view))}'"
        relative = _photo_of(where, view, base, photos)
        if relative in rejected:
            reason = rejected[relative]["reason"]
            warn.append(f"{where}: {shown(view)} was rejected ({reason}); its supports are unused.")
            continue
        if not os.path.lexists(os.path.join(photos, relative)):  # a photo since removed
            warn.append(
                f"{where}: {shown(view)}: no such photo, so its supports are unused; remove them "
                "from the manifest."
            )
            continue
        if relative not in images:
            raise InputError(
                f"{where}: {shown(view)} is not one of the capture's photos; give the path of a "
                "photo of the capture, relative to the manifest (e.g. bathroom/view_1.jpg)."
            )
        if relative in marked:
            raise InputError(f"{where}: names the photo {shown(relative)} a second time.")
        _check_boxes(file, view, marks, images[relative])
        marked[relative] = [{**mark, "source": "manifest"} for mark in marks]
    return {path: marked[path] for path in sorted(marked, key=path_key)}


def _check_boxes(
    file: str, view: str, marks: Sequence[Mapping[str, Any]], record: Mapping[str, Any]
) -> None:
    """InputError for the first box of ``marks`` that reaches past its photo's edge."""
    width, height = record["width"], record["height"]
    for index, mark in enumerate(marks):
        _, _, x1, y1 = mark["box"]
        if x1 > width or y1 > height:
            box = ", ".join(f"{value:g}" for value in mark["box"])
            raise InputError(
                f"{file}: field '{field_path(('supports', view, index, 'box'))}': [{box}] is "
                f"outside the photo ({width}x{height} pixels, upright); give pixels of the "
                f"original photo, x within 0..{width} and y within 0..{height}."
            )


def _photo_of(where: str, view: str, base: str, photos: str) -> str:
    """``view`` (relative to the manifest's folder ``base``) as a path in the photo folder."""
    absolute = os.path.normpath(os.path.join(base, view))
    if os.path.isabs(view) or not inside(absolute, photos) or absolute == photos:
        raise InputError(
            f"{where}: {shown(view)} is not inside the photo folder {photos}; name a photo of "
            "the capture, relative to the manifest."
        )
    return Path(os.path.relpath(absolute, photos)).as_posix()


def no_usable_image_message(photos: str, plan: Plan, rejected: Sequence[Mapping[str, Any]]) -> str:
    """The message for a capture without a single usable image: what was found instead."""
    reasons = Counter(
        "duplicate" if entry["reason"].startswith(DUPLICATE_PREFIX) else entry["reason"]
        for entry in rejected
    )
    files = len(plan.candidates) + len(plan.rejected)
    found = [f"found {plural(files, 'file')} in {plural(len(plan.nodes), 'node')}"]
    if reasons:
        found.append("rejected " + ", ".join(f"{n} {why}" for why, n in sorted(reasons.items())))
    if plan.skipped:
        found.append(f"skipped {plan.skipped} hidden or ignored entries")
    return (
        f"{photos}: no usable image ({'; '.join(found)}). Put JPEG, PNG or WebP photos in one "
        "subfolder per location, or list them in a manifest (see docs/ingest.md)."
    )


def scene_graph_data(capture: Mapping[str, Any]) -> dict[str, Any]:
    """The capture as networkx node-link data (``edges="edges"``), for a scene graph's "graph".

    Nodes carry their room and images (path, sha256, working copy, and the supports the
    manifest marks in it, when it marks any), and no position. An edge without a known
    distance gets 1.0 and ``estimated: true``; ``distance_unit`` is "m" only when every edge
    has a known distance (the manifest's, in metres).
    """
    import networkx as nx

    images = {record["path"]: record for record in capture["images"]}
    supports = capture.get("supports") or {}
    edges = capture["edges"]
    metric = bool(edges) and all(edge["distance"] is not None for edge in edges)
    graph = nx.Graph(
        name=capture.get("name") or Path(capture["photos"]).name,
        source="capture",
        distance_unit="m" if metric else "unknown",
    )
    for node in capture["nodes"]:
        graph.add_node(
            node["id"],
            room=node["room"],
            room_source=node.get("room_source"),
            images=[_image_entry(images[path], supports.get(path)) for path in node["images"]],
        )
    for edge in edges:
        if edge["distance"] is None:
            graph.add_edge(edge["source"], edge["target"], distance=1.0, estimated=True)
        else:
            graph.add_edge(edge["source"], edge["target"], distance=float(edge["distance"]))
    return documents.graph_to_data(graph)


def _image_entry(
    record: Mapping[str, Any], supports: Sequence[Mapping[str, Any]] | None
) -> dict[str, Any]:
    """A scene-graph node's entry for one photo of the capture."""
    entry = {
        "path": record["path"],
        "sha256": record["sha256"],
        "working_copy": record["working_copy"],
        # Later stages map what they find on the working copy back to the original's pixels
        # with these.
        "width": record["width"],
        "height": record["height"],
        "scale": record["scale"],
    }
    if supports:  # only then: a capture without marked supports keeps its graph's bytes
        entry["supports"] = [dict(mark) for mark in supports]
    return entry
