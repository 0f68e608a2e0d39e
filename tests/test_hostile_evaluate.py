"""Hostile inputs to `real2sim evaluate` (issue 12): planted pickles in stored policies, SB3's
stray temporary folders, counts far too large, more starts than nodes, and a user's agent that
raises, exits or hangs. Every case runs the real command in a subprocess (`python -m real2sim`)
on real files; none needs ../shared.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path
from typing import Any

import pytest
from helpers_build import UNSET_VARIABLES, invoke
from helpers_graphs import line_graph, scene_graph_document

from real2sim import documents, domify

ROOMS = ["Office", "Kitchen", "Lounge", "Bathroom"] * 5  # a 20-node line graph


def real2sim(*args: Any, cwd: Path, tmpdir: Path | None = None, timeout: float = 180) -> Any:
    """``python -m real2sim ARGS`` in a subprocess; a hang fails the test (TimeoutExpired)."""
    env = {key: value for key, value in os.environ.items() if key not in UNSET_VARIABLES}
    if tmpdir is not None:
        env["TMPDIR"] = str(tmpdir)
    return subprocess.run(
        [sys.executable, "-m", "real2sim", *(str(arg) for arg in args)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


@pytest.fixture(scope="module")
def dom(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A semi-routine DOM of a 20-node graph, T=10, E=2 (the static baseline is derived)."""
    graph = scene_graph_document(line_graph(20, ROOMS))
    config = domify.DomifyConfig(scenario="semi-routine", episodes=2, steps=10, seed=0)
    path = tmp_path_factory.mktemp("dom") / "semi.dom.json"
    return documents.write_document(domify.run(config, graph).document, path)


LEARNED = ("-a", "ppo", "-r", "2", "-E", "2", "--train-steps", "64", "--json")


