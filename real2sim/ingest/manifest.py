"""The capture manifest: finding it, parsing YAML/JSON/TOML, checking it against its schema."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

from real2sim.errors import InputError
from real2sim.ingest.names import natural_key, node_id_of
from real2sim.rooms import ROOMS, canonical_room
from real2sim.strict_json import cut, shown
from real2sim.userfiles import field_path, read_user_file

MANIFEST_NAMES = ("capture.yaml", "capture.yml", "capture.json", "capture.toml")
MANIFEST_SCHEMA = "capture-manifest.v1.schema.json"


def find_manifest(photos: Path) -> Path | None:
    """The manifest inside ``photos`` (capture.yaml, .yml, .json or .toml), or None.

    Raises InputError when there is more than one: either could be the one meant.
    """
    found = [photos / name for name in MANIFEST_NAMES if (photos / name).is_file()]
    if len(found) > 1:
        names = ", ".join(path.name for path in found)
        raise InputError(
            f"{photos}: several manifests ({names}); keep one, or choose one with --manifest."
        )
    return found[0] if found else None


@cache
def _manifest_validator() -> Any:
    import jsonschema

    text = resources.files("real2sim").joinpath("schemas", MANIFEST_SCHEMA).read_text("utf-8")
    return jsonschema.Draft202012Validator(json.loads(text))


def _parse_manifest(path: Path) -> Any:
    suffix = path.suffix.lower()
    if suffix not in (".yaml", ".yml", ".json", ".toml"):
        raise InputError(
            f"{path}: unknown manifest type {shown(suffix or '(no extension)')}; "
            "name it .yaml, .yml, .json or .toml."
        )
    return read_user_file(path, "manifest")


def _string_node_ids(path: Path, data: Any) -> Any:
    """The manifest with node ids as NFC strings: YAML reads ``2:`` as the integer 2, and a
    node called 2 is what was meant."""

    def text(value: Any) -> Any:
        return str(value) if isinstance(value, int) and not isinstance(value, bool) else value

    if not isinstance(data, dict):
        return data
    data = dict(data)
    if isinstance(data.get("nodes"), dict):
        nodes: dict[str, Any] = {}
        for key, value in data["nodes"].items():
            key = text(key)
            if not isinstance(key, str):
                raise InputError(
                    f"{path}: field 'nodes': node id {shown(key)} is not text; quote it."
                )
            if node_id_of(key) in nodes:
                raise InputError(
                    f"{path}: field '{field_path(('nodes', key))}': this node is given twice."
                )
            nodes[node_id_of(key)] = {} if value is None else value
        data["nodes"] = nodes
    if isinstance(data.get("edges"), list):
        data["edges"] = [
            {**edge, **{end: text(edge[end]) for end in ("source", "target") if end in edge}}
            if isinstance(edge, dict)
            else edge
            for edge in data["edges"]
        ]
    scale = data.get("scale")
    if isinstance(scale, dict) and isinstance(scale.get("between"), list):
        data["scale"] = {**scale, "between": [text(item) for item in scale["between"]]}
    return data


def read_manifest(path: Path) -> dict[str, Any]:
    """Read and check a capture manifest: ``{"nodes": {id: {"images"?, "room"?}}, "edges"?,
    "scale"?}`` with canonical room names, string node ids and ``images`` always a list.

    Checked here: the JSON Schema (``real2sim/schemas/capture-manifest.v1.schema.json``), room
    names, every node listing images or none doing so, edges (no self-loops or repeats; when
    nodes list images, endpoints that are nodes). What needs the photo folder is checked by
    :func:`run`. Every failure is an InputError that names the file and the field.
    """
    data = _string_node_ids(path, _parse_manifest(path))
    if data is None:
        raise InputError(f"{path}: the manifest is empty; see docs/ingest.md for its format.")
    errors = sorted(
        _manifest_validator().iter_errors(data),
        key=lambda error: (len(error.absolute_path), list(map(str, error.absolute_path))),
    )
    if errors:
        error = errors[0]
        raise InputError(
            f"{path}: field '{field_path(error.absolute_path)}': {cut(error.message)}. "
            "See docs/ingest.md for the manifest format."
        )
    manifest: dict[str, Any] = {"nodes": {}}
    for node_id, spec in data.get("nodes", {}).items():
        entry: dict[str, Any] = {}
        if "images" in spec:
            images = spec["images"]
            entry["images"] = [images] if isinstance(images, str) else list(images)
        if "room" in spec:
            try:
                entry["room"] = canonical_room(spec["room"])
            except KeyError:
                raise InputError(
                    f"{path}: field '{field_path(('nodes', node_id, 'room'))}': "
                    f"{shown(spec['room'])} is not a room; "
                    f"use one of {', '.join(ROOMS)}, or null for none."
                ) from None
        manifest["nodes"][node_id] = entry
    listing = [node for node, spec in manifest["nodes"].items() if "images" in spec]
    if listing and len(listing) != len(manifest["nodes"]):
        missing = next(node for node, spec in manifest["nodes"].items() if "images" not in spec)
        raise InputError(
            f"{path}: field '{field_path(('nodes', missing))}': has no 'images' while other "
            "nodes list theirs; "
            "either every node lists its images, or none does (one folder per node)."
        )
    if "edges" in data:
        known = manifest["nodes"] if listing else None
        manifest["edges"] = _read_edges(path, data["edges"], known)
    if "scale" in data:
        first, second = (str(item) for item in data["scale"]["between"])
        if first == second:
            raise InputError(f"{path}: field 'scale.between': names {shown(first)} twice.")
        manifest["scale"] = {
            "between": [first, second],
            "distance": float(data["scale"]["distance"]),
        }
    return manifest


def _read_edges(
    path: Path, edges: Sequence[Mapping[str, Any]], nodes: Mapping[str, Any] | None
) -> list[dict[str, Any]]:
    seen: dict[frozenset[str], int] = {}
    result: list[dict[str, Any]] = []
    for index, edge in enumerate(edges):
        source, target = node_id_of(str(edge["source"])), node_id_of(str(edge["target"]))
        where = f"{path}: field 'edges[{index}]"
        if source == target:
            raise InputError(f"{where}': an edge from {shown(source)} to itself.")
        for end, name in (("source", source), ("target", target)):
            if nodes is not None and name not in nodes:
                known = cut(", ".join(sorted(nodes, key=natural_key)))
                raise InputError(
                    f"{where}.{end}': {shown(name)} is not a node of this manifest "
                    f"(nodes: {known})."
                )
        pair = frozenset((source, target))
        if pair in seen:
            raise InputError(
                f"{where}': {cut(source)} - {cut(target)} is already given at edges[{seen[pair]}]."
            )
        seen[pair] = index
        distance = edge.get("distance")
        result.append(
            {
                "source": source,
                "target": target,
                "distance": None if distance is None else float(distance),
            }
        )
    return result
