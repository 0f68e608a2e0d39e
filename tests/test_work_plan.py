"""The evaluation as a work plan: the same results document serial, on two local processes and
on a real local Ray instance; an injected failure is retried; a run killed midway resumes
without redoing what had finished. Real DOMs of a Matterport3D scan, a short-trained ppo."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from real2sim import documents, domify, mp3d
from real2sim.evaluate.executors import FAIL_ONCE_VARIABLE

SCAN = "8194nk5LbLH"
AGENTS = "random,oracle,tap,ppo"
COMMON = ["--agents", AGENTS, "--starts", "2", "--episodes", "2", "--train-steps", "256"]


@pytest.fixture(scope="module")
def dom_files(mp3d_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> list[str]:
    scans = mp3d.run(mp3d.ImportConfig(connectivity=(mp3d_dir,)))
    scan = next(s.document for s in scans if s.scan == SCAN)
    folder = tmp_path_factory.mktemp("doms")
    paths = []
    for scenario in ("static", "random", "routine"):
        document = domify.run(
            domify.DomifyConfig(scenario=scenario, steps=8, episodes=4, seed=0), scan
        ).document
        paths.append(str(documents.write_document(document, folder / f"{scenario}.dom.json")))
    return paths


def _evaluate(
    dom_files: list[str], cwd: Path, *extra: str, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "real2sim", "evaluate", *dom_files, *COMMON, *extra],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=900,
        env={**os.environ, **(env or {})},
    )


def _results(folder: Path) -> bytes:
    return (folder / "run.results.json").read_bytes()


@pytest.fixture(scope="module")
def serial(dom_files: list[str], tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("serial")
    run = _evaluate(dom_files, folder, "-o", "run.results.json")
    assert run.returncode == 0, run.stderr
    assert not (folder / "run.blocks").exists()  # the blocks go once the results are written
    return folder


def test_two_local_workers_give_the_serial_results_byte_for_byte(
    dom_files: list[str], serial: Path, tmp_path: Path
) -> None:
    run = _evaluate(dom_files, tmp_path, "--workers", "2", "-o", "run.results.json")
    assert run.returncode == 0, run.stderr
    assert _results(tmp_path) == _results(serial)
    # The driver wrote the policies the workers trained: the serial run's weights, byte for
    # byte, and the same documents but for how long the training took.
    policies = sorted(p.name for p in (tmp_path / "policies").iterdir())
    assert policies == sorted(p.name for p in (serial / "policies").iterdir())
    for name in policies:
        ours, theirs = (folder / "policies" / name for folder in (tmp_path, serial))
        if name.endswith(".json"):
            assert _without_seconds(ours) == _without_seconds(theirs)
        else:
            assert ours.read_bytes() == theirs.read_bytes()


def _without_seconds(path: Path) -> dict[str, object]:
    document = json.loads(path.read_text(encoding="utf-8"))
    return {key: value for key, value in document.items() if key != "seconds"}


def test_several_envs_train_on_workers_as_in_the_driver_and_are_recorded(
    dom_files: list[str], serial: Path, tmp_path: Path
) -> None:
    """``--envs 4``: the same results serial and on two workers, ``params.n_envs`` 4, the
    policies' documents say how they were trained, and the agents without policies score
    as they did on one env."""
    runs = []
    for name, extra in (("serial", ()), ("workers", ("--workers", "2"))):
        folder = tmp_path / name
        folder.mkdir()
        run = _evaluate(dom_files, folder, "--envs", "4", *extra, "-o", "run.results.json")
        assert run.returncode == 0, run.stderr
        runs.append(folder)
    assert _results(runs[0]) == _results(runs[1])
    results = json.loads(_results(runs[0]))
    one_env = json.loads(_results(serial))
    assert results["params"]["n_envs"] == 4 and "n_envs" not in one_env["params"]
    for path in (runs[0] / "policies").glob("*.json"):
        params = json.loads(path.read_text(encoding="utf-8"))["params"]
        assert params["n_envs"] == 4 and params["update"] == "lean"

    def unlearned(document: dict) -> list[dict]:
        return [r for r in document["records"] if r["agent"] != "ppo"]

    assert unlearned(results) == unlearned(one_env)


def test_ray_with_an_injected_failure_gives_the_serial_results(
    dom_files: list[str], serial: Path, tmp_path: Path
) -> None:
    pytest.importorskip("ray", reason="needs real2sim[ray]")
    marker = tmp_path / "failed-once"
    run = _evaluate(
        dom_files, tmp_path, "--executor", "ray", "--workers", "2", "-o", "run.results.json",
        env={FAIL_ONCE_VARIABLE: str(marker)},
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert marker.is_file()  # one unit failed once, in a Ray worker, and was tried again
    assert _results(tmp_path) == _results(serial)


def test_an_injected_failure_on_local_workers_is_retried(
    dom_files: list[str], serial: Path, tmp_path: Path
) -> None:
    marker = tmp_path / "failed-once"
    run = _evaluate(
        dom_files, tmp_path, "--workers", "2", "-o", "run.results.json",
        env={FAIL_ONCE_VARIABLE: str(marker)},
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert marker.is_file() and _results(tmp_path) == _results(serial)


def test_a_run_killed_midway_resumes_without_redoing_finished_blocks(
    dom_files: list[str], serial: Path, tmp_path: Path
) -> None:
    blocks = tmp_path / "run.blocks"
    process = subprocess.Popen(
        [sys.executable, "-m", "real2sim", "evaluate", *dom_files, *COMMON,
         "-o", "run.results.json"],
        cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 300
        while not any(blocks.glob("*.json")) and process.poll() is None:
            assert time.monotonic() < deadline, "no block finished within 300 s"
            time.sleep(0.01)
        process.send_signal(signal.SIGKILL)
    finally:
        process.wait(timeout=60)
    kept = sorted(p.name for p in blocks.glob("*.json"))
    assert kept and not (tmp_path / "run.results.json").exists()
    again = _evaluate(dom_files, tmp_path, "-o", "run.results.json")
    assert again.returncode == 0, again.stderr
    text = " ".join(again.stderr.split())
    assert f"{len(kept)} of 3 blocks" in text and "kept from an earlier run" in text
    assert _results(tmp_path) == _results(serial)
    assert not blocks.exists()


def test_workers_options_are_checked_first(dom_files: list[str], tmp_path: Path) -> None:
    bad: list[tuple[list[str], str]] = [
        (["--workers", "0"], "--workers must be at least 1"),
        (["--executor", "dask"], "--executor 'dask'"),
        (["--ray-address", "head:6379"], "--ray-address needs --executor ray"),
    ]
    for extra, message in bad:
        run = _evaluate(dom_files, tmp_path, *extra, "-o", "run.results.json")
        assert run.returncode != 0 and message in run.stderr and "Traceback" not in run.stderr
        assert not (tmp_path / "run.results.json").exists()
