"""``real2sim evaluate --perception``: agents find only what the capture's YOLO detects in the
node's composite views, on the real office example.

The bundled example (the TUM office frames in three nodes) is built once for the module with
the int8 TFLite YOLO model, a bottle is composited into its photos, and a static and a random
DOM of the bottle are made with a habits file. The detections the evaluation relies on are
found again here with ``render.redetections`` (cached: no second model run), so the tests know
where the bottle is detectable and check the found counts against it.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from helpers_build import UNSET_VARIABLES, assert_ok, invoke

from real2sim import documents, domify, mp3d, render
from real2sim.evaluate import perception
from real2sim.evaluate.agents import Observation
from real2sim.evaluate.llm.perception import neighbour_objects, static_objects
from real2sim.evaluate.task import DomView
from real2sim.workspace import Workspace

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "office_photos"
NODES = ("desk_front", "desk_corner", "desk_side")
# The random DOM's bottle goes anywhere; the static DOM's stays on the desk (its front), where
# the composites are most likely to be re-detected: episodes the detector sees whole.
HABITS = {
    "random": f"bottle:\n  nodes: [{', '.join(NODES)}]\n",
    "static": "bottle:\n  nodes: [desk_front]\n",
}
SMALL_SCAN = "8194nk5LbLH"
RUN = ("-a", "random,oracle,tap", "--starts", "3", "--episodes", "3", "--trajectories")


@pytest.fixture(autouse=True)
def clean_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in UNSET_VARIABLES:
        monkeypatch.delenv(name, raising=False)


@pytest.fixture(scope="module")
def office(yolo_model: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The office built and tagged, a bottle composited, a static and a random DOM of it."""
    root = tmp_path_factory.mktemp("perception")
    photos = Path(shutil.copytree(EXAMPLE, root / "office"))
    assert_ok(invoke("build", photos, "--model", yolo_model, "--episodes", "2"))
    workspace = photos / ".real2sim"
    assert_ok(invoke("composite", "--object", "bottle", "-w", workspace))
    doms = {}
    for scenario in ("static", "random"):
        habits = root / f"{scenario}.habits.yaml"
        habits.write_text(HABITS[scenario], encoding="utf-8")
        doms[scenario] = root / f"{scenario}.dom.json"
        assert_ok(
            invoke(
                "domify", "-w", workspace, "--habits", habits, "--steps", "8",
                "--episodes", "3", "--scenario", scenario, "-o", doms[scenario],
            )
        )  # fmt: skip
    return {"root": root, "workspace": workspace, "doms": doms, "model": yolo_model}


def evaluate(office: dict[str, Any], out: Path, *options: Any) -> dict[str, Any]:
    doms = office["doms"]
    result = invoke(
        "evaluate", doms["static"], doms["random"], "-w", office["workspace"], *RUN,
        "--model", office["model"], "-o", out, *options,
    )  # fmt: skip
    assert_ok(result)
    return documents.read_document(out, expected="results")


def detectable(office: dict[str, Any]) -> set[tuple[str, str]]:
    """(node, object) where the detector finds the object in at least one composite view."""
    found: set[tuple[str, str]] = set()
    workspace = Workspace(office["workspace"])
    for path in office["doms"].values():
        seen = render.redetections(path, workspace, str(office["model"]), ("bottle",))
        found |= {(node, name) for (node, name, _), entry in seen.items() if entry.detected}
    return found


def keyed(records: list[dict[str, Any]]) -> dict[tuple[Any, ...], dict[str, Any]]:
    return {(r["scenario"], r["agent"], r["start"], r["episode"]): r for r in records}


def paths_of(office: dict[str, Any], scenario: str, episode: int) -> dict[str, list[str]]:
    document = json.loads(office["doms"][scenario].read_text(encoding="utf-8"))
    (entry,) = [e for e in document["episodes"] if e["episode"] == episode]
    return entry["paths"]


# --------------------------------------------------------------------------- the rule


