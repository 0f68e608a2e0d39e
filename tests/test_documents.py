"""The document formats: lossless round trips, atomic writes, and a message naming the file and
the field for every way a document can be wrong."""

from __future__ import annotations

import copy
import json
import os
import stat
from pathlib import Path
from typing import Any

import networkx as nx
import pytest
from helpers_graphs import lab_graph, scene_graph_document, write_scene_graph

from real2sim import documents, domify, export
from real2sim.errors import DocumentError


@pytest.fixture
def lab_document() -> dict[str, Any]:
    return scene_graph_document(lab_graph())


@pytest.fixture
def dom_document(lab_document: dict[str, Any]) -> dict[str, Any]:
    config = domify.DomifyConfig(scenario="semi-routine", steps=8, episodes=3, seed=5)
    return domify.run(config, lab_document).document


def _graph_with_awkward_ids() -> nx.Graph:
    # ids that JSON or a careless reader would turn into numbers or merge
    graph = nx.Graph(name="awkward", distance_unit="m", note="ünïcode ✓")
    graph.add_node("007", room="Kitchen", position=[0.1, -2.5, 1e-9], objects=["cup"])
    graph.add_node("7", room=None, region={"index": 3, "code": "h"})
    graph.add_node("1.0", room="Gym", objects=[])
    graph.add_node("node with spaces", room="Lounge")
    graph.add_edge("007", "7", distance=0.1 + 0.2)
    graph.add_edge("7", "1.0", distance=3.0)
    graph.add_edge("1.0", "node with spaces", distance=12345.678901234)
    return graph


# --------------------------------------------------------------------------- round trips


def test_scene_graph_round_trip_is_lossless(tmp_path: Path) -> None:
    graph = _graph_with_awkward_ids()
    document = scene_graph_document(graph)
    path = documents.write_document(document, tmp_path / "g.json")
    back = documents.read_document(path, expected="scene-graph")
    assert back == document
    restored = documents.graph_of(back)
    assert nx.utils.graphs_equal(restored, graph)
    assert list(restored) == ["007", "7", "1.0", "node with spaces"]
    assert all(isinstance(node, str) for node in restored)
    assert restored.nodes["007"] == {
        "room": "Kitchen",
        "position": [0.1, -2.5, 1e-9],
        "objects": ["cup"],
    }
    assert restored.nodes["7"]["region"] == {"index": 3, "code": "h"}
    assert restored.edges["007", "7"]["distance"] == 0.1 + 0.2
    assert restored.graph["note"] == "ünïcode ✓"


def test_dom_round_trip_is_lossless(tmp_path: Path, dom_document: dict[str, Any]) -> None:
    path = documents.write_document(dom_document, tmp_path / "lab.dom.json")
    back = documents.read_document(path, expected="dom")
    assert back == dom_document
    assert nx.utils.graphs_equal(documents.graph_of(back), lab_graph())
    assert back["graph_sha256"] == documents.sha256_json(back["graph"])


def test_dom_timeline_round_trip_is_lossless(tmp_path: Path, dom_document: dict[str, Any]) -> None:
    dom_path = documents.write_document(dom_document, tmp_path / "lab.dom.json")
    timeline = export.paper_timeline(dom_document, documents.file_input(dom_path, "dom"))
    path = documents.write_document(timeline, tmp_path / "lab.timeline.json")
    back = documents.read_document(path, expected="dom-timeline")
    assert back == timeline
    assert back["inputs"][0]["sha256"] == documents.sha256_file(dom_path)


def test_graph_data_round_trip_uses_the_edges_key() -> None:
    graph = _graph_with_awkward_ids()
    data = documents.graph_to_data(graph)
    assert "edges" in data and "links" not in data
    assert all(next(iter(node)) == "id" for node in data["nodes"])
    assert nx.utils.graphs_equal(documents.graph_from_data(data), graph)
    assert nx.utils.graphs_equal(nx.node_link_graph(data, edges="edges"), graph)


def test_written_text_is_dumps_and_deterministic(tmp_path: Path, dom_document: dict) -> None:
    first = documents.write_document(dom_document, tmp_path / "a.json")
    second = documents.write_document(copy.deepcopy(dom_document), tmp_path / "b.json")
    assert first.read_bytes() == second.read_bytes()
    assert first.read_text(encoding="utf-8") == documents.dumps(dom_document)
    assert json.loads(first.read_text(encoding="utf-8")) == dom_document


