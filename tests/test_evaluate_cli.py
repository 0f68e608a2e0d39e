"""`real2sim evaluate` on the command line: the workspace flow after build/composite/domify, DOM
files of a real Matterport3D scan, policies saved and reused, byte-identical results, and the
errors a user can make.

Everything runs for real: domify, the exact optimum, the agents and short MaskablePPO training.
"""

from __future__ import annotations

import csv
import itertools
import json
from pathlib import Path
from typing import Any

import pytest
from helpers_build import UNSET_VARIABLES, WORKSPACE, assert_ok, copy_lab, invoke

from real2sim import documents, domify, mp3d

SMALL_SCAN = "8194nk5LbLH"  # 20 nodes: the quickest paper scan to score


@pytest.fixture(autouse=True)
def clean_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in UNSET_VARIABLES:
        monkeypatch.delenv(name, raising=False)


@pytest.fixture(scope="module")
def scan_doms(mp3d_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The small paper scan's static, semi-routine and routine DOMs as files (T=30, E=3)."""
    folder = tmp_path_factory.mktemp("scan-doms")
    (scan,) = [
        s for s in mp3d.run(mp3d.ImportConfig(connectivity=(mp3d_dir,))) if s.scan == SMALL_SCAN
    ]
    paths = {}
    for scenario in ("static", "semi-routine", "routine"):
        result = domify.run(
            domify.DomifyConfig(scenario=scenario, episodes=3, seed=0), scan.document
        )
        paths[scenario] = documents.write_document(result.document, folder / f"{scenario}.dom.json")
    return paths


def evaluate_json(*args: Any) -> dict[str, Any]:
    result = invoke("evaluate", *args, "--json")
    assert_ok(result)
    return json.loads(result.stdout)


def test_evaluate_after_the_three_commands_uses_the_workspace(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    copy_lab(tmp_path / "lab_photos")
    monkeypatch.chdir(tmp_path)
    assert_ok(invoke("build", "./lab_photos"))
    assert_ok(invoke("composite", "--object", "toothbrush"))
    assert_ok(invoke("domify", "--scenario", "semi-routine"))
    options = ("--agents", "random,oracle,tap,ppo,tap-ppo", "--starts", "2", "--episodes", "2")
    first = evaluate_json(*options, "--train-steps", "256")

    workspace = tmp_path / "lab_photos" / WORKSPACE
    output = Path(first["output"])
    assert output.parent == workspace / "results" and output.name.endswith(".results.json")
    for key in ("table.md", "table.csv", "rcs.png", "csr.png"):
        assert Path(first["report"][key]).is_file()
    results = documents.read_document(output, expected="results")
    assert results["params"]["scenarios"] == ["static", "semi-routine"]
    assert any("no static DOM given; derived one" in w for w in results["warnings"])
    # 5 agents x (static + semi-routine) x 2 starts x 2 episodes
    assert len(results["records"]) == 40
    # Learned agents: one policy per agent and scenario, saved in the workspace.
    assert [(t["agent"], t["reused"]) for t in first["training"]] == [
        ("ppo", False),
        ("tap-ppo", False),
        ("ppo", False),
        ("tap-ppo", False),
    ]
    policies = workspace / "policies"
    assert len(list(policies.glob("*.weights.pt"))) == 4
    assert len(list(policies.glob("*.policy.json"))) == 4
    assert not list(policies.glob("*.zip"))
    # The run's facts (seconds, cache hits) are printed, not stored: the document has none.
    assert "timing" not in results
    assert all("seconds" not in entry and "reused" not in entry for entry in results["training"])

    logged = invoke("log", "--json")
    assert_ok(logged)
    (listed,) = json.loads(logged.stdout)["results"]
    assert listed["file"] == f"results/{output.name}" and listed["size"] == "2 x 2"
    # The results and each policy are outputs in the index, with their key and parent.
    index = documents.read_document(workspace / "workspace.json", expected="workspace")
    (evaluation,) = [run for run in index["outputs"] if run["stage"] == "evaluate"]
    kinds = [entry["kind"] for entry in evaluation["files"]]
    assert kinds == ["results", "table.md", "table.csv", "rcs.png", "csr.png"]
    assert evaluation["parent"] == index["doms"][-1]["revision"]
    trained = [run for run in index["outputs"] if run["stage"] == "train"]
    assert sorted(run["key"] for run in trained) == sorted(t["key"] for t in first["training"])
    assert all(
        [entry["kind"] for entry in run["files"]] == ["policy", "policy-weights"] for run in trained
    )

    before = output.read_bytes()
    stamp = output.stat().st_mtime_ns
    again = evaluate_json(*options, "--train-steps", "256")
    assert [t["reused"] for t in again["training"]] == [True] * 4
    assert again["output"] == first["output"]
    assert output.read_bytes() == before  # same DOMs, agents and seed: the same bytes
    assert output.stat().st_mtime_ns == stamp  # the recorded results, nothing run again

    # Other starts reuse the stored policies; a damaged one is trained again, not trusted.
    damaged = sorted(policies.glob("ppo-*.weights.pt"))[0]
    damaged.write_bytes(b"not a weights file")
    third = evaluate_json(*options[:-3], "1", "--episodes", "2", "--train-steps", "256")
    assert sorted(t["reused"] for t in third["training"]) == [False, True, True, True]
    assert Path(third["output"]) != output and output.read_bytes() == before


def test_evaluate_dom_files_of_a_paper_scan(
    scan_doms: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    result = invoke(
        "evaluate",
        scan_doms["static"],
        scan_doms["semi-routine"],
        scan_doms["routine"],
        "--scenarios",
        "random,semi-routine,routine",
        "--agents",
        "random,oracle,tap",
        "--starts",
        "3",
        "--episodes",
        "3",
        "-o",
        "out/scan.results.json",
    )
    assert_ok(result)
    # The random DOM was not given: made from a given one, said so.
    assert "no random DOM given; derived one with domify" in result.stderr
    assert "Navigation results" in result.stderr
    results = documents.read_document(tmp_path / "out" / "scan.results.json", expected="results")
    assert results["params"]["scenarios"] == ["static", "random", "semi-routine", "routine"]
    assert len(results["records"]) == 3 * 4 * 3 * 3
    assert [entry["kind"] for entry in results["inputs"]] == ["dom"] * 3
    markdown = (tmp_path / "out" / "scan.table.md").read_text()
    assert "| paper Oracle | SR | 90.2 | 78.4 | -13.0 |" in markdown
    assert "The paper's inferences" in markdown
    with (tmp_path / "out" / "scan.table.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 3 * 2 * 4  # agents x (SR, TA) x (3 scenarios + average)
    oracle = next(
        r for r in rows if (r["agent"], r["metric"], r["scenario"]) == ("oracle", "SR", "random")
    )
    assert oracle["paper_static"] == "90.2" and float(oracle["static"]) > 0
    assert (tmp_path / "out" / "scan.rcs.png").read_bytes()[:4] == b"\x89PNG"
    assert_ok(invoke("validate", tmp_path / "out" / "scan.results.json"))
    # Without -o beside the current folder, named after the graph.
    assert_ok(invoke("evaluate", scan_doms["routine"], "-a", "oracle", "-r", "1", "-E", "1"))
    assert (tmp_path / f"{SMALL_SCAN}.results.json").is_file()


def test_no_stay_and_a_too_long_request(scan_doms: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "r.results.json"
    base = (
        "evaluate",
        scan_doms["routine"],
        "-a",
        "random,oracle",
        "-r",
        "2",
        "-E",
        "2",
        "-o",
        out,
    )
    assert_ok(invoke(*base, "--no-stay", "--trajectories"))
    results = documents.read_document(out, expected="results")
    assert results["params"]["no_stay"] is True
    for record in results["records"]:
        path = record["trajectory"]
        assert all(a != b for a, b in itertools.pairwise(path))
    result = invoke("evaluate", scan_doms["routine"], "-a", "oracle", "-E", "7", "-o", out)
    assert result.exit_code == 1
    assert "has 3 episodes but 7 were asked for; use --episodes 3" in result.stderr
    assert documents.read_document(out, expected="results")["params"]["no_stay"] is True


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        (lambda d, s: [d / "missing.dom.json"], "missing.dom.json: no such file"),
        (lambda d, s: [_write(d / "bad.dom.json", b"{not json")], "bad.dom.json"),
        (lambda d, s: [_write(d / "empty.dom.json", b"")], "empty.dom.json"),
        (lambda d, s: [_newer(s["routine"], d)], "newer"),
        (lambda d, s: [_scene_graph(s["routine"], d)], "a scene graph, not a DOM"),
        (lambda d, s: [s["routine"], s["routine"]], "a second routine DOM of the same graph"),
        (lambda d, s: [s["routine"], "-a", "walker"], "unknown agent 'walker'"),
        (lambda d, s: [s["static"]], "no dynamic DOM"),
        (lambda d, s: [s["routine"], "--scenarios", "weekly"], "weekly"),
        (lambda d, s: [s["routine"], "--starts", "0"], "--starts must be at least 1"),
        (lambda d, s: [d], "a folder without DOMs"),
    ],
)
def test_bad_input_gives_one_clear_line_and_writes_nothing(
    setup: Any, message: str, scan_doms: dict[str, Path], tmp_path: Path
) -> None:
    folder = tmp_path / "inputs"
    folder.mkdir()
    arguments = setup(folder, scan_doms)
    before = {p: p.read_bytes() for p in folder.iterdir()}
    out = tmp_path / "out.results.json"
    result = invoke("evaluate", *arguments, "-o", out, *_default_agents(arguments))
    assert result.exit_code == 1, result.output
    assert message.lower() in result.stderr.lower(), result.stderr
    assert "Traceback" not in result.output
    assert not out.exists()
    assert {p: p.read_bytes() for p in folder.iterdir()} == before


def test_no_dom_in_the_workspace(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    result = invoke("evaluate")
    assert result.exit_code == 1 and "no real2sim workspace" in result.stderr
    copy_lab(tmp_path / "lab_photos")
    assert_ok(invoke("ingest", "./lab_photos"))
    result = invoke("evaluate", "-a", "random")
    assert result.exit_code == 1
    assert "no DOMs yet" in result.stderr and "real2sim domify" in result.stderr


def _default_agents(arguments: list[Any]) -> list[str]:
    # Keep the cases quick: random only, unless the case is about the agents.
    return [] if "-a" in arguments else ["-a", "random"]


def _write(path: Path, content: bytes) -> Path:
    path.write_bytes(content)
    return path


def _newer(source: Path, folder: Path) -> Path:
    document = json.loads(source.read_text())
    document["version"] = 99
    return _write(folder / "newer.dom.json", json.dumps(document).encode())


def _scene_graph(source: Path, folder: Path) -> Path:
    document = json.loads(source.read_text())
    graph = documents.new_document(
        "scene-graph",
        params={},
        inputs=[],
        producer_info=document["producer"],
        graph=document["graph"],
    )
    return documents.write_document(graph, folder / "graph.scene-graph.json")


USER_AGENT = '''
from real2sim.evaluate import Agent


class GoFirst(Agent):
    """Always the first allowed move: a user's own agent, loaded from a file."""

    name = "go-first"

    def __init__(self, seed=0):
        self.seed = seed

    def act(self, observation):
        return observation.moves[0]


def broken():
    raise RuntimeError("no model here")
'''


def test_a_users_own_agent_from_a_file(scan_doms: dict[str, Path], tmp_path: Path) -> None:
    agent_file = tmp_path / "my_agent.py"
    agent_file.write_text(USER_AGENT)
    out = tmp_path / "mine.results.json"
    summary = evaluate_json(
        scan_doms["routine"], "-a", f"oracle,{agent_file}:GoFirst", "-r", "2", "-E", "2", "-o", out
    )
    results = documents.read_document(Path(summary["output"]), expected="results")
    assert results["params"]["agents"] == ["oracle", "go-first"]
    assert {r["agent"] for r in results["records"]} == {"oracle", "go-first"}
    for spec, message in (
        (f"{agent_file}:broken", "broken() failed (RuntimeError: no model here)"),
        (f"{agent_file}:Missing", "has no class or function 'Missing'"),
        (f"{tmp_path / 'nope.py'}:X", "is not a file"),
        ("no_such_module_here:X", "importing no_such_module_here failed"),
    ):
        result = invoke("evaluate", scan_doms["routine"], "-a", spec, "-o", out)
        assert result.exit_code == 1 and message in result.stderr, result.stderr