def test_a_perceived_dom_finds_only_what_is_visible() -> None:
    document = {
        "format": "real2sim/dom",
        "graph": {"nodes": [{"id": "a"}, {"id": "b"}], "edges": [{"source": "a", "target": "b"}]},
        "objects": [{"name": "mug"}, {"name": "phone"}],
        "steps": 2,
        "episodes": [{"episode": 1, "paths": {"mug": ["a", "b"], "phone": ["a", "a"]}}],
    }
    view = DomView(document)
    seen = view.perceived([0b10, 0b01], "seen")  # a: the phone only; b: the mug only
    assert view.episode(0).masks == [(0b11, 0), (0b10, 0b01)]
    assert seen.episode(0).masks == [(0b10, 0), (0b10, 0b01)]
    assert seen.episode(0).objects_at(1, "a") == ("phone",)
    assert seen.episode(0).positions == view.episode(0).positions  # the oracle's truth
    assert seen.sha256 == view.sha256 and seen.hops == view.hops
    assert view.episode(0).score(["a", "a"]) == 2 and seen.episode(0).score(["a", "a"]) == 1
    assert perception.MATCH_IOU == render.MATCH_IOU


def test_agents_reading_a_node_are_told_what_the_detector_sees() -> None:
    """tap's observation and the LGX object lists: static classes plus detected objects."""
    document = {
        "format": "real2sim/dom",
        "graph": {
            "nodes": [{"id": "a", "objects": ["chair"]}, {"id": "b", "objects": ["dining table"]}],
            "edges": [{"source": "a", "target": "b"}],
        },
        "objects": [{"name": "mug"}, {"name": "water-bottle"}],
        "steps": 2,
        "episodes": [{"episode": 1, "paths": {"mug": ["b", "b"], "water-bottle": ["b", "a"]}}],
    }
    view = DomView(document)
    seen = view.perceived([0b11, 0b10], "seen")  # b: the water bottle only
    lists = {}
    for dom in (view, seen):
        episode = dom.episode(0)
        observation = Observation(
            t=1, steps=2, node="a", moves=dom.moves("a"), seen=episode.objects_at(1, "a"),
            found=frozenset(), objects=dom.objects, episode=episode,
        )  # fmt: skip
        lists[dom.source] = neighbour_objects(observation, static_objects(dom))
    assert lists["<dom>"] == {"b": ("dining table", "mug", "water bottle")}
    assert lists["seen"] == {"b": ("dining table", "water bottle")}
    assert seen.episode(0).objects_at(2, "b") == ()  # the mug is there, not seen


# --------------------------------------------------------------------------- the office


def test_the_detector_finds_at_most_what_perfect_perception_finds(
    office: dict[str, Any], tmp_path: Path
) -> None:
    perfect = evaluate(office, tmp_path / "perfect.results.json")
    detector = evaluate(office, tmp_path / "detector.results.json", "--perception", "detector")
    both = evaluate(office, tmp_path / "both.results.json", "--perception", "both")
    visible = detectable(office)
    print(f"bottle detectable at {sorted(node for node, _ in visible)} of {NODES}")

    assert detector["params"]["perception"] == "detector" and "perception" not in perfect
    true, seen = keyed(perfect["records"]), keyed(detector["records"])
    assert true.keys() == seen.keys()
    whole = 0
    for key, record in seen.items():
        scenario, agent, _, episode = key
        paths = paths_of(office, scenario, episode)
        everywhere = all((node, name) in visible for name, nodes in paths.items() for node in nodes)
        if everywhere:  # every composite the episode needs was re-detected: the same world
            whole += 1
            assert record["found"] == true[key]["found"], key
            assert record["optimum"] == true[key]["optimum"], key
        if agent == "random":  # the same walk; found where the bottle is seen on it
            assert record["trajectory"] == true[key]["trajectory"]
            walk = record["trajectory"]
            expected = sum(
                any(nodes[t] == walk[t] and (walk[t], name) in visible for t in range(len(walk)))
                for name, nodes in paths.items()
            )
            assert record["found"] == expected, key
        if agent in ("random", "oracle"):
            assert record["found"] <= true[key]["found"], key
        assert record["optimum"] <= true[key]["optimum"], key
    print(f"{whole} of {len(seen)} records in episodes the detector sees whole")

    # both: the perfect run and the detector run, the same records, side by side
    assert both["records"] == perfect["records"]
    assert both["perception"]["detector"]["records"] == detector["records"]
    assert both["perception"]["detector"]["table"] == detector["table"]
    rows = {(r["agent"], r["scenario"]): r for r in both["perception"]["side_by_side"]}
    for row in perfect["summary"]:
        cell = rows[(row["agent"], row["scenario"])]
        assert cell["sr_perfect"] == row["sr"] and cell["found_perfect"] == row["found"]
        if row["agent"] in ("random", "oracle"):  # found through it, of the same |O*|: less
            assert cell["sr_detector_true_optimum"] <= row["sr"] + 1e-9
    (bottle,) = both["perception"]["objects"]
    assert bottle["nodes_detected"] == len(visible)
    assert bottle["composited"] and bottle["composites"] >= bottle["nodes"] >= len(visible)
    table = (tmp_path / "both.table.md").read_text(encoding="utf-8")
    assert "## Perception" in table and "SR detector" in table