def test_header_comes_first(tmp_path: Path, lab_document: dict[str, Any]) -> None:
    path = documents.write_document(lab_document, tmp_path / "g.json")
    keys = list(json.loads(path.read_text(encoding="utf-8")))
    assert keys[:5] == ["format", "version", "producer", "params", "inputs"]
    assert lab_document["format"] == "real2sim/scene-graph"
    assert lab_document["version"] == documents.CURRENT_VERSIONS["scene-graph"]
    assert lab_document["producer"]["name"] == "real2sim"


def test_sha256_json_ignores_key_order_and_whitespace() -> None:
    assert documents.sha256_json({"a": 1, "b": [1, 2]}) == documents.sha256_json(
        json.loads('{ "b": [1,2],\n "a": 1 }')
    )
    assert documents.sha256_json({"a": 1}) != documents.sha256_json({"a": 2})


def test_file_input_records_path_and_sha256(tmp_path: Path) -> None:
    path = tmp_path / "x.txt"
    path.write_bytes(b"abc")
    entry = documents.file_input(path, "habits")
    assert entry == {
        "path": str(path),
        "sha256": "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad",
        "kind": "habits",
    }


# --------------------------------------------------------------------------- atomic writes


def test_invalid_document_is_not_written_and_old_file_survives(
    tmp_path: Path, lab_document: dict[str, Any]
) -> None:
    path = tmp_path / "g.json"
    path.write_text("previous", encoding="utf-8")
    bad = copy.deepcopy(lab_document)
    bad["graph"]["edges"][0]["distance"] = -1.0
    with pytest.raises(DocumentError, match=r"g\.json: field 'graph\.edges\[0\]\.distance'"):
        documents.write_document(bad, path)
    assert path.read_text(encoding="utf-8") == "previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.json"]


def test_interrupted_write_leaves_previous_file_and_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "out.json"
    path.write_text("previous", encoding="utf-8")
    with pytest.raises(KeyboardInterrupt), documents.atomic_writer(path) as handle:
        handle.write("half a docu")
        raise KeyboardInterrupt
    assert path.read_text(encoding="utf-8") == "previous"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_write_creates_missing_parent_directories(tmp_path: Path, lab_document: dict) -> None:
    path = documents.write_document(lab_document, tmp_path / "a" / "b" / "g.json")
    assert documents.read_document(path) == lab_document


def test_written_files_get_the_usual_permissions(tmp_path: Path, lab_document: dict) -> None:
    # A DOM is meant to be shared: the file should be as readable as any file the user
    # creates (0o666 minus the umask), not private to the user like a mkstemp temporary.
    umask = os.umask(0)
    os.umask(umask)
    path = documents.write_document(lab_document, tmp_path / "g.json")
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


# --------------------------------------------------------------------------- bad documents


def _mutated(document: dict[str, Any], change: Any) -> dict[str, Any]:
    document = copy.deepcopy(document)
    change(document)
    return document


