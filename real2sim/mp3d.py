"""Matterport3D navigation graphs (R2R connectivity files) -> real2sim scene graphs.

Nodes are the viewpoints with ``included: true``; edges are the undirected ``unobstructed``
pairs between included viewpoints; ``distance`` is the Euclidean distance in metres between
the pose translations (row-major 4x4 pose, indices 3, 7, 11). Optional Matterport region
labels give each node a room through :data:`real2sim.rooms.MP3D_REGION_ROOMS` (overridable),
and optional REVERIE object lists give each node its static objects.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.errors import DocumentError, InputError
from real2sim.rooms import MP3D_REGION_ROOMS, ROOMS, canonical_room


@dataclass(frozen=True)
class ImportConfig:
    """What ``real2sim import-mp3d`` was asked to do."""

    connectivity: tuple[Path, ...]
    """Connectivity JSON files (or directories of them, or an MP3D folder with connectivity/)."""
    regions: tuple[Path, ...] = ()
    """panorama_to_region.txt files or directories of them; matched to nodes by viewpoint id."""
    objects: tuple[Path, ...] = ()
    """Per-viewpoint object-list JSON files or directories of them."""
    room_overrides: Mapping[str, str | None] = field(default_factory=dict)
    """Region code -> room (or None) replacing entries of the default table."""


@dataclass(frozen=True)
class ImportedScan:
    scan: str
    document: dict[str, Any]
    warnings: tuple[str, ...]


def _expand(paths: Iterable[Path], pattern: str) -> list[Path]:
    found: list[Path] = []
    for path in paths:
        if path.is_dir():
            matches = sorted(path.glob(pattern))
            if not matches:
                raise InputError(f"{path}: no files matching {pattern!r} in this directory.")
            found.extend(matches)
        elif path.exists():
            found.append(path)
        else:
            raise InputError(f"{path}: no such file or directory.")
    return found


def resolve_inputs(config: ImportConfig) -> ImportConfig:
    """Expand directories; an MP3D data folder (with connectivity/, regions/, objects/ inside)
    brings its region labels and object lists along unless they were given explicitly."""
    connectivity: list[Path] = []
    regions = list(config.regions)
    objects = list(config.objects)
    for path in config.connectivity:
        if path.is_dir() and (path / "connectivity").is_dir():
            connectivity.append(path / "connectivity")
            if not config.regions and (path / "regions").is_dir():
                regions.append(path / "regions")
            if not config.objects and (path / "objects").is_dir():
                objects.append(path / "objects")
        else:
            connectivity.append(path)
    return ImportConfig(
        connectivity=tuple(_expand(connectivity, "*.json")),
        regions=tuple(_expand(regions, "*panorama_to_region.txt")),
        objects=tuple(_expand(objects, "*.json")),
        room_overrides=config.room_overrides,
    )


def parse_room_overrides(text: str) -> dict[str, str | None]:
    """``"c=Bedroom,C=Office,h=none"`` -> {"c": "Bedroom", "C": "Office", "h": None}."""
    overrides: dict[str, str | None] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        code, sep, room = item.partition("=")
        if not sep or not code.strip():
            raise InputError(f"--room-map: {item!r} is not CODE=ROOM (for example 'c=Bedroom').")
        room = room.strip()
        if room.lower() in ("", "none", "null", "-"):
            overrides[code.strip()] = None
            continue
        try:
            overrides[code.strip()] = canonical_room(room)
        except KeyError:
            raise InputError(
                f"--room-map: {room!r} is not a room; use one of {', '.join(ROOMS)} or 'none'."
            ) from None
    return overrides


def read_regions(paths: Sequence[Path]) -> dict[str, tuple[int, str]]:
    """viewpoint id -> (region index, region code) from panorama_to_region.txt files."""
    regions: dict[str, tuple[int, str]] = {}
    for path in paths:
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as error:
            raise InputError(f"{path}: cannot read region labels ({error}).") from None
        for number, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            parts = line.split()
            if len(parts) != 4 or not parts[2].lstrip("-").isdigit():
                raise InputError(
                    f"{path}:{number}: expected 'panorama_index viewpoint_id region_index "
                    f"region_code', found {line.strip()!r}."
                )
            regions[parts[1]] = (int(parts[2]), parts[3])
    return regions


def read_object_lists(paths: Sequence[Path]) -> dict[str, list[str]]:
    """viewpoint id -> sorted object names ("coffee#table" -> "coffee table")."""
    objects: dict[str, list[str]] = {}
    for path in paths:
        data = documents.read_json(path)
        if not isinstance(data, dict) or not all(isinstance(v, list) for v in data.values()):
            raise InputError(f"{path}: expected an object mapping viewpoint ids to lists of names.")
        for viewpoint, names in data.items():
            objects[viewpoint] = sorted({str(name).replace("#", " ").strip() for name in names})
    return objects


def _scan_name(path: Path) -> str:
    return path.stem.removesuffix("_connectivity")


def _read_connectivity(path: Path) -> list[dict[str, Any]]:
    data = documents.read_json(path)
    if not isinstance(data, list) or not data:
        raise DocumentError(f"{path}: expected a non-empty list of viewpoints (R2R connectivity).")
    count = len(data)
    for index, viewpoint in enumerate(data):
        where = f"{path}: field '[{index}]"
        if not isinstance(viewpoint, dict):
            raise DocumentError(f"{where}': expected an object.")
        for key in ("image_id", "pose", "included", "unobstructed"):
            if key not in viewpoint:
                raise DocumentError(f"{where}.{key}' is missing.")
        pose = viewpoint["pose"]
        if not (
            isinstance(pose, list)
            and len(pose) == 16
            and all(isinstance(v, (int, float)) and math.isfinite(v) for v in pose)
        ):
            raise DocumentError(f"{where}.pose': expected 16 finite numbers (row-major 4x4).")
        unobstructed = viewpoint["unobstructed"]
        if not (isinstance(unobstructed, list) and len(unobstructed) == count):
            raise DocumentError(f"{where}.unobstructed': expected {count} booleans.")
    return data


def import_scan(
    path: Path,
    regions: Mapping[str, tuple[int, str]],
    objects: Mapping[str, list[str]],
    room_table: Mapping[str, str | None],
    inputs: list[dict[str, Any]],
) -> ImportedScan:
    import networkx as nx

    viewpoints = _read_connectivity(path)
    scan = _scan_name(path)
    warnings: list[str] = []
    graph = nx.Graph(
        name=scan,
        source="matterport3d",
        distance_unit="m",
        position_frame="matterport3d world frame (z up), metres",
    )
    included = [i for i, viewpoint in enumerate(viewpoints) if viewpoint["included"]]
    positions: dict[int, list[float]] = {}
    unknown_codes: set[str] = set()
    for i in included:
        viewpoint = viewpoints[i]
        node_id = str(viewpoint["image_id"])
        pose = viewpoint["pose"]
        positions[i] = [float(pose[3]), float(pose[7]), float(pose[11])]
        attributes: dict[str, Any] = {"room": None, "position": positions[i]}
        if regions:
            index, code = regions.get(node_id, (None, None))
            if code is not None and code not in room_table:
                unknown_codes.add(code)
            attributes["room"] = room_table.get(code) if code is not None else None
            attributes["region"] = {"index": index, "code": code}
        if objects:
            attributes["objects"] = list(objects.get(node_id, []))
        if node_id in graph:
            raise DocumentError(
                f"{path}: field '[{i}].image_id': viewpoint {node_id!r} appears twice."
            )
        graph.add_node(node_id, **attributes)
    if not included:
        raise DocumentError(f"{path}: no viewpoint has 'included': true, so the scan has no nodes.")
    included_set = set(included)
    for i in included:
        for j in range(i + 1, len(viewpoints)):
            if j not in included_set:
                continue
            if viewpoints[i]["unobstructed"][j] or viewpoints[j]["unobstructed"][i]:
                distance = round(math.dist(positions[i], positions[j]), 6)
                graph.add_edge(
                    str(viewpoints[i]["image_id"]),
                    str(viewpoints[j]["image_id"]),
                    distance=distance,
                )
    if regions:
        missing = sum(1 for node in graph if graph.nodes[node]["region"]["code"] is None)
        if missing:
            warnings.append(f"{scan}: {missing} viewpoints have no region label (room left empty).")
    if unknown_codes:
        warnings.append(
            f"{scan}: region codes {sorted(unknown_codes)} are not in the room table; "
            "those nodes have no room (add them with --room-map CODE=ROOM)."
        )
    if not nx.is_connected(graph):
        warnings.append(
            f"{scan}: the graph has {nx.number_connected_components(graph)} connected components."
        )
    document = documents.new_document(
        "scene-graph",
        params={
            "source": "matterport3d",
            "room_table": dict(room_table),
            "with_regions": bool(regions),
            "with_objects": bool(objects),
        },
        inputs=[documents.file_input(path, "mp3d-connectivity"), *inputs],
        parent=None,
        graph=documents.graph_to_data(graph),
    )
    return ImportedScan(scan=scan, document=document, warnings=tuple(warnings))


def run(config: ImportConfig) -> list[ImportedScan]:
    """Import every scan of ``config``; one scene-graph document per scan."""
    config = resolve_inputs(config)
    room_table = {**MP3D_REGION_ROOMS, **config.room_overrides}
    regions = read_regions(config.regions)
    objects = read_object_lists(config.objects)
    scans: list[ImportedScan] = []
    for path in config.connectivity:
        scan = _scan_name(path)
        # Each scan records only the label files that belong to it, so its inputs stay honest.
        related = [
            documents.file_input(p, kind)
            for p, kind in [
                *((p, "mp3d-regions") for p in config.regions),
                *((p, "mp3d-objects") for p in config.objects),
            ]
            if scan in p.name or len(config.connectivity) == 1
        ]
        scans.append(import_scan(path, regions, objects, room_table, related))
    names = [scan.scan for scan in scans]
    duplicates = {name for name in names if names.count(name) > 1}
    if duplicates:
        raise InputError(f"scans given more than once: {', '.join(sorted(duplicates))}.")
    return scans


def write_scans(scans: Sequence[ImportedScan], output: Path) -> list[dict[str, Any]]:
    """Write each scan's scene graph into the folder ``output`` as ``<scan>.scene-graph.json``
    (or, for a single scan, to the ``.json`` file ``output``); one summary row per scan."""
    single_file = len(scans) == 1 and output.suffix == ".json"
    if len(scans) > 1 and output.suffix == ".json":
        raise InputError(
            f"-o {output}: {len(scans)} scans need an output folder, not a .json file."
        )
    rows = []
    for scan in scans:
        target = output if single_file else output / f"{scan.scan}.scene-graph.json"
        documents.write_document(scan.document, target)
        rows.append(scan_summary(scan, target))
    return rows


def scan_summary(scan: ImportedScan, written: Path) -> dict[str, Any]:
    """scan, nodes, edges, nodes_with_room, regions (distinct region labels) and file."""
    nodes = scan.document["graph"]["nodes"]
    region_ids = {node["region"]["index"] for node in nodes if node.get("region")} - {None}
    return {
        "scan": scan.scan,
        "nodes": len(nodes),
        "edges": len(scan.document["graph"]["edges"]),
        "nodes_with_room": sum(1 for node in nodes if node["room"]),
        "regions": len(region_ids),
        "file": str(written),
    }
