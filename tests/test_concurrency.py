"""Concurrent runs in one workspace (issue 12): one writer at a time, and every run's result kept.

Real subprocesses (``python -m real2sim``) on the bundled example, started together; no
detection model, so the tag stage is skipped and each run takes about a second.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from helpers_build import UNSET_VARIABLES, WORKSPACE, copy_lab, index_of

from real2sim import documents
from real2sim.workspace import Workspace

FAST = ("-T", "5", "-E", "2")


def environment(**extra: str) -> dict[str, str]:
    unset = (*UNSET_VARIABLES, "REAL2SIM_NO_WAIT")
    return {**{k: v for k, v in os.environ.items() if k not in unset}, **extra}


def start(*args: Any, cwd: Path, stderr: Any = subprocess.PIPE, **extra: str) -> Any:
    """``python -m real2sim ARGS`` started in ``cwd`` (not waited for)."""
    return subprocess.Popen(
        [sys.executable, "-m", "real2sim", *map(str, args)],
        cwd=cwd,
        env=environment(**extra),
        stdout=subprocess.PIPE,
        stderr=stderr,
        text=True,
    )


def finish(process: Any) -> tuple[int, str, str]:
    out, err = process.communicate(timeout=120)
    return process.returncode, out, err or ""


def built(tmp_path: Path) -> Path:
    """The bundled example built (by a subprocess) into tmp_path/lab_photos/.real2sim."""
    copy_lab(tmp_path / "lab_photos")
    code, _, err = finish(start("-q", "build", "lab_photos", *FAST, cwd=tmp_path))
    assert code == 0, err
    return tmp_path / "lab_photos" / WORKSPACE


def assert_consistent(workspace: Path, tmp_path: Path) -> dict[str, Any]:
    """Every file the index lists is there with its sha256 and valid; no document is left out
    of it (an orphan means a run's update was lost); no temporary file is left behind."""
    index = index_of(workspace)
    ids = [entry["id"] for entry in index["revisions"]]
    assert len(ids) == len(set(ids)), ids
    listed = set()
    for entry in [*index["revisions"], *index["doms"]]:
        path = workspace / entry["file"]
        assert documents.sha256_file(path) == entry["sha256"], entry["file"]
        listed.add(path)
    on_disk = {*workspace.glob("revisions/*.json"), *workspace.glob("doms/*.json")}
    assert on_disk == listed, f"not in the index: {sorted(p.name for p in on_disk - listed)}"
    code, _, err = finish(start("validate", *sorted(listed), cwd=tmp_path))
    assert code == 0, err
    assert not list(workspace.rglob("*.tmp")), "a temporary file was left behind"
    return index


def test_three_concurrent_domify_runs_all_land_in_the_index(tmp_path: Path) -> None:
    workspace = built(tmp_path)
    runs = [
        start("domify", "-s", scenario, *FAST, "--json", cwd=tmp_path)
        for scenario in ("static", "random", "routine")
    ]
    outputs = set()
    for code, out, err in map(finish, runs):
        assert code == 0, err
        assert "error:" not in err, err
        outputs.add(Path(json.loads(out)["output"]).resolve())
    index = assert_consistent(workspace, tmp_path)
    in_index = {(workspace / entry["file"]).resolve() for entry in index["doms"]}
    assert len(outputs) == 3 and outputs <= in_index, (outputs, in_index)


def test_two_concurrent_builds_in_one_workspace(tmp_path: Path) -> None:
    workspace = copy_lab(tmp_path / "lab_photos") / WORKSPACE
    first = start("build", "lab_photos", *FAST, "--json", cwd=tmp_path)
    deadline = time.monotonic() + 60
    while not workspace.exists() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)  # the second starts while the first has begun
    second = start("build", "lab_photos", *FAST, "--json", cwd=tmp_path)
    summaries = []
    for code, out, err in map(finish, (first, second)):
        assert code == 0, err
        assert "error:" not in err, err
        summaries.append(json.loads(out))
    assert summaries[0]["dom"] == summaries[1]["dom"]
    # One of them did the work, the other found it done.
    assert [stage["status"] for stage in summaries[1]["stages"]][:2] == ["unchanged"] * 2
    index = assert_consistent(workspace, tmp_path)
    assert [entry["id"] for entry in index["revisions"]] == ["r0001-ingest"]


