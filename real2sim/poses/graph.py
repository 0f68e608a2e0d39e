"""The pose graph: node positions, covisibility edges, bridges between parts, the metric scale."""

from __future__ import annotations

import itertools
import math
import statistics
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from real2sim.poses.geometry import _DECIMALS, _rounded

if TYPE_CHECKING:
    import networkx as nx
    import numpy as np

    from real2sim.poses.cameras import _Photo

NEARBY_FACTOR = 3.0
"""Without ``max_edge_distance``, covisibility edges are at most this many times the median
distance from a node to its nearest placed neighbour."""


def node_centres_from_cameras(
    graph: nx.Graph, photos: Sequence[_Photo], camera_centres: Mapping[str, np.ndarray]
) -> dict[str, np.ndarray]:
    """The mean camera centre of each node's registered photos (those in ``camera_centres``, by
    COLMAP name), in the model frame; nodes without one are left out."""
    import numpy as np

    node_centres: dict[str, np.ndarray] = {}
    for node in graph.nodes:
        members = [p.colmap_name for p in photos if p.node == node]
        members = [name for name in members if name in camera_centres]
        if members:
            node_centres[str(node)] = np.mean([camera_centres[name] for name in members], axis=0)
    return node_centres


def nearby_limit(positions: Mapping[str, Sequence[float]], factor: float = NEARBY_FACTOR) -> float:
    """``factor`` times the median distance from a node to its nearest other node (inf for
    fewer than two nodes)."""
    import numpy as np

    if len(positions) < 2:
        return math.inf
    points = np.array(list(positions.values()), float)
    distances = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
    np.fill_diagonal(distances, np.inf)
    nearest = distances.min(axis=1)
    return factor * float(np.median(nearest))


def _distance(a: Sequence[float], b: Sequence[float]) -> float:
    return math.dist(a, b)


def _shared(shared_points: Mapping[tuple[str, str], int], a: str, b: str) -> int:
    return int(shared_points.get((a, b), 0) or shared_points.get((b, a), 0))


def build_pose_graph(
    graph: nx.Graph,
    positions: Mapping[str, Sequence[float]],
    shared_points: Mapping[tuple[str, str], int],
    edge_origins: Mapping[frozenset[str], str],
    min_shared_points: int,
    max_edge_distance: float | None,
    distance_unit: str,
) -> tuple[nx.Graph, list[str], float]:
    """The input ``graph`` with pose-derived edges; the warnings and the distance limit used.

    - placed nodes (those in ``positions``) get ``position``; the others lose any old one;
    - placed pairs whose photos share at least ``min_shared_points`` 3D points, no further apart
      than the limit, are linked: ``origin: "covisibility"``, ``shared_points``, ``distance``;
    - earlier edges: "chain" edges (ingest's guess) between placed nodes are dropped, other
      edges between placed nodes are kept with their distance measured (or the manifest's in
      metres), edges to unplaced nodes are kept as they were and flagged ``unplaced_endpoint``;
    - components of placed nodes are joined by the shortest links between them (``bridged``).
    """
    import networkx as nx

    result = nx.Graph()
    result.graph.update(graph.graph)
    for node, data in graph.nodes(data=True):
        attributes = {key: value for key, value in data.items() if key != "position"}
        if node in positions:
            attributes["position"] = _rounded(list(positions[node]), 6)
        result.add_node(node, **attributes)
    limit = max_edge_distance if max_edge_distance is not None else nearby_limit(positions)
    placed = sorted(positions)
    for a, b in itertools.combinations(placed, 2):
        count = _shared(shared_points, a, b)
        distance = _distance(positions[a], positions[b])
        if count >= min_shared_points and distance <= limit:
            result.add_edge(
                a, b, distance=round(distance, 6), origin="covisibility", shared_points=count
            )
    lengths = [data["distance"] for _, _, data in result.edges(data=True)]
    placeholder = round(statistics.median(lengths), 6) if lengths else 1.0
    for a, b, data in graph.edges(data=True):
        _add_earlier_edge(
            result, a, b, data, positions, shared_points, edge_origins, distance_unit, placeholder
        )
    bridges = _bridge_components(result, positions, shared_points)
    warn: list[str] = []
    if bridges:
        warn.append(
            f"{bridges} bridging edge(s) (bridged: true) join parts of the graph whose photos "
            f"share fewer than {min_shared_points} points or lie further apart than "
            f"{limit:.3g} {distance_unit}; check them, or add photos between those places."
        )
    components = nx.number_connected_components(result) if len(result) else 0
    if components > 1:
        lonely = sorted(str(node) for node in result if result.degree(node) == 0)
        warn.append(
            f"the graph has {components} separate parts: a node without a registered photo and "
            f"without an edge cannot be linked ({', '.join(lonely) or 'no node is isolated'}). "
            "Give its edges in the manifest (capture.yaml), or add photos that overlap with its "
            "neighbours."
        )
    return result, warn, limit