SCENE_GRAPH_PROBLEMS = {
    "newer-version": (
        lambda d: d.update(version=99),
        "field 'version' is 99, newer than this real2sim understands",
    ),
    "version-not-int": (lambda d: d.update(version="1"), "field 'version' must be a positive"),
    "version-zero": (lambda d: d.update(version=0), "field 'version' must be a positive"),
    "wrong-format": (lambda d: d.update(format="networkx/graph"), "field 'format' is 'networkx"),
    "unknown-kind": (lambda d: d.update(format="real2sim/teapot"), "unknown kind"),
    "missing-format": (lambda d: d.pop("format"), "field 'format' is missing"),
    "missing-producer": (lambda d: d.pop("producer"), "'producer' is a required property"),
    "missing-graph": (lambda d: d.pop("graph"), "'graph' is a required property"),
    "node-without-room": (
        lambda d: d["graph"]["nodes"][2].pop("room"),
        "field 'graph.nodes[2]': 'room' is a required property",
    ),
    "room-not-a-room": (
        lambda d: d["graph"]["nodes"][2].update(room="Attic"),
        "field 'graph.nodes[2].room': 'Attic' is not one of",
    ),
    "lower-case-room": (
        lambda d: d["graph"]["nodes"][2].update(room="office"),
        "field 'graph.nodes[2].room'",
    ),
    "integer-node-id": (
        lambda d: d["graph"]["nodes"][0].update(id=5),
        "field 'graph.nodes[0].id': 5 is not of type 'string'",
    ),
    "duplicate-node-id": (
        lambda d: d["graph"]["nodes"][1].update(id="entrance"),
        "field 'graph.nodes[1].id': duplicate id 'entrance'",
    ),
    "edge-target-not-a-node": (
        lambda d: d["graph"]["edges"][3].update(target="attic"),
        "field 'graph.edges[3].target': 'attic' is not a node",
    ),
    "edge-to-itself": (
        lambda d: d["graph"]["edges"][0].update(target="entrance"),
        "field 'graph.edges[0]': an edge from 'entrance' to itself",
    ),
    "negative-distance": (
        lambda d: d["graph"]["edges"][1].update(distance=-2.5),
        "field 'graph.edges[1].distance': -2.5 is less than the minimum of 0",
    ),
    "infinite-distance": (
        lambda d: d["graph"]["edges"][1].update(distance=float("inf")),
        "field 'graph.edges[1].distance': must be finite",
    ),
    "missing-distance": (
        lambda d: d["graph"]["edges"][1].pop("distance"),
        "field 'graph.edges[1]': 'distance' is a required property",
    ),
    "nan-position": (
        lambda d: d["graph"]["nodes"][4].update(position=[float("nan"), 0.0, 0.0]),
        "field 'graph.nodes[4].position[0]': must be finite, got NaN",
    ),
    "two-coordinates": (
        lambda d: d["graph"]["nodes"][4].update(position=[0.0, 0.0]),
        "field 'graph.nodes[4].position'",
    ),
    "no-nodes": (lambda d: d["graph"].update(nodes=[], edges=[]), "field 'graph.nodes'"),
    "directed": (lambda d: d["graph"].update(directed=True), "field 'graph.directed'"),
    "bad-input-hash": (
        lambda d: d["inputs"].append({"path": "x", "sha256": "abc"}),
        "field 'inputs[0].sha256'",
    ),
}


@pytest.mark.parametrize("problem", sorted(SCENE_GRAPH_PROBLEMS))
def test_bad_scene_graph_is_refused_naming_file_and_field(
    tmp_path: Path, lab_document: dict[str, Any], problem: str
) -> None:
    change, message = SCENE_GRAPH_PROBLEMS[problem]
    path = tmp_path / "bad.json"
    # json.dumps writes NaN/Infinity, which json.load reads back: the reader must refuse them
    path.write_text(json.dumps(_mutated(lab_document, change)), encoding="utf-8")
    with pytest.raises(DocumentError) as caught:
        documents.read_document(path)
    assert str(caught.value).startswith(f"{path}: ")
    assert message in str(caught.value)


DOM_PROBLEMS = {
    "path-too-short": (
        lambda d: d["episodes"][1]["paths"]["mug"].pop(),
        "field 'episodes[1].paths.mug': must be a list of 8 node ids",
    ),
    "path-unknown-node": (
        lambda d: d["episodes"][0]["paths"]["phone"].__setitem__(3, "attic"),
        "field 'episodes[0].paths.phone': 'attic' is not a node of the graph",
    ),
    "path-number": (
        lambda d: d["episodes"][0]["paths"]["phone"].__setitem__(3, 7),
        "field 'episodes[0].paths.phone'",
    ),
    "path-holds-a-list": (
        lambda d: d["episodes"][0]["paths"]["phone"].__setitem__(3, ["sofa"]),
        "field 'episodes[0].paths.phone'",
    ),
    "path-not-a-list": (
        lambda d: d["episodes"][2]["paths"].update(mug="sofa"),
        "field 'episodes[2].paths.mug'",
    ),
    "object-missing-from-paths": (
        lambda d: d["episodes"][0]["paths"].pop("mug"),
        "field 'episodes[0].paths': objects",
    ),
    "episode-count": (
        lambda d: d.update(num_episodes=4),
        "field 'episodes': 3 episodes, but 'num_episodes' says 4",
    ),
    "steps-zero": (lambda d: d.update(steps=0), "field 'steps'"),
    "bad-scenario": (
        lambda d: d["objects"][0].update(scenario="sometimes"),
        "field 'objects[0].scenario'",
    ),
    "missing-graph-hash": (lambda d: d.pop("graph_sha256"), "'graph_sha256' is a required"),
}