def test_a_running_writers_temporary_files_are_not_swept(tmp_path: Path) -> None:
    """What one ingest did to another's in-flight files: a build sweeps only the leftovers of
    runs that have ended, never a file a live process is still writing."""
    workspace = copy_lab(tmp_path / "lab_photos") / WORKSPACE
    writer = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        in_flight = workspace / "images" / f".real2sim-{writer.pid}-k3x9_q2a.tmp"
        in_flight.parent.mkdir(parents=True)
        in_flight.write_bytes(b"half a working copy")
        code, _, err = finish(start("-q", "build", "lab_photos", *FAST, cwd=tmp_path))
        assert code == 0, err
        assert in_flight.read_bytes() == b"half a working copy"
    finally:
        writer.kill()
        writer.wait()


def wait_for_text(path: Path, text: str, process: Any, seconds: float = 60) -> None:
    deadline = time.monotonic() + seconds
    while text not in path.read_text(encoding="utf-8"):
        assert process.poll() is None, f"ended first: {path.read_text(encoding='utf-8')}"
        assert time.monotonic() < deadline, f"{text!r} not said: {path.read_text()!r}"
        time.sleep(0.05)


def test_a_second_run_waits_and_says_for_whom(tmp_path: Path) -> None:
    workspace = built(tmp_path)
    index = (workspace / "workspace.json").read_bytes()
    log = tmp_path / "stderr.txt"
    with Workspace(workspace).locked(), log.open("w", encoding="utf-8") as stderr:
        process = start("domify", "-s", "random", *FAST, "--json", cwd=tmp_path, stderr=stderr)
        wait_for_text(log, f"waiting for the run in PID {os.getpid()} to finish with", process)
        time.sleep(0.3)
        assert process.poll() is None, "it must wait while the lock is held"
        assert (workspace / "workspace.json").read_bytes() == index, "nothing written meanwhile"
    code, out, _ = finish(process)
    assert code == 0, log.read_text(encoding="utf-8")
    written = Path(json.loads(out)["output"]).resolve()
    assert written in {(workspace / e["file"]).resolve() for e in index_of(workspace)["doms"]}


@pytest.mark.parametrize("command", ["domify", "build", "evaluate"])
def test_no_wait_refuses_at_once_naming_the_writer(tmp_path: Path, command: str) -> None:
    workspace = built(tmp_path)
    index = (workspace / "workspace.json").read_bytes()
    arguments = {
        "domify": ["domify", "-s", "random", *FAST],
        "build": ["build", "lab_photos", *FAST],
        "evaluate": ["evaluate", "--agents", "random", "--starts", "1", "--episodes", "1"],
    }[command]
    with Workspace(workspace).locked():
        began = time.monotonic()
        process = start(*arguments, cwd=tmp_path, REAL2SIM_NO_WAIT="1")
        code, _, err = finish(process)
        assert time.monotonic() - began < 30
    assert code == 1, err
    assert "Traceback" not in err
    text = " ".join(err.split())
    assert f"lab_photos/{WORKSPACE}: the run in PID {os.getpid()} is writing" in text, text
    assert "REAL2SIM_NO_WAIT" in text, text
    assert (workspace / "workspace.json").read_bytes() == index


def test_the_no_wait_flag_is_the_variable(tmp_path: Path) -> None:
    workspace = built(tmp_path)
    with Workspace(workspace).locked():
        process = start("--no-wait", "domify", "-s", "random", *FAST, cwd=tmp_path)
        code, _, err = finish(process)
    assert code == 1, err
    assert f"the run in PID {os.getpid()} is writing" in " ".join(err.split())
