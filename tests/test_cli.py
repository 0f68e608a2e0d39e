"""The command line: help and version, import-mp3d -> domify -> export -> validate on a real
small scan, byte-identical reruns, and exit status 1 with its message for every bad input."""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import networkx as nx
import pytest
from helpers_graphs import assert_cli_error, build_graph, lab_graph, write_scene_graph
from typer.testing import CliRunner

from real2sim import __version__, documents, mp3d
from real2sim.cli import app

SCAN = "8194nk5LbLH"  # 20 nodes, 32 edges: Lounge, Kitchen and Gym viewpoints
FAST = ["-T", "6", "-E", "2"]


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


@pytest.fixture(scope="module")
def scan_graph(mp3d_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small scan with its region rooms and object lists, as a scene-graph file."""
    (scan,) = mp3d.run(
        mp3d.ImportConfig(
            connectivity=(mp3d_dir / "connectivity" / f"{SCAN}.json",),
            regions=(mp3d_dir / "regions",),
            objects=(mp3d_dir / "objects",),
        )
    )
    return documents.write_document(scan.document, tmp_path_factory.mktemp("scan") / "g.json")


@pytest.fixture
def lab_file(tmp_path: Path) -> Path:
    return write_scene_graph(lab_graph(), tmp_path / "lab.json")


def invoke(runner: CliRunner, *args: Any) -> Any:
    return runner.invoke(app, [str(arg) for arg in args])


def assert_ok(result: Any) -> None:
    assert result.exception is None or (
        isinstance(result.exception, SystemExit) and result.exit_code == 0
    ), result.output
    assert result.exit_code == 0, result.output
    assert "error:" not in result.output, result.output


# --------------------------------------------------------------------------- help, version


def test_help_lists_the_commands(runner: CliRunner) -> None:
    result = invoke(runner, "--help")
    assert_ok(result)
    for command in ("domify", "import-mp3d", "export", "validate"):
        assert command in result.stdout
    assert "Dynamic Object Map" in result.stdout


def test_version(runner: CliRunner) -> None:
    result = invoke(runner, "--version")
    assert_ok(result)
    assert result.stdout == f"real2sim {__version__}\n"


def test_domify_help(runner: CliRunner) -> None:
    result = invoke(runner, "domify", "--help")
    assert_ok(result)
    for option in ("--scenario", "--habits", "--steps", "--episodes", "--seed", "--output"):
        assert option in result.stdout
    assert "mug=routine" in result.stdout


# --------------------------------------------------------------------------- import-mp3d


def test_import_mp3d_folder_gives_the_paper_counts(
    runner: CliRunner, mp3d_dir: Path, tmp_path: Path
) -> None:
    result = invoke(runner, "import-mp3d", mp3d_dir, "-o", tmp_path / "graphs", "--json")
    assert_ok(result)
    summary = json.loads(result.stdout)  # stdout holds only the JSON
    table = json.loads((mp3d_dir / "paper_table.json").read_text())
    assert {row["scan"]: (row["nodes"], row["edges"]) for row in summary["scans"]} == {
        scan: (counts["nodes"], counts["edges"]) for scan, counts in table.items()
    }
    for row in summary["scans"]:
        document = documents.read_document(row["file"], expected="scene-graph")
        assert Path(row["file"]) == tmp_path / "graphs" / f"{row['scan']}.scene-graph.json"
        assert len(document["graph"]["nodes"]) == row["nodes"]


def test_import_one_scan_to_a_file_with_a_room_map(
    runner: CliRunner, mp3d_dir: Path, tmp_path: Path
) -> None:
    target = tmp_path / "small.json"
    result = invoke(
        runner,
        "import-mp3d",
        mp3d_dir / "connectivity" / f"{SCAN}.json",
        "--regions",
        mp3d_dir / "regions",
        "--objects",
        mp3d_dir / "objects",
        "--room-map",
        "h=Office,s=none",
        "-o",
        target,
    )
    assert_ok(result)
    graph = documents.graph_of(documents.read_document(target))
    assert graph.number_of_nodes() == 20 and graph.number_of_edges() == 32
    for _, attributes in graph.nodes(data=True):
        if attributes["region"]["code"] == "h":
            assert attributes["room"] == "Office"
        if attributes["region"]["code"] == "n":
            assert attributes["room"] == "Lounge"
    assert "window frame" in graph.nodes["2393bffb53fe4205bcc67796c6fb76e3"]["objects"]


def test_import_bad_room_map_and_missing_input(
    runner: CliRunner, mp3d_dir: Path, tmp_path: Path
) -> None:
    target = tmp_path / "small.json"
    result = invoke(runner, "import-mp3d", mp3d_dir, "--room-map", "h=Attic", "-o", target)
    assert_cli_error(result, "--room-map: 'Attic' is not a room")
    result = invoke(runner, "import-mp3d", tmp_path / "none.json", "-o", target)
    assert_cli_error(result, "none.json: no such file or directory")
    assert not target.exists()


def test_import_scan_without_included_viewpoints(runner: CliRunner, tmp_path: Path) -> None:
    source = tmp_path / "empty_connectivity.json"
    pose = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    source.write_text(
        json.dumps([{"image_id": "a", "pose": pose, "included": False, "unobstructed": [False]}]),
        encoding="utf-8",
    )
    result = invoke(runner, "import-mp3d", source, "-o", tmp_path / "out")
    assert_cli_error(result, "empty_connectivity.json")
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- domify


def test_domify_writes_a_valid_dom(runner: CliRunner, scan_graph: Path, tmp_path: Path) -> None:
    target = tmp_path / "small.dom.json"
    result = invoke(runner, "domify", scan_graph, *FAST, "--seed", "4", "-o", target, "--json")
    assert_ok(result)
    summary = json.loads(result.stdout)
    document = documents.read_document(target, expected="dom")
    assert summary["output"] == str(target)
    assert summary["objects"] == [entry["name"] for entry in document["objects"]]
    assert (document["steps"], document["num_episodes"], document["seed"]) == (6, 2, 4)
    assert document["inputs"] == [documents.file_input(scan_graph, "scene-graph")]
    # 8194nk5LbLH has no Bedroom, Office, Garage or Bathroom: four defaults cannot be placed
    assert {e["name"] for e in document["skipped_objects"]} == {
        "notebook",
        "toothbrush",
        "screwdriver",
        "flashlight",
    }
    assert "warning: skipped 4 of the default objects" in result.stderr
    graph = documents.graph_of(document)
    assert nx.utils.graphs_equal(graph, documents.graph_of(documents.read_document(scan_graph)))


def test_domify_default_output_name(
    runner: CliRunner, scan_graph: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    result = invoke(runner, "domify", scan_graph, *FAST, "--scenario", "routine")
    assert_ok(result)
    assert (tmp_path / f"{SCAN}.routine.dom.json").is_file()


def test_same_seed_gives_byte_identical_files_across_processes(
    scan_graph: Path, tmp_path: Path
) -> None:
    # Separate processes with different hash seeds: no set or dict order may leak into a DOM.
    outputs = []
    for run, hash_seed in enumerate(("1", "2")):
        target = tmp_path / f"run{run}.json"
        environment = {**os.environ, "PYTHONHASHSEED": hash_seed}
        completed = subprocess.run(
            [
                sys.executable,
                "-m",
                "real2sim.cli",
                "-q",
                "domify",
                str(scan_graph),
                *FAST,
                "--seed",
                "11",
                "-o",
                str(target),
            ],
            capture_output=True,
            text=True,
            env=environment,
            timeout=120,
            check=False,
        )
        assert completed.returncode == 0, completed.stderr
        assert completed.stderr == ""  # -q: nothing but errors
        outputs.append(target.read_bytes())
    assert outputs[0] == outputs[1]


def test_same_seed_same_bytes_different_seed_different(
    runner: CliRunner, scan_graph: Path, tmp_path: Path
) -> None:
    files = {}
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        files[name] = tmp_path / f"{name}.json"
        assert_ok(invoke(runner, "domify", scan_graph, *FAST, "--seed", seed, "-o", files[name]))
    assert files["a"].read_bytes() == files["b"].read_bytes()
    assert files["a"].read_bytes() != files["c"].read_bytes()
    first = documents.read_document(files["a"])
    other = documents.read_document(files["c"])
    assert first["episodes"][0]["paths"] != other["episodes"][0]["paths"]


def test_per_object_scenarios(runner: CliRunner, scan_graph: Path, tmp_path: Path) -> None:
    target = tmp_path / "mixed.json"
    result = invoke(
        runner,
        "domify",
        scan_graph,
        "-T",
        "12",
        "-E",
        "3",
        "--scenario",
        "mug=routine,phone=random",
        "-o",
        target,
    )
    assert_ok(result)
    document = documents.read_document(target)
    assert [(e["name"], e["scenario"]) for e in document["objects"]] == [
        ("mug", "routine"),
        ("phone", "random"),
    ]
    mugs = [episode["paths"]["mug"] for episode in document["episodes"]]
    assert mugs[0] == mugs[1] == mugs[2]

    result = invoke(
        runner, "domify", scan_graph, *FAST, "--scenario", "random,mug=routine", "-o", target
    )
    assert_ok(result)
    document = documents.read_document(target)
    scenarios = {e["name"]: e["scenario"] for e in document["objects"]}
    assert len(scenarios) == 21 and scenarios.pop("mug") == "routine"
    assert set(scenarios.values()) == {"random"}


def test_one_object_overridden_still_skips_default_objects_without_rooms(
    runner: CliRunner, scan_graph: Path, tmp_path: Path
) -> None:
    # Naming one object's scenario must not turn the default set's unplaceable objects
    # (notebook, toothbrush, ... : no Bedroom here) into errors.
    target = tmp_path / "mixed.json"
    result = invoke(
        runner, "domify", scan_graph, *FAST, "--scenario", "semi-routine,mug=routine", "-o", target
    )
    assert_ok(result)
    assert "warning: skipped 4 of the default objects" in result.stderr
    document = documents.read_document(target)
    assert {e["name"]: e["scenario"] for e in document["objects"]}["mug"] == "routine"


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_habits_file(runner: CliRunner, lab_file: Path, tmp_path: Path, suffix: str) -> None:
    habits = {"black remote": ["sofa", "desk_1"], "mug": {"rooms": ["Kitchen"]}}
    path = tmp_path / f"habits{suffix}"
    if suffix == ".json":
        path.write_text(json.dumps(habits), encoding="utf-8")
    else:
        path.write_text("black remote: [sofa, desk_1]\nmug:\n  rooms: [Kitchen]\n", "utf-8")
    target = tmp_path / "lab.dom.json"
    result = invoke(
        runner, "domify", lab_file, "--habits", path, "-T", "20", "-E", "2", "-o", target
    )
    assert_ok(result)
    document = documents.read_document(target)
    assert [e["name"] for e in document["objects"]] == ["black-remote", "mug"]
    assert document["inputs"][1] == documents.file_input(path, "habits")
    for episode in document["episodes"]:
        assert set(episode["paths"]["mug"]) == {"kitchenette"}  # the only Kitchen node
        remote = episode["paths"]["black-remote"]
        assert remote[0] in ("sofa", "desk_1")


def test_disconnected_graph_warns(runner: CliRunner, tmp_path: Path) -> None:
    graph = build_graph(
        {"a": "Lounge", "b": "Lounge", "c": "Gym", "d": "Gym"}, [("a", "b", 1.0), ("c", "d", 2.0)]
    )
    source = write_scene_graph(graph, tmp_path / "islands.json")
    target = tmp_path / "islands.dom.json"
    result = invoke(runner, "domify", source, "-T", "15", "-E", "3", "-o", target)
    assert_ok(result)
    assert "warning: the graph is disconnected (2 components)" in result.stderr
    for episode in documents.read_document(target)["episodes"]:
        for path in episode["paths"].values():
            assert set(path) <= {"a", "b"} or set(path) <= {"c", "d"}


def test_quiet_and_verbose(runner: CliRunner, scan_graph: Path, tmp_path: Path) -> None:
    target = tmp_path / "q.json"
    result = invoke(runner, "-q", "domify", scan_graph, *FAST, "-o", target)
    assert_ok(result)
    assert result.stderr == "" and result.stdout == ""
    assert target.is_file()
    # -q still shows errors
    result = invoke(runner, "-q", "domify", tmp_path / "missing.json", "-o", target)
    assert_cli_error(result, "missing.json: no such file")
    # -v works on success, and on failure adds the traceback above the error line
    assert_ok(invoke(runner, "-v", "domify", scan_graph, *FAST, "-o", target))
    result = invoke(runner, "-v", "domify", tmp_path / "missing.json", "-o", target)
    assert result.exit_code == 1 and isinstance(result.exception, SystemExit)
    assert "Traceback" in result.stderr
    assert "error: " in result.stderr and "missing.json: no such file" in result.stderr
    # and the next run without -v is back to one line
    result = invoke(runner, "domify", tmp_path / "missing.json", "-o", target)
    assert_cli_error(result, "missing.json: no such file")


# --------------------------------------------------------------------------- bad domify inputs


def _bad_graph(change: Callable[[dict[str, Any]], Any]) -> Callable[[Path, Path], list[Any]]:
    def setup(graph: Path, folder: Path) -> list[Any]:
        document = json.loads(graph.read_text(encoding="utf-8"))
        change(document)
        bad = folder / "bad.json"
        bad.write_text(json.dumps(document), encoding="utf-8")
        return [bad]

    return setup


def _bad_text(content: bytes) -> Callable[[Path, Path], list[Any]]:
    def setup(graph: Path, folder: Path) -> list[Any]:
        bad = folder / "bad.json"
        bad.write_bytes(content)
        return [bad]

    return setup


def _with_options(*options: str) -> Callable[[Path, Path], list[Any]]:
    return lambda graph, folder: [graph, *options]


def _with_habits(text: str) -> Callable[[Path, Path], list[Any]]:
    def setup(graph: Path, folder: Path) -> list[Any]:
        habits = folder / "habits.yaml"
        habits.write_text(text, encoding="utf-8")
        return [graph, "--habits", habits]

    return setup


def _edge_to_nowhere(document: dict[str, Any]) -> None:
    document["graph"]["edges"][5]["target"] = "attic"


def _truncated(graph: Path, folder: Path) -> list[Any]:
    bad = folder / "bad.json"
    bad.write_text(graph.read_text(encoding="utf-8")[:500], encoding="utf-8")
    return [bad]


BAD_DOMIFY = {
    "newer-version": (
        _bad_graph(lambda d: d.update(version=7)),
        ["bad.json: field 'version' is 7, newer than this real2sim understands", "Upgrade"],
    ),
    "wrong-format": (
        _bad_graph(lambda d: d.update(format="real2sim/dom-timeline")),
        ["bad.json: field 'format' is 'real2sim/dom-timeline', expected real2sim/scene-graph"],
    ),
    "not-real2sim": (
        _bad_graph(lambda d: d.update(format="geojson")),
        ["bad.json: field 'format' is 'geojson'"],
    ),
    "missing-format": (
        _bad_graph(lambda d: d.pop("format")),
        ["bad.json: field 'format' is missing"],
    ),
    "node-without-room": (
        _bad_graph(lambda d: d["graph"]["nodes"][3].pop("room")),
        ["bad.json: field 'graph.nodes[3]': 'room' is a required property"],
    ),
    "edge-target-not-a-node": (
        _bad_graph(_edge_to_nowhere),
        ["bad.json: field 'graph.edges[5].target': 'attic' is not a node"],
    ),
    "negative-distance": (
        _bad_graph(lambda d: d["graph"]["edges"][0].update(distance=-1)),
        ["bad.json: field 'graph.edges[0].distance': -1 is less than the minimum of 0"],
    ),
    "room-not-a-room": (
        _bad_graph(lambda d: d["graph"]["nodes"][0].update(room="Hallway")),
        ["bad.json: field 'graph.nodes[0].room': 'Hallway' is not one of"],
    ),
    "not-json": (_bad_text(b"nodes: 3\n"), ["bad.json: not valid JSON"]),
    "truncated": (_truncated, ["bad.json: not valid JSON", "may be truncated"]),
    "empty": (_bad_text(b""), ["bad.json: not valid JSON (line 1, column 1"]),
    "directory": (lambda graph, folder: [folder], ["is a directory, expected a JSON document"]),
    "missing-file": (
        lambda graph, folder: [folder / "nothere.json"],
        ["nothere.json: no such file. Check the path."],
    ),
    "bad-scenario": (
        _with_options("--scenario", "sometimes"),
        ["--scenario: 'sometimes' is not a scenario; use one of static, random"],
    ),
    "bad-object-scenario": (
        _with_options("--scenario", "mug=sometimes"),
        ["--scenario: 'sometimes' is not a scenario"],
    ),
    "two-default-scenarios": (
        _with_options("--scenario", "random,routine"),
        ["--scenario: two default scenarios given"],
    ),
    "steps-zero": (_with_options("--steps", "0"), ["--steps must be at least 1, got 0."]),
    "episodes-zero": (_with_options("-E", "0"), ["--episodes must be at least 1, got 0."]),
    "unknown-object": (
        _with_options("--objects", "mug,unicorn"),
        ["object 'unicorn' is not in the paper's table", "--habits"],
    ),
    "named-object-without-rooms": (
        _with_options("--objects", "mug,toothbrush", "--require-rooms"),
        [
            "object 'toothbrush' cannot be placed: none of its rooms (Bedroom, Bathroom) is in the "
            "graph (graph rooms: Gym, Kitchen, Lounge)"
        ],
    ),
    "habits-not-yaml": (_with_habits("mug: [Kitchen\n"), ["habits.yaml: not valid YAML or JSON"]),
    "habits-not-a-room": (
        _with_habits("mug: {rooms: [Attic]}\n"),
        ["habits.yaml: object 'mug': 'Attic' is not a room"],
    ),
    "habits-unknown-place": (
        _with_habits("mug: [attic]\n"),
        ["habits: object 'mug': 'attic' is neither a node of the graph nor a room"],
    ),
    "habits-unknown-node": (
        _with_habits("mug: {nodes: [attic]}\n"),
        ["habits: object 'mug': node 'attic' is not in the graph"],
    ),
    "habits-empty": (_with_habits(""), ["habits.yaml: expected a mapping of objects"]),
    "habits-bad-scenario": (
        _with_habits("mug: {rooms: [Kitchen], scenario: daily}\n"),
        ["habits.yaml: object 'mug'", "'daily' is not a scenario"],
    ),
    "habits-missing": (
        lambda graph, folder: [graph, "--habits", folder / "nohabits.yaml"],
        ["nohabits.yaml: cannot read the habits file"],
    ),
}


@pytest.mark.parametrize("problem", sorted(BAD_DOMIFY))
def test_domify_bad_input_exits_1_and_leaves_output_untouched(
    runner: CliRunner, scan_graph: Path, tmp_path: Path, problem: str
) -> None:
    setup, messages = BAD_DOMIFY[problem]
    arguments = setup(scan_graph, tmp_path)
    existing = tmp_path / "out.dom.json"
    existing.write_text("previous DOM", encoding="utf-8")
    before = sorted(p.name for p in tmp_path.iterdir())
    result = invoke(runner, "domify", *FAST, *arguments, "-o", existing)  # later flags win
    assert_cli_error(result, *messages)
    assert existing.read_text(encoding="utf-8") == "previous DOM"
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing else written
    assert result.stdout == ""


def test_domify_bad_input_writes_no_new_output(
    runner: CliRunner, scan_graph: Path, tmp_path: Path
) -> None:
    target = tmp_path / "new.dom.json"
    result = invoke(runner, "domify", scan_graph, "--steps", "0", "-o", target)
    assert_cli_error(result, "--steps must be at least 1, got 0.")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- export


@pytest.fixture
def scan_dom(runner: CliRunner, scan_graph: Path, tmp_path: Path) -> Path:
    target = tmp_path / "small.dom.json"
    assert_ok(invoke(runner, "-q", "domify", scan_graph, "-T", "7", "-E", "2", "-o", target))
    return target


def test_export_paper(runner: CliRunner, scan_dom: Path, tmp_path: Path) -> None:
    result = invoke(runner, "export", scan_dom, "--format", "paper")
    assert_ok(result)
    written = tmp_path / "small.dom.timeline.json"
    assert "wrote" in result.stderr
    timeline = documents.read_document(written, expected="dom-timeline")
    dom = documents.read_document(scan_dom)
    for entry, episode in zip(timeline["episodes"], dom["episodes"], strict=True):
        assert list(entry["timeline"]) == [str(t) for t in range(1, 8)]
        for t, at_t in entry["timeline"].items():
            placed = sorted(name for names in at_t.values() for name in names)
            assert placed == sorted(episode["paths"])
            for node, names in at_t.items():
                assert all(episode["paths"][name][int(t) - 1] == node for name in names)

    bare = tmp_path / "episode1.json"
    assert_ok(invoke(runner, "export", scan_dom, "--episode", "1", "-o", bare))
    data = json.loads(bare.read_text(encoding="utf-8"))
    assert data == timeline["episodes"][0]["timeline"]


def test_export_graphml_and_node_link(
    runner: CliRunner, scan_dom: Path, scan_graph: Path, tmp_path: Path
) -> None:
    graphml = tmp_path / "g.graphml"
    assert_ok(invoke(runner, "export", scan_graph, "--format", "graphml", "-o", graphml))
    read = nx.read_graphml(graphml)
    assert (read.number_of_nodes(), read.number_of_edges()) == (20, 32)
    node_link = tmp_path / "g.node-link.json"
    assert_ok(invoke(runner, "export", scan_dom, "-f", "node-link", "-o", node_link))
    graph = nx.node_link_graph(json.loads(node_link.read_text(encoding="utf-8")), edges="edges")
    assert nx.utils.graphs_equal(graph, documents.graph_of(documents.read_document(scan_graph)))


def test_export_errors(runner: CliRunner, scan_dom: Path, scan_graph: Path, tmp_path: Path) -> None:
    target = tmp_path / "out.json"
    target.write_text("previous export", encoding="utf-8")
    result = invoke(runner, "export", scan_graph, "--format", "paper", "-o", target)
    assert_cli_error(result, "--format paper exports a DOM, this is a scene-graph document.")
    result = invoke(runner, "export", scan_dom, "--episode", "3", "-o", target)
    assert_cli_error(result, "--episode must be between 1 and 2, got 3.")
    result = invoke(runner, "export", scan_dom, "--format", "xml", "-o", target)
    assert_cli_error(result, "--format: 'xml' is not a format")
    result = invoke(runner, "export", tmp_path / "nothere.json", "-o", target)
    assert_cli_error(result, "nothere.json: no such file")
    assert target.read_text(encoding="utf-8") == "previous export"
    assert not any(p.name.endswith(".tmp") for p in tmp_path.iterdir())


# --------------------------------------------------------------------------- validate


def test_validate_good_files(runner: CliRunner, scan_dom: Path, scan_graph: Path) -> None:
    assert_ok(invoke(runner, "export", scan_dom, "-f", "paper"))
    timeline = scan_dom.with_name("small.dom.timeline.json")
    result = invoke(runner, "validate", scan_graph, scan_dom, timeline)
    assert_ok(result)
    for fmt in (
        "real2sim/scene-graph version 1",
        "real2sim/dom version 1",
        "real2sim/dom-timeline version 1",
    ):
        assert fmt in result.stderr
    assert result.stderr.count("ok ") == 3


def test_validate_bad_files(runner: CliRunner, scan_graph: Path, tmp_path: Path) -> None:
    document = json.loads(scan_graph.read_text(encoding="utf-8"))
    newer = copy.deepcopy(document)
    newer["version"] = 2
    (tmp_path / "newer.json").write_text(json.dumps(newer), encoding="utf-8")
    no_room = copy.deepcopy(document)
    del no_room["graph"]["nodes"][0]["room"]
    (tmp_path / "no_room.json").write_text(json.dumps(no_room), encoding="utf-8")
    (tmp_path / "empty.json").write_text("", encoding="utf-8")
    result = invoke(
        runner,
        "validate",
        scan_graph,
        tmp_path / "newer.json",
        tmp_path / "no_room.json",
        tmp_path / "empty.json",
    )
    assert_cli_error(
        result,
        "newer.json: field 'version' is 2, newer than this real2sim understands",
        "no_room.json: field 'graph.nodes[0]': 'room' is a required property",
        "empty.json: not valid JSON",
    )
    assert result.stderr.count("error: ") == 3
    assert "ok " in result.stderr  # the good file is still reported


def test_validate_dom_with_a_malformed_path(
    runner: CliRunner, scan_dom: Path, tmp_path: Path
) -> None:
    document = json.loads(scan_dom.read_text(encoding="utf-8"))
    document["episodes"][0]["paths"]["mug"][2] = ["a", "list"]
    path = tmp_path / "malformed.dom.json"
    path.write_text(json.dumps(document), encoding="utf-8")
    result = invoke(runner, "validate", path)
    assert_cli_error(result, "malformed.dom.json: field 'episodes[0].paths.mug'")


def test_validate_one_bad_file(runner: CliRunner, tmp_path: Path) -> None:
    path = tmp_path / "list.json"
    path.write_text("[]", encoding="utf-8")
    result = invoke(runner, "validate", path)
    assert_cli_error(result, "list.json: expected a JSON object with a 'format' field")


@pytest.mark.parametrize("kind", sorted(documents.CURRENT_VERSIONS))
def test_validate_any_kind_answers_without_crashing(
    runner: CliRunner, tmp_path: Path, kind: str
) -> None:
    # A bare header of every kind real2sim knows: valid or not, the answer is 'ok' or one
    # error line, never a traceback.
    path = tmp_path / f"{kind}.json"
    header = {
        "format": f"real2sim/{kind}",
        "version": documents.CURRENT_VERSIONS[kind],
        "producer": {"name": "real2sim", "version": __version__},
        "params": {},
        "inputs": [],
    }
    path.write_text(json.dumps(header), encoding="utf-8")
    result = invoke(runner, "validate", path)
    if result.exit_code == 0:
        assert_ok(result)
    else:
        assert_cli_error(result, f"{kind}.json: field ")