@pytest.mark.parametrize("problem", sorted(DOM_PROBLEMS))
def test_bad_dom_is_refused_naming_file_and_field(
    tmp_path: Path, dom_document: dict[str, Any], problem: str
) -> None:
    change, message = DOM_PROBLEMS[problem]
    path = tmp_path / "bad.dom.json"
    path.write_text(json.dumps(_mutated(dom_document, change)), encoding="utf-8")
    with pytest.raises(DocumentError) as caught:
        documents.read_document(path)
    assert str(caught.value).startswith(f"{path}: ")
    assert message in str(caught.value)


FILE_PROBLEMS = {
    "empty": (b"", "not valid JSON (line 1, column 1"),
    "not-json": (b"format: real2sim/dom\n", "not valid JSON"),
    "truncated": (b'{"format": "real2sim/scene-graph", "version": 1, "graph": {"no', "truncated"),
    "binary": (b"\x89PNG\r\n\x1a\n\xff\xfe\x00", "not a text file"),
    "a-list": (b"[1, 2, 3]", "expected a JSON object with a 'format' field, found list"),
    "a-string": (b'"real2sim/dom"', "found str"),
}


@pytest.mark.parametrize("problem", sorted(FILE_PROBLEMS))
def test_unreadable_file_is_refused_naming_it(tmp_path: Path, problem: str) -> None:
    content, message = FILE_PROBLEMS[problem]
    path = tmp_path / "doc.json"
    path.write_bytes(content)
    with pytest.raises(DocumentError) as caught:
        documents.read_document(path)
    assert str(caught.value).startswith(f"{path}: ")
    assert message in str(caught.value)


def test_missing_file_and_directory_are_refused(tmp_path: Path) -> None:
    with pytest.raises(DocumentError, match=r"nothere\.json: no such file"):
        documents.read_document(tmp_path / "nothere.json")
    with pytest.raises(DocumentError, match="is a directory, expected a JSON document"):
        documents.read_document(tmp_path)


def test_expected_kind_is_enforced(tmp_path: Path, lab_document: dict[str, Any]) -> None:
    path = write_scene_graph(lab_graph(), tmp_path / "g.json")
    assert documents.read_document(path, expected=("scene-graph", "dom")) == lab_document
    with pytest.raises(DocumentError) as caught:
        documents.read_document(path, expected="dom")
    assert str(caught.value) == (
        f"{path}: field 'format' is 'real2sim/scene-graph', expected real2sim/dom."
    )


def test_load_document_names_its_source(lab_document: dict[str, Any]) -> None:
    bad = _mutated(lab_document, lambda d: d["graph"]["nodes"][0].pop("room"))
    with pytest.raises(DocumentError, match=r"^upload\.json: field 'graph\.nodes\[0\]'"):
        documents.load_document(bad, source="upload.json")
    with pytest.raises(DocumentError, match=r"^upload\.json: field 'graph\.nodes\[0\]'"):
        documents.validate_document(bad, source="upload.json")


def test_every_current_kind_has_a_schema() -> None:
    for kind in documents.CURRENT_VERSIONS:
        schema = documents.schema_for(kind)
        assert schema["$id"].endswith(f"{kind}.v{documents.CURRENT_VERSIONS[kind]}")


def test_schema_room_vocabulary_is_the_paper_rooms() -> None:
    common = json.loads(
        (Path(documents.__file__).parent / "schemas" / "common.v1.schema.json").read_text()
    )
    assert common["$defs"]["room"]["enum"] == [*documents.room_names(), None]


def test_written_nan_is_refused_before_it_reaches_a_file(
    tmp_path: Path, lab_document: dict[str, Any]
) -> None:
    bad = _mutated(lab_document, lambda d: d["graph"]["nodes"][4].update(position=[0, 10**400, 0]))
    with pytest.raises(
        DocumentError, match=r"'graph\.nodes\[4\]\.position': values must be finite"
    ):
        documents.write_document(bad, tmp_path / "g.json")


