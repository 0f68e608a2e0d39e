"""The rules of graphs and DOMs that a JSON Schema cannot state, which ``evaluate`` relies on.

A graph is simple (unique node ids, edge ends that are nodes, no self-loops, at most one edge
between two nodes) with finite positions and distances. A DOM is what ``domify`` promises:
its ``graph_sha256`` is its graph's hash, episodes are numbered 1..E in order with the seeds
the format states, and every object's path has ``steps`` nodes, moves along one edge per
timestep (or stays), never moves when static and is the same in every episode when routine.
Both expect a document the schema has already accepted. :func:`check_header` is the common
header in Python, for documents read in bulk where jsonschema is too slow.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from real2sim.errors import DocumentError
from real2sim.strict_json import sha256_json, shown

_REMAKE = "make the DOM again with 'real2sim domify'"


def _finite(value: Any) -> bool:
    try:
        return math.isfinite(value)
    except OverflowError:  # an int beyond a float's range
        return False


def check_graph(data: Mapping[str, Any], source: str, field: str) -> None:
    """Refuse a node-link ``data`` that is not a simple graph with finite numbers."""
    node_ids: set[str] = set()
    for index, node in enumerate(data["nodes"]):
        node_id = node["id"]
        if node_id in node_ids:
            raise DocumentError(
                f"{source}: field '{field}.nodes[{index}].id': duplicate id {shown(node_id)}."
            )
        node_ids.add(node_id)
        position = node.get("position")
        if position is not None and not all(_finite(v) for v in position):
            raise DocumentError(
                f"{source}: field '{field}.nodes[{index}].position': values must be finite."
            )
    first_of: dict[tuple[str, str], int] = {}
    for index, edge in enumerate(data["edges"]):
        where = f"{source}: field '{field}.edges[{index}]"
        source_id, target_id = edge["source"], edge["target"]
        for end, node_id in (("source", source_id), ("target", target_id)):
            if node_id not in node_ids:
                raise DocumentError(f"{where}.{end}': {shown(node_id)} is not a node.")
        if source_id == target_id:
            raise DocumentError(f"{where}': an edge from {shown(source_id)} to itself.")
        if not _finite(edge["distance"]):
            raise DocumentError(f"{where}.distance': must be finite.")
        pair = (source_id, target_id) if source_id <= target_id else (target_id, source_id)
        if pair in first_of:
            raise DocumentError(
                f"{where}': a second edge between {shown(source_id)} and {shown(target_id)} "
                f"(the first is {field}.edges[{first_of[pair]}]); graphs are simple and "
                "undirected, at most one edge between two nodes: remove one."
            )
        first_of[pair] = index


def check_dom_rules(document: Mapping[str, Any], source: str) -> None:
    """Refuse a schema-valid DOM that breaks a rule of the format (see the module docstring)."""
    if len(document["episodes"]) != document["num_episodes"]:
        raise DocumentError(
            f"{source}: field 'episodes': {len(document['episodes'])} episodes, but "
            f"'num_episodes' says {document['num_episodes']}."
        )
    if document["graph_sha256"] != sha256_json(document["graph"]):
        raise DocumentError(
            f"{source}: field 'graph_sha256': does not match the graph (its sha256 is "
            f"{sha256_json(document['graph'])[:12]}...): the graph was changed after the DOM "
            f"was made; {_REMAKE}."
        )
    node_ids = {node["id"] for node in document["graph"]["nodes"]}
    _check_objects(document["objects"], node_ids, source)
    neighbours: dict[str, set[str]] = {node: set() for node in node_ids}
    for edge in document["graph"]["edges"]:
        neighbours[edge["source"]].add(edge["target"])
        neighbours[edge["target"]].add(edge["source"])
    scenarios = {entry["scenario"] for entry in document["objects"]}
    all_routine_seed = document["seed"] + 1 if scenarios == {"routine"} else None
    routine_paths: dict[str, list[str]] = {}
    for index, episode in enumerate(document["episodes"]):
        number = index + 1
        _check_numbering(episode, index, document["seed"] + number, all_routine_seed, source)
        paths = _checked_paths(document, episode, index, node_ids, source)
        for entry in document["objects"]:
            name, field = entry["name"], f"episodes[{index}].paths.{entry['name']}"
            _check_moves(paths[name], neighbours, source, field)
            if entry["scenario"] == "static" and len(set(paths[name])) > 1:
                raise DocumentError(
                    f"{source}: field '{field}': a static object never moves, but this path "
                    f"visits {len(set(paths[name]))} nodes; {_REMAKE}."
                )
            if entry["scenario"] == "routine":
                first = routine_paths.setdefault(name, paths[name])
                if paths[name] != first:
                    raise DocumentError(
                        f"{source}: field '{field}': differs from episode 1's; a routine "
                        f"object has the same path in every episode; {_REMAKE}."
                    )


def _check_objects(objects: Sequence[Mapping[str, Any]], node_ids: set[str], source: str) -> None:
    listed: dict[str, int] = {}
    for index, entry in enumerate(objects):
        name = entry["name"]
        if name in listed:
            raise DocumentError(
                f"{source}: field 'objects[{index}].name': {shown(name)} is listed twice (also "
                f"objects[{listed[name]}]); list each object once."
            )
        listed[name] = index
        for position, node in enumerate(entry["nodes"]):
            if node not in node_ids:
                raise DocumentError(
                    f"{source}: field 'objects[{index}].nodes[{position}]': {shown(node)} is "
                    "not a node of the graph."
                )


def _check_numbering(
    episode: Mapping[str, Any], index: int, seed: int, all_routine_seed: int | None, source: str
) -> None:
    """Episode ``index`` is number index+1 (commands count episodes by position), with the
    seed S+e, or S+1 in a DOM of routine objects only."""
    if episode["episode"] != index + 1:
        raise DocumentError(
            f"{source}: field 'episodes[{index}].episode': is {episode['episode']}, expected "
            f"{index + 1}; episodes are numbered 1..E in order, each once."
        )
    expected = all_routine_seed if all_routine_seed is not None else seed
    if episode["seed"] != expected:
        raise DocumentError(
            f"{source}: field 'episodes[{index}].seed': is {episode['seed']}, expected "
            f"{expected} (episode e uses seed S+e; a DOM of routine objects only, S+1)."
        )


def _checked_paths(
    document: Mapping[str, Any],
    episode: Mapping[str, Any],
    index: int,
    node_ids: set[str],
    source: str,
) -> Mapping[str, list[str]]:
    """The episode's paths, each a list of ``steps`` node ids, one per listed object."""
    names = [entry["name"] for entry in document["objects"]]
    steps = document["steps"]
    paths = episode.get("paths")
    field = f"episodes[{index}].paths"
    if not isinstance(paths, dict):
        raise DocumentError(f"{source}: field '{field}': missing or not an object.")
    if list(paths) != names:
        raise DocumentError(
            f"{source}: field '{field}': objects {shown(sorted(paths))} "
            f"differ from 'objects' {shown(sorted(names))}."
        )
    for name, path in paths.items():
        if not isinstance(path, list) or len(path) != steps:
            raise DocumentError(
                f"{source}: field '{field}.{name}': must be a list of {steps} node ids (steps)."
            )
        if not _all_nodes(path, node_ids):
            unknown = next(n for n in path if not isinstance(n, str) or n not in node_ids)
            raise DocumentError(
                f"{source}: field '{field}.{name}': {shown(unknown)} is not a node of the graph."
            )
    return paths


