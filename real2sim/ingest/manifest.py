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
    """The manifest with node ids (and the photos supports are marked in) as NFC strings: YAML
    reads ``2:`` as the integer 2, and a node called 2 is what was meant."""
    if not isinstance(data, dict):
        return data
    data = dict(data)
    if isinstance(data.get("nodes"), dict):
        nodes = _text_keys(path, "nodes", data["nodes"], ("node id", "node"))
        data["nodes"] = {node: {} if spec is None else spec for node, spec in nodes.items()}
    if isinstance(data.get("edges"), list):
        data["edges"] = [
            {**edge, **{end: _text(edge[end]) for end in ("source", "target") if end in edge}}
            if isinstance(edge, dict)
            else edge
            for edge in data["edges"]
        ]
    scale = data.get("scale")
    if isinstance(scale, dict) and isinstance(scale.get("between"), list):
        data["scale"] = {**scale, "between": [_text(item) for item in scale["between"]]}
    if isinstance(data.get("supports"), dict):
        data["supports"] = _text_keys(path, "supports", data["supports"], ("photo", "photo"))
    return data


def _text(value: Any) -> Any:
    return str(value) if isinstance(value, int) and not isinstance(value, bool) else value


def _text_keys(
    path: Path, field: str, mapping: Mapping[Any, Any], what: tuple[str, str]
) -> dict[str, Any]:
    """``mapping`` with NFC text keys; InputError for a key that is not text or is given twice
    (``what``: how a key and what it names are called in messages)."""
    result: dict[str, Any] = {}
    for key, value in mapping.items():
        key = _text(key)
        if not isinstance(key, str):
            raise InputError(
                f"{path}: field '{field}': {what[0]} {shown(key)} is not text; quote it."
            )
        if node_id_of(key) in result:
            raise InputError(
                f"{path}: field '{field_path((field, key))}': this {what[1]} is given twice."
            )
        result[node_id_of(key)] = value
    return result


def read_manifest(path: Path) -> dict[str, Any]:
    """Read and check a capture manifest: ``{"nodes": {id: {"images"?, "room"?}}, "edges"?,
    "scale"?, "supports"?}`` with canonical room names, string node ids and ``images`` always a
    list; ``supports`` maps a photo (as written, relative to the manifest) to the supports
    marked in it, ``[{"class", "box": [x0, y0, x1, y1]}]``.

    Checked here: the JSON Schema (``real2sim/schemas/capture-manifest.v1.schema.json``), room
    names, every node listing images or none doing so, edges (no self-loops or repeats; when
    nodes list images, endpoints that are nodes), support classes that are names and boxes
    with x0 < x1, y0 < y1 from 0 up. What needs the photo folder (the photos the supports name,
    their sizes) is checked by :func:`run`. Every failure is an InputError that names the file
    and the field.
    """
    data = _string_node_ids(path, _parse_manifest(path))
    if data is None:
        raise InputError(f"{path}: the manifest is empty; see docs/ingest.md for its format.")
    errors = sorted(
        _manifest_validator().iter_errors(data),
        key=lambda error: (len(error.absolute_path), list(map(str, error.absolute_path))),
    )
    if errors:
        raise _schema_error(path, errors[0])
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
    if "supports" in data:
        manifest["supports"] = _read_supports(path, data["supports"])
    return manifest


def _schema_error(path: Path, error: Any) -> InputError:
    """The one-line error for the first schema error; a support's class or box says what it
    must be."""
    where = f"{path}: field '{field_path(error.absolute_path)}'"
    parts = list(error.absolute_path)
    if len(parts) >= 4 and parts[0] == "supports" and parts[3] == "box":
        return InputError(
            f"{where}: {cut(error.message)}; a box is four numbers [x0, y0, x1, y1], pixels of "
            "the original photo (see docs/ingest.md)."
        )
    if len(parts) >= 4 and parts[0] == "supports" and parts[3] == "class":
        return InputError(
            f"{where}: {shown(error.instance, 60)} is not a support class; name the support "
            "as text of 1 to 100 characters (counter, table, shelf, ...; see docs/ingest.md)."
        )
    return InputError(f"{where}: {cut(error.message)}. See docs/ingest.md for the manifest format.")


def _read_supports(
    path: Path, supports: Mapping[str, Sequence[Mapping[str, Any]]]
) -> dict[str, list[dict[str, Any]]]:
    """The supports marked per photo: classes stripped, boxes as floats, checked to be boxes."""
    result: dict[str, list[dict[str, Any]]] = {}
    for view, marks in supports.items():
        result[view] = []
        for index, mark in enumerate(marks):
            where = f"{path}: field '{field_path(('supports', view, index))}"
            name = mark["class"].strip()
            if not name:
                raise InputError(
                    f"{where}.class': the class is blank; name the support (counter, table, "
                    "shelf, ...)."
                )
            box = [float(value) for value in mark["box"]]
            if not (box[0] < box[2] and box[1] < box[3]) or min(box) < 0:
                raise InputError(
                    f"{where}.box': {shown(mark['box'])} is not a box in the photo; give "
                    "[x0, y0, x1, y1] with 0 <= x0 < x1 and 0 <= y0 < y1, pixels of the original "
                    "photo from its top left corner."
                )
            result[view].append({"class": name, "box": box})
    return result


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