def _add_earlier_edge(
    result: nx.Graph,
    a: str,
    b: str,
    data: Mapping[str, Any],
    positions: Mapping[str, Sequence[float]],
    shared_points: Mapping[tuple[str, str], int],
    edge_origins: Mapping[frozenset[str], str],
    distance_unit: str,
    placeholder: float,
) -> None:
    """Carry an edge of the input graph over (see :func:`build_pose_graph`)."""
    origin = str(data.get("origin") or edge_origins.get(frozenset((a, b)), "input"))
    estimated = bool(data.get("estimated"))
    attributes = {key: value for key, value in data.items() if key not in ("distance", "estimated")}
    attributes["origin"] = origin
    if a in positions and b in positions:
        if origin == "chain":
            return  # ingest's guess; the poses say which nodes are linked
        if not estimated and distance_unit == "m":
            distance, attributes["distance_source"] = float(data["distance"]), origin
        else:
            distance = _distance(positions[a], positions[b])
            attributes["distance_source"] = "positions"
        attributes["shared_points"] = _shared(shared_points, a, b)
        result.add_edge(a, b, distance=round(distance, 6), **attributes)
        return
    attributes["unplaced_endpoint"] = True
    if estimated:
        # A placeholder in the graph's unit: the median length of the placed edges.
        attributes.update(distance=placeholder, estimated=True)
    else:
        attributes["distance"] = float(data["distance"])
        if distance_unit != "m":
            attributes["distance_unit"] = "m"  # the manifest's metres in a COLMAP-unit graph
    result.add_edge(a, b, **attributes)


def _bridge_components(
    result: nx.Graph,
    positions: Mapping[str, Sequence[float]],
    shared_points: Mapping[tuple[str, str], int],
) -> int:
    """Join the components of placed nodes by the shortest links between them (Kruskal over
    the placed pairs); the number of links added."""
    import networkx as nx

    placed = sorted(positions)
    component_of = {
        node: index
        for index, members in enumerate(nx.connected_components(result.subgraph(placed)))
        for node in members
    }
    parent = {index: index for index in set(component_of.values())}

    def root(index: int) -> int:
        while parent[index] != index:
            parent[index] = parent[parent[index]]
            index = parent[index]
        return index

    if len(parent) < 2:
        return 0
    bridges = 0
    pairs = sorted(
        itertools.combinations(placed, 2),
        key=lambda pair: (_distance(positions[pair[0]], positions[pair[1]]), pair),
    )
    for a, b in pairs:
        root_a, root_b = root(component_of[a]), root(component_of[b])
        if root_a == root_b:
            continue
        parent[root_a] = root_b
        result.add_edge(
            a,
            b,
            distance=round(_distance(positions[a], positions[b]), 6),
            origin="bridge",
            bridged=True,
            shared_points=_shared(shared_points, a, b),
        )
        bridges += 1
        if bridges == len(parent) - 1:
            break
    return bridges


def _edge_origins(capture: Mapping[str, Any]) -> dict[frozenset[str], str]:
    return {
        frozenset((str(edge["source"]), str(edge["target"]))): str(edge.get("origin") or "input")
        for edge in capture.get("edges") or ()
    }


def _scale(
    capture: Mapping[str, Any],
    node_centres: Mapping[str, Any],
    photo_centres: Mapping[str, Any],
) -> tuple[float, dict[str, Any] | None, list[str]]:
    """The factor from model units to metres (1.0 without a usable known distance)."""
    known = capture.get("scale")
    if not known:
        return 1.0, None, []
    ends = []
    for name in known["between"]:
        centre = node_centres.get(name)
        if centre is None:
            centre = photo_centres.get(name)
        if centre is None:
            return (
                1.0,
                None,
                [
                    f"the capture's known distance between {known['between'][0]!r} and "
                    f"{known['between'][1]!r} cannot be used: {name!r} has no registered photo. "
                    "Distances stay in COLMAP units (distance_unit 'colmap')."
                ],
            )
        ends.append(centre)
    model_distance = _distance(ends[0], ends[1])
    if model_distance < 1e-9:
        return (
            1.0,
            None,
            [
                f"the capture's known distance between {known['between'][0]!r} and "
                f"{known['between'][1]!r} cannot be used: they are at the same place in the model. "
                "Distances stay in COLMAP units (distance_unit 'colmap')."
            ],
        )
    factor = float(known["distance"]) / model_distance
    return (
        factor,
        {
            "between": list(known["between"]),
            "distance": float(known["distance"]),
            "unit": str(known.get("unit", "m")),
            "model_distance": round(model_distance, _DECIMALS),
            "factor": round(factor, _DECIMALS),
        },
        [],
    )


def _covisibility(model: Any, node_of_image: Mapping[int, str]) -> dict[tuple[str, str], int]:
    """For each pair of nodes, how many 3D points photos of both observe."""
    counts: Counter[tuple[str, str]] = Counter()
    for point in model.points3D.values():
        nodes = sorted(
            {node_of_image[e.image_id] for e in point.track.elements if e.image_id in node_of_image}
        )
        for pair in itertools.combinations(nodes, 2):
            counts[pair] += 1
    return dict(counts)