def _all_nodes(path: list[Any], node_ids: set[str]) -> bool:
    try:
        return node_ids.issuperset(path)
    except TypeError:  # a list or object among the steps
        return False


def _check_moves(
    path: Sequence[str], neighbours: Mapping[str, set[str]], source: str, field: str
) -> None:
    """Each step stays or follows one edge. Checked on the distinct steps first: a path of
    T timesteps has few of them, and a DOM holds thousands of paths."""
    steps = set(itertools.pairwise(path))
    if all(a == b or b in neighbours[a] for a, b in steps):
        return
    for t, (a, b) in enumerate(itertools.pairwise(path), start=1):
        if a != b and b not in neighbours[a]:
            raise DocumentError(
                f"{source}: field '{field}[{t}]': {shown(b)} at timestep {t + 1} is not a "
                f"neighbour of {shown(a)} at timestep {t}; an object follows one edge per "
                f"timestep or stays; {_REMAKE}."
            )


# --------------------------------------------------------------------------- the header in Python

_SHA256 = re.compile(r"^[0-9a-f]{64}$")


def is_sha256(value: Any) -> bool:
    # re.search, as jsonschema's "pattern" does, so both accept the same strings
    return isinstance(value, str) and _SHA256.search(value) is not None


def is_number(value: Any) -> bool:
    """A JSON Schema "number": an int or a float, not a bool."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def is_integer(value: Any) -> bool:
    """A JSON Schema "integer": also a float with an integral value, as jsonschema counts it."""
    return is_number(value) and (not isinstance(value, float) or value.is_integer())


def check_header(document: Mapping[str, Any], source: str) -> None:
    """The common header (``common.v1``'s ``header``) checked in Python, for a
    :data:`documents.SchemaCheck`; ``format`` and ``version`` are checked before."""
    for name in ("producer", "params", "inputs"):
        if name not in document:
            raise DocumentError(f"{source}: field '(document)': '{name}' is a required property.")
    producer = document["producer"]
    if not isinstance(producer, dict) or producer.get("name") != "real2sim":
        raise DocumentError(f"{source}: field 'producer': must be an object naming real2sim.")
    if not isinstance(producer.get("version"), str):
        raise DocumentError(f"{source}: field 'producer.version': must be a string.")
    if not isinstance(document["params"], dict):
        raise DocumentError(f"{source}: field 'params': must be an object.")
    check_each(document["inputs"], _is_input, source, "inputs", "{path, sha256, kind?}")


def _is_input(entry: Any) -> bool:
    return (
        isinstance(entry, dict)
        and isinstance(entry.get("path"), str)
        and is_sha256(entry.get("sha256"))
        and isinstance(entry.get("kind", ""), str)
    )


def check_each(
    items: Any, accepts: Callable[[Any], bool], source: str, field: str, what: str
) -> None:
    """Refuse ``items`` unless it is a list whose every item ``accepts`` takes; the message
    names the first one that is not ``what``."""
    if not isinstance(items, list):
        raise DocumentError(f"{source}: field '{field}': must be a list.")
    for index, item in enumerate(items):
        if not accepts(item):
            raise DocumentError(f"{source}: field '{field}[{index}]': must be {what}.")
