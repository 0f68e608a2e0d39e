"""Hostile documents: what the reader refuses (deep nesting, huge numbers, NaN, duplicate keys,
an extra key in an index entry) and what ``validate`` checks because ``evaluate`` relies on it
(simple graphs, the graph hash, episode numbers, path steps along edges). Every refusal is one
line naming the file and the field, never a traceback and never the offending value in full."""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from helpers_graphs import lab_graph, scene_graph_document

from real2sim import documents, domify
from real2sim.errors import DocumentError

LONGEST_MESSAGE = 600  # a refusal names the file and the field; it never echoes a huge value


def real2sim(*args: Any, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``python -m real2sim ARGS`` as a user runs it."""
    return subprocess.run(
        [sys.executable, "-m", "real2sim", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
    )


def assert_refused(result: subprocess.CompletedProcess[str], *fragments: str) -> str:
    """Exit status 1, one short 'error: ...' line holding every fragment, no crash."""
    assert result.returncode == 1, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr, result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, result.stderr
    for fragment in fragments:
        assert fragment in errors[0], f"{fragment!r} not in {errors[0]!r}"
    assert len(errors[0]) < LONGEST_MESSAGE, errors[0]
    return errors[0]


def refusal(path: Path, expected: str | None = None) -> str:
    """The message read_document refuses ``path`` with (it must refuse it)."""
    with pytest.raises(DocumentError) as caught:
        documents.read_document(path, expected=expected)
    message = str(caught.value)
    assert message.startswith(f"{path}: "), message
    assert "\n" not in message and len(message) < LONGEST_MESSAGE, message
    return message


@pytest.fixture
def lab_document() -> dict[str, Any]:
    return scene_graph_document(lab_graph())


@pytest.fixture
def lab_text(lab_document: dict[str, Any]) -> str:
    return documents.dumps(lab_document)


@pytest.fixture
def dom_document(lab_document: dict[str, Any]) -> dict[str, Any]:
    config = domify.DomifyConfig(scenario="semi-routine", steps=12, episodes=3, seed=5)
    return domify.run(config, lab_document).document


def write(tmp_path: Path, text: str, name: str = "hostile.json") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --------------------------------------------------------------------------- the reader


def test_deep_nesting_is_refused_not_a_recursion_error(tmp_path: Path) -> None:
    path = write(tmp_path, "[" * 100_000 + "]" * 100_000)
    result = real2sim("validate", path, cwd=tmp_path)
    assert_refused(result, f"{path}: ", "nested more than 64 levels")


def test_deep_nesting_inside_a_document_names_the_field(tmp_path: Path, lab_text: str) -> None:
    deep = "[" * 500 + "]" * 500
    path = write(tmp_path, lab_text.replace('"params": {', f'"params": {{"deep": {deep},', 1))
    message = refusal(path)
    assert "field 'params.deep[0][0]" in message and "nested more than 64 levels" in message


def test_moderate_nesting_is_refused_too(tmp_path: Path, lab_text: str) -> None:
    # Deep enough to break code that walks a document recursively, shallow enough for json.
    deep = "[" * 80 + "]" * 80
    path = write(tmp_path, lab_text.replace('"params": {', f'"params": {{"deep": {deep},', 1))
    assert "field 'params.deep[0]" in refusal(path)


def test_a_5000_digit_integer_is_refused(tmp_path: Path, lab_text: str) -> None:
    path = write(tmp_path, lab_text.replace('"version": 1', '"version": ' + "7" * 5000, 1))
    message = assert_refused(real2sim("validate", path, cwd=tmp_path), "field 'version'")
    assert "5000 digits" in message and "7777777777" not in message


def test_an_integer_too_large_for_a_float_is_refused(tmp_path: Path, lab_text: str) -> None:
    # distance 10**400: the finite check of distances used to overflow converting it
    text = lab_text.replace('"distance": 3.0', '"distance": 1' + "0" * 400, 1)
    path = write(tmp_path, text)
    message = assert_refused(real2sim("validate", path, cwd=tmp_path), "field 'graph.edges[0]")
    assert "401 digits" in message


def test_a_float_that_overflows_is_refused(tmp_path: Path, lab_text: str) -> None:
    path = write(tmp_path, lab_text.replace('"params": {', '"params": {"x": 1e400,', 1))
    assert "field 'params.x': 1e400 is out of range" in refusal(path)


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity"])
def test_nan_and_infinity_are_refused_anywhere(tmp_path: Path, lab_text: str, token: str) -> None:
    path = write(tmp_path, lab_text.replace('"params": {', f'"params": {{"x": [1, {token}],', 1))
    assert f"field 'params.x[1]': must be finite, got {token}" in refusal(path)


def test_a_duplicate_key_is_refused(tmp_path: Path, lab_text: str) -> None:
    text = lab_text.replace('"room": "Office"', '"room": "Office", "room": "Gym"', 1)
    path = write(tmp_path, text)
    message = assert_refused(
        real2sim("validate", path, cwd=tmp_path), "field 'graph.nodes[2].room'"
    )
    assert "appears twice" in message


def test_a_duplicate_top_level_key_is_refused(tmp_path: Path, lab_text: str) -> None:
    path = write(tmp_path, lab_text.replace('"version": 1,', '"version": 1, "version": 1,', 1))
    assert "field 'version': the key appears twice" in refusal(path)


def test_an_unpaired_surrogate_is_refused(tmp_path: Path, lab_text: str) -> None:
    # Valid JSON, but not text: writing it back as UTF-8 (a DOM of this graph) would fail.
    path = write(tmp_path, lab_text.replace('"id": "entrance"', '"id": "entr\\ud800ance"'))
    assert "field 'graph.nodes[0].id'" in refusal(path)
    paired = write(tmp_path, lab_text.replace("thing 1", "thing \\ud83d\\ude00"), "paired.json")
    assert documents.read_document(paired)["graph"]["nodes"][1]["objects"][1] == "thing 😀"


def test_huge_values_are_cut_in_messages(tmp_path: Path, lab_document: dict[str, Any]) -> None:
    huge = "x" * 100_000
    for change in (
        lambda d: d.update(version=huge),
        lambda d: d.update(format=huge),
        lambda d: d["graph"]["nodes"][3].update(room=huge),
        lambda d: d["graph"]["nodes"][1].update(id=huge) or d["graph"]["nodes"][2].update(id=huge),
        lambda d: d["graph"]["edges"][0].update(target=huge),
        lambda d: d["graph"]["nodes"][0].update(position=[huge, 0, 0]),
    ):
        document = copy.deepcopy(lab_document)
        change(document)
        message = refusal(write(tmp_path, json.dumps(document)))  # short: the value is cut
        assert "xxxxxxxxxx" in message and "..." in message
    text = documents.dumps(lab_document).replace('"version": 1,', f'"{huge}": 1, "{huge}": 2,', 1)
    assert "..." in refusal(write(tmp_path, text))


def test_an_extra_key_in_an_index_entry_is_refused(tmp_path: Path, lab_document: dict) -> None:
    workspace = tmp_path / "ws" / ".real2sim"
    revision = documents.write_document(
        lab_document, workspace / "revisions" / "r0001-ingest.scene-graph.json"
    )
    entry = {
        "id": "r0001-ingest",
        "stage": "ingest",
        "file": "revisions/r0001-ingest.scene-graph.json",
        "parent": None,
        "key": "0" * 64,
        "sha256": documents.sha256_file(revision),
        "colour": "blue",
    }
    index = documents.new_document("workspace", params={}, photos=None, revisions=[], doms=[])
    index["revisions"].append(entry)
    (workspace / "workspace.json").write_text(documents.dumps(index), encoding="utf-8")
    for command in ("log", "info"):
        result = real2sim(command, "--workspace", tmp_path / "ws", cwd=tmp_path)
        assert_refused(result, "workspace.json: field 'revisions[0]'", "'colour'")


def test_a_name_too_long_for_the_system_is_refused(tmp_path: Path) -> None:
    message = refusal(tmp_path / ("n" * 300 + ".json"))
    assert "cannot be read" in message


# --------------------------------------------------------------------------- graphs


def test_a_multi_edge_is_refused_by_validate_and_info(tmp_path: Path, lab_document: dict) -> None:
    document = copy.deepcopy(lab_document)
    document["graph"]["edges"].append(dict(document["graph"]["edges"][4]))
    path = write(tmp_path, documents.dumps(document))
    for command in ("validate", "info"):
        assert_refused(
            real2sim(command, path, cwd=tmp_path),
            "field 'graph.edges[12]': a second edge between 'desk_1' and 'desk_2'",
        )


def test_an_edge_back_the_other_way_is_a_multi_edge(tmp_path: Path, lab_document: dict) -> None:
    document = copy.deepcopy(lab_document)
    first = document["graph"]["edges"][0]
    document["graph"]["edges"].append(
        {"source": first["target"], "target": first["source"], "distance": 1.0}
    )
    assert "a second edge between" in refusal(write(tmp_path, documents.dumps(document)))


# --------------------------------------------------------------------------- DOMs


def _mutated_dom(dom: dict[str, Any], change: Any) -> dict[str, Any]:
    document = copy.deepcopy(dom)
    change(document)
    return document


def _teleport(document: dict[str, Any]) -> None:
    # entrance and bathroom are far apart in the lab: no edge between them
    path = document["episodes"][1]["paths"]["mug"]
    path[:] = ["entrance"] * 5 + ["bathroom"] * (len(path) - 5)


def _move_a_static_object(document: dict[str, Any]) -> None:
    document["objects"][0]["scenario"] = "static"


def _change_a_routine_path(document: dict[str, Any]) -> None:
    # a routine object follows the same path in every episode; here the third one stays put
    document["objects"][0]["scenario"] = "routine"
    name = document["objects"][0]["name"]
    first = document["episodes"][0]["paths"][name]
    document["episodes"][1]["paths"][name] = list(first)
    document["episodes"][2]["paths"][name] = [first[0]] * len(first)


DOM_PROBLEMS = {
    "graph-hash": (
        lambda d: d["graph"]["edges"][0].update(distance=4.0),
        "field 'graph_sha256': does not match the graph",
    ),
    "duplicate-episode": (
        lambda d: d["episodes"][2].update(episode=2),
        "field 'episodes[2].episode': is 2, expected 3",
    ),
    "episodes-out-of-order": (
        lambda d: d["episodes"].reverse(),
        "field 'episodes[0].episode': is 3, expected 1",
    ),
    "teleport": (_teleport, "field 'episodes[1].paths.mug[5]'"),
    "episode-seed": (
        lambda d: d["episodes"][1].update(seed=99),
        "field 'episodes[1].seed': is 99, expected 7",
    ),
    "duplicate-object": (
        lambda d: d["objects"].append(dict(d["objects"][0])),
        "field 'objects[",
    ),
    "object-node-not-in-graph": (
        lambda d: d["objects"][0].update(nodes=["attic"]),
        "field 'objects[0].nodes[0]': 'attic' is not a node of the graph",
    ),
    "static-object-moves": (_move_a_static_object, "a static object never moves"),
    "routine-paths-differ": (
        _change_a_routine_path,
        "same path in every episode",
    ),
}


@pytest.mark.parametrize("problem", sorted(DOM_PROBLEMS))
def test_validate_refuses_what_evaluate_relies_on(
    tmp_path: Path, dom_document: dict[str, Any], problem: str
) -> None:
    change, fragment = DOM_PROBLEMS[problem]
    path = write(tmp_path, documents.dumps(_mutated_dom(dom_document, change)), "bad.dom.json")
    assert fragment in refusal(path, expected="dom")


def test_a_teleporting_dom_is_refused_by_the_cli(tmp_path: Path, dom_document: dict) -> None:
    path = write(tmp_path, documents.dumps(_mutated_dom(dom_document, _teleport)), "t.dom.json")
    assert_refused(
        real2sim("validate", path, cwd=tmp_path),
        "field 'episodes[1].paths.mug[5]'",
        "not a neighbour",
    )


def test_check_dom_is_what_evaluate_can_call(dom_document: dict[str, Any]) -> None:
    documents.check_dom(dom_document)
    with pytest.raises(DocumentError, match=r"^scored\.dom: field 'episodes\[1\]\.paths\.mug"):
        documents.check_dom(_mutated_dom(dom_document, _teleport), source="scored.dom")
    with pytest.raises(DocumentError, match="expected real2sim/dom"):
        documents.check_dom(scene_graph_document(lab_graph()))


def test_every_domify_scenario_passes_the_checks(lab_document: dict[str, Any]) -> None:
    for scenario in ("static", "random", "semi-routine", "routine", "semi-routine,mug=routine"):
        default, per_object = domify.parse_scenario_spec(scenario)
        config = domify.DomifyConfig(
            scenario=default, object_scenarios=per_object, steps=20, episodes=4, seed=2
        )
        documents.check_dom(domify.run(config, lab_document).document)


@pytest.mark.parametrize("kind", ["device", "pipe"])
def test_a_device_or_a_pipe_is_refused_not_read_forever(tmp_path: Path, kind: str) -> None:
    if kind == "device":
        path = Path("/dev/zero")
        if not path.exists():
            pytest.skip("needs /dev/zero")
    else:
        path = tmp_path / "pipe.json"
        os.mkfifo(path)  # opening it to read would wait for a writer forever
    assert "not a regular file" in refusal(path)