def test_perfect_is_the_run_without_the_option(office: dict[str, Any], tmp_path: Path) -> None:
    plain = evaluate(office, tmp_path / "plain.results.json")
    evaluate(office, tmp_path / "perfect.results.json", "--perception", "perfect")
    for suffix in ("results.json", "table.md", "table.csv"):
        assert (tmp_path / f"plain.{suffix}").read_bytes() == (
            tmp_path / f"perfect.{suffix}"
        ).read_bytes(), suffix
    assert "perception" not in plain and "perception" not in plain["params"]


def test_perception_is_part_of_the_run_s_key(office: dict[str, Any]) -> None:
    """In the workspace: the same perception again is work-free; another one is a new run."""
    doms = office["doms"]
    base = ("evaluate", doms["random"], "-w", office["workspace"], "-a", "random", "-r", "2",
            "-E", "2", "--json")  # fmt: skip
    first = invoke(*base, "--perception", "detector", "--model", office["model"])
    assert_ok(first)
    cache = office["workspace"] / render.PERCEPTION_DIRNAME
    stored = sorted(cache.glob("*.json"))
    again = invoke(*base, "--perception", "detector")  # no model named: nothing is detected
    assert_ok(again)
    assert "unchanged" in again.stderr
    assert json.loads(again.stdout)["output"] == json.loads(first.stdout)["output"]
    assert sorted(cache.glob("*.json")) == stored
    other = invoke(*base)
    assert_ok(other)
    assert "unchanged" not in other.stderr
    assert json.loads(other.stdout)["output"] != json.loads(first.stdout)["output"]


# --------------------------------------------------------------------------- refusals


def test_a_matterport_dom_with_the_detector_is_one_clear_error(
    mp3d_dir: Path, tmp_path: Path
) -> None:
    (scan,) = [
        s for s in mp3d.run(mp3d.ImportConfig(connectivity=(mp3d_dir,))) if s.scan == SMALL_SCAN
    ]
    made = domify.run(domify.DomifyConfig(scenario="routine", episodes=2, seed=0), scan.document)
    dom = documents.write_document(made.document, tmp_path / "routine.dom.json")
    out = tmp_path / "out.results.json"
    done = subprocess.run(
        [sys.executable, "-m", "real2sim", "evaluate", str(dom), "-a", "random", "-E", "2",
         "--perception", "detector", "-o", str(out)],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 1, done.stderr
    message = " ".join(done.stderr.split())
    assert message.startswith("error: --perception detector:"), message
    assert "routine.dom.json" in message and "no photos" in message
    assert "real2sim composite" in message and "--perception perfect" in message
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) <= 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["routine.dom.json"]


def test_a_dom_of_photos_without_composites_and_a_bad_choice(
    office: dict[str, Any], tmp_path: Path
) -> None:
    dom = tmp_path / "plain.dom.json"
    habits = office["root"] / "random.habits.yaml"
    assert_ok(
        invoke("domify", "r0002", "-w", office["workspace"], "--habits", habits, "-T", "8",
               "-E", "2", "--scenario", "random", "-o", dom)
    )  # fmt: skip
    out = tmp_path / "out.results.json"
    refused = invoke("evaluate", dom, "-w", office["workspace"], "-a", "random", "-E", "2",
                     "--perception", "detector", "-o", out)  # fmt: skip
    assert refused.exit_code == 1
    message = " ".join(refused.stderr.split())
    assert "plain.dom.json" in message and "none of its objects (bottle) was composited" in message
    assert "real2sim composite --object" in message and not out.exists()
    wrong = invoke("evaluate", dom, "-a", "random", "-E", "2", "--perception", "sometimes",
                   "-o", out)  # fmt: skip
    assert wrong.exit_code == 1
    assert "--perception sometimes: use one of perfect, detector, both" in wrong.stderr
    assert not out.exists()