@pytest.fixture(scope="module")
def trained(dom: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One run that trains the ppo policies of the static and semi-routine DOMs, with its own
    temporary folder (TMPDIR)."""
    folder = tmp_path_factory.mktemp("trained")
    tmpdir = folder / "tmp"
    tmpdir.mkdir()
    result = real2sim(
        "evaluate", dom, *LEARNED, "--policies", folder / "policies", "-o", folder / "r.json",
        cwd=folder, tmpdir=tmpdir,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    training = json.loads(result.stdout)["training"]
    return {"folder": folder, "tmpdir": tmpdir, "training": training}


def _copy_policies(trained: dict[str, Any], tmp_path: Path) -> Path:
    return Path(shutil.copytree(trained["folder"] / "policies", tmp_path / "policies"))


def _key(trained: dict[str, Any], scenario: str) -> str:
    (key,) = [t["key"] for t in trained["training"] if t["scenario"] == scenario]
    return str(key)


class Plant:
    """Unpickling this opens (creates) the marker file: the code a planted pickle would run."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self) -> tuple[Any, ...]:
        return (open, (self.marker, "w"))


def _rerun(dom: Path, policies: Path, tmp_path: Path) -> Any:
    return real2sim(
        "evaluate", dom, *LEARNED, "--policies", policies, "-o", tmp_path / "again.json",
        cwd=tmp_path,
    )  # fmt: skip


def test_an_old_format_policy_zip_is_never_unpickled(
    dom: Path, trained: dict[str, Any], tmp_path: Path
) -> None:
    policies = _copy_policies(trained, tmp_path)
    key = _key(trained, "semi-routine")
    stem = f"ppo-{key[:16]}"
    for suffix in (".policy.json", ".weights.pt"):
        (policies / f"{stem}{suffix}").unlink(missing_ok=True)
    # MaskablePPO.save's layout: "data" is JSON whose ":serialized:" entries are pickles.
    marker = tmp_path / "marker"
    payload = {"policy_class": {":type:": "<class 'abc.ABCMeta'>", ":serialized:": ""}}
    payload["policy_class"][":serialized:"] = _base64(pickle.dumps(Plant(marker)))
    with zipfile.ZipFile(policies / f"{stem}.zip", "w") as archive:
        archive.writestr("data", json.dumps(payload))
    sidecar = {"key": key, "seconds": 1.0, "steps": 64}  # what the old loader looked for
    (policies / f"{stem}.json").write_text(json.dumps(sidecar))

    result = _rerun(dom, policies, tmp_path)
    assert result.returncode == 0, result.stderr
    assert not marker.exists()
    assert "old format" in result.stderr and "never opened" in result.stderr
    reused = {t["scenario"]: t["reused"] for t in json.loads(result.stdout)["training"]}
    assert reused == {"static": True, "semi-routine": False}
    assert (policies / f"{stem}.weights.pt").is_file()  # trained again, in the new format
    assert documents.read_document(tmp_path / "again.json", expected="results")["records"]


def test_a_weights_file_that_is_a_pickle_is_never_executed(
    dom: Path, trained: dict[str, Any], tmp_path: Path
) -> None:
    policies = _copy_policies(trained, tmp_path)
    stem = f"ppo-{_key(trained, 'static')[:16]}"
    marker = tmp_path / "marker"
    weights = policies / f"{stem}.weights.pt"
    weights.write_bytes(pickle.dumps(Plant(marker)))
    # The planter also fixes the sha256 the document records, so the weights are read.
    document_path = policies / f"{stem}.policy.json"
    document = json.loads(document_path.read_text())
    document["weights"]["sha256"] = hashlib.sha256(weights.read_bytes()).hexdigest()
    document_path.write_text(json.dumps(document))

    result = _rerun(dom, policies, tmp_path)
    assert result.returncode == 0, result.stderr
    assert not marker.exists()
    assert "not a file of tensors" in result.stderr
    reused = {t["scenario"]: t["reused"] for t in json.loads(result.stdout)["training"]}
    assert reused == {"static": False, "semi-routine": True}


def _base64(data: bytes) -> str:
    import base64

    return base64.b64encode(data).decode()


def test_training_leaves_no_sb3_folder_in_the_temporary_folder(trained: dict[str, Any]) -> None:
    assert len(trained["training"]) == 2  # two policies were trained...
    assert not list(trained["tmpdir"].glob("SB3-*"))  # ...and no logger folder left behind


# --------------------------------------------------------------------------- counts


def test_five_million_episodes_are_refused_at_once(dom: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.results.json"
    began = time.monotonic()
    result = real2sim("evaluate", dom, "-a", "random", "--episodes", "5000000", "-o", out,
                      cwd=tmp_path, timeout=60)  # fmt: skip
    elapsed = time.monotonic() - began
    assert result.returncode == 1
    message = " ".join(result.stderr.split())
    assert "evaluate would score 100,000,000 episodes" in message, message
    assert "1 agents x 2 scenarios x 10 starts x 5000000 episodes" in message
    assert "limit of 200,000" in message and "docs/evaluate.md" in message
    assert "Traceback" not in message and "internal error" not in message
    assert not out.exists()
    assert elapsed < 15, elapsed  # the interpreter's start included; no DOM was derived
    # In this process (no start-up): well under a second.
    began = time.monotonic()
    refused = invoke("evaluate", dom, "-a", "random", "--episodes", "5000000", "-o", out)
    assert refused.exit_code == 1 and "limit of 200,000" in refused.stderr
    assert time.monotonic() - began < 1.0


def test_more_starts_than_nodes_records_the_starts_used(dom: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.results.json"
    result = real2sim("evaluate", dom, "-a", "random", "--starts", "1000", "-E", "1", "-o", out,
                      cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "20 start nodes used, not 1000 (--starts)" in " ".join(result.stderr.split())
    results = documents.read_document(out, expected="results")
    assert results["params"]["starts"] == 20
    assert len(results["graphs"][0]["starts"]) == 20
    assert any("20 start nodes used" in warning for warning in results["warnings"])


# --------------------------------------------------------------------------- user agents

AGENTS = """
import sys
import time

from real2sim.evaluate import Agent


class Raises(Agent):
    name = "raiser"

    def act(self, observation):
        raise RuntimeError("the model is not loaded")


class Exits(Agent):
    name = "quitter"

    def act(self, observation):
        sys.exit(0)


class Loops(Agent):
    name = "looper"

    def act(self, observation):
        while True:
            pass


class Sleeps(Agent):
    name = "sleeper"

    def reset(self, dom, episode, start):
        time.sleep(3600)

    def act(self, observation):
        return observation.node
"""


@pytest.mark.parametrize(
    ("factory", "expected"),
    [
        ("Raises", "agent 'raiser' failed in act() at timestep 1, episode 1 from start"),
        ("Exits", "agent 'quitter' called sys.exit(0) in act() at timestep 1"),
        ("Loops", "agent 'looper' did not return from act() at timestep 1"),
        ("Sleeps", "agent 'sleeper' did not return from reset() at episode 1 from start"),
    ],
)
def test_a_user_agent_that_fails_is_reported_as_its_failure(
    factory: str, expected: str, dom: Path, tmp_path: Path
) -> None:
    (tmp_path / "agents.py").write_text(AGENTS)
    out = tmp_path / "r.results.json"
    began = time.monotonic()
    result = real2sim(
        "evaluate", dom, "-a", f"oracle,agents.py:{factory}", "-r", "2", "-E", "2",
        "--agent-timeout", "1", "-o", out, cwd=tmp_path, timeout=90,
    )  # fmt: skip
    message = " ".join(result.stderr.split())
    assert result.returncode == 1, message
    assert expected in message
    assert "bug in real2sim" not in message and "Traceback" not in message
    assert not out.exists()
    assert time.monotonic() - began < 60


@pytest.mark.parametrize(
    ("code", "expected"),
    [
        ("import sys\nsys.exit(0)\n", "importing agents.py called sys.exit(0)"),
        ("while True:\n    pass\n", "importing agents.py did not finish within 1 s"),
    ],
)
def test_a_user_agent_that_exits_or_hangs_while_loading(
    code: str, expected: str, dom: Path, tmp_path: Path
) -> None:
    (tmp_path / "agents.py").write_text(code)
    result = real2sim("evaluate", dom, "-a", "agents.py:Mine", "--agent-timeout", "1",
                      cwd=tmp_path, timeout=90)  # fmt: skip
    assert result.returncode == 1
    assert expected in " ".join(result.stderr.split())


def test_the_agent_timeout_must_be_a_number_of_seconds(dom: Path) -> None:
    from real2sim.evaluate.user_agents import DEFAULT_AGENT_TIMEOUT

    for value in ("-1", "nan"):
        result = invoke("evaluate", dom, "-a", "random", "--agent-timeout", value)
        assert result.exit_code == 1 and "--agent-timeout must be" in result.stderr
    # The help states the library's default (written there so --help stays light).
    shown = "".join(ch for ch in invoke("evaluate", "--help").stdout if ch not in "│ \n")
    assert f"0:nolimit[default:{DEFAULT_AGENT_TIMEOUT:g}]" in shown