# --------------------------------------------------------------------------- caches as documents


def test_caches_and_stored_state_are_document_kinds() -> None:
    for kind in ("tag-cache", "poses-state", "policy"):
        assert documents.CURRENT_VERSIONS[kind] == 1
        assert documents.schema_for(kind)["$id"] == f"urn:real2sim:schemas:{kind}.v1"


def test_a_policy_document_holds_whatever_evaluate_stores(tmp_path: Path) -> None:
    policy = documents.new_document(
        "policy", params={"agent": "ppo", "steps": 100}, weights="p.safetensors", net=[64, 64]
    )
    path = documents.write_document(policy, tmp_path / "p.policy.json")
    assert documents.read_document(path, expected="policy") == policy
    del policy["inputs"]
    with pytest.raises(DocumentError, match="'inputs' is a required property"):
        documents.validate_document(policy)


def _tag_image(tmp_path: Path) -> Any:
    from real2sim.tag.images import _Image

    working_copy = tmp_path / "images" / "ab" / ("ab" * 32 + "-64x48.jpg")
    working_copy.parent.mkdir(parents=True)
    working_copy.write_bytes(b"not really a jpeg, but it has a size")
    return _Image(
        node="desk",
        path="desk/1.jpg",
        sha256="ab" * 32,
        working_copy=f"ab/{working_copy.name}",
        file=working_copy,
        width=640,
        height=480,
        scale=0.1,
    )


def test_a_tag_cache_entry_is_a_document_and_an_old_entry_is_a_miss(tmp_path: Path) -> None:
    from real2sim.tag import cache

    image = _tag_image(tmp_path)
    key = cache._cache_key(image, {"model": "m.tflite", "model_sha256": "cd" * 32, "conf": 0.25})
    found = {
        "working_size": [64, 48],
        "detections": [{"class": "cup", "confidence": 0.5, "box": [1.0, 2.0, 30.5, 40.0]}],
    }
    cache_dir = tmp_path / "cache"
    cache._write_cache(cache_dir, key, image, found)
    path = cache._cache_path(cache_dir, key)
    entry = documents.read_document(path, expected="tag-cache")
    assert cache._read_cache(cache_dir, key) == entry
    assert (entry["key"], entry["image"], entry["working_size"]) == (key, image.sha256, [64, 48])
    assert entry["detections"] == found["detections"]
    assert entry["inputs"] == [{"path": "desk/1.jpg", "sha256": image.sha256, "kind": "photo"}]
    # the private format of before: a miss (tag again), never an error
    old = {
        "format": "real2sim/tag-cache",
        "version": 1,
        "key": key,
        "image": image.sha256,
        "working_copy": image.working_copy,
        **found,
    }
    path.write_text(json.dumps(old, sort_keys=True), encoding="utf-8")
    assert cache._read_cache(cache_dir, key) is None
    path.write_text('{"format": "real2sim/tag-cache", "vers', encoding="utf-8")
    assert cache._read_cache(cache_dir, key) is None
    assert cache._read_cache(cache_dir, "0" * 64) is None


def test_a_poses_state_is_a_document_and_an_old_state_is_a_miss(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from real2sim.poses import state
    from real2sim.poses.cameras import _Photo
    from real2sim.poses.colmap import STATE_NAME, model_folder

    key = "ef" * 32
    (tmp_path / model_folder(key)).mkdir()
    (tmp_path / model_folder(key) / "images.bin").write_bytes(b"a model")
    photo = _Photo("desk/1.jpg", "desk", {"sha256": "ab" * 32}, "0001.jpg", "g1")
    models = [{"index": 0, "images": 12, "points": 900, "nodes": ["desk"], "kept": True}]
    made = state._new_state(SimpleNamespace(photos=[photo]), key, models, {"0001.jpg": 512})
    state._write_state(tmp_path, made)
    assert documents.read_document(tmp_path / STATE_NAME, expected="poses-state") == made
    assert state._load_state(tmp_path, key) == made
    assert state._load_state(tmp_path, "0" * 64) is None
    old = {"format": "real2sim/poses-state", "key": key, "models": models, "features": {}}
    (tmp_path / STATE_NAME).write_text(json.dumps(old, indent=1, sort_keys=True) + "\n")
    assert state._load_state(tmp_path, key) is None
