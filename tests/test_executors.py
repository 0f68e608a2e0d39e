"""The executors of the evaluation's work plan: the same results in the plan's order in this
process, on local processes and on a real local Ray instance; a unit that fails once is tried
again; a unit whose worker dies every time ends the run with one clear error, after the units
that finished were kept."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest

from real2sim import documents
from real2sim.errors import InputError, Real2SimError
from real2sim.evaluate import executors
from real2sim.evaluate.executors import FAIL_ONCE_VARIABLE, Unit

# Module-level functions of real2sim, so that spawned processes and Ray workers import them.
UNITS = [Unit(documents.sha256_json, ({"unit": i},), f"unit {i}") for i in range(5)]
EXPECTED = [documents.sha256_json({"unit": i}) for i in range(5)]


def _run(executor: Any, units: list[Unit]) -> dict[int, Any]:
    results: dict[int, Any] = {}
    progress: list[tuple[int, int]] = []
    try:
        executor.run(units, results.__setitem__, lambda done, total: progress.append((done, total)))
    finally:
        executor.close()
    assert progress[-1] == (len(units), len(units))
    return results


@pytest.fixture
def fail_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    marker = tmp_path / "failed-once"
    monkeypatch.setenv(FAIL_ONCE_VARIABLE, str(marker))
    return marker


@pytest.mark.parametrize("workers", [1, 2])
def test_local_executors_give_the_results_in_plan_order_and_retry_a_failure(
    workers: int, fail_once: Path
) -> None:
    results = _run(executors.make_executor("local", workers), UNITS)
    assert [results[i] for i in range(len(UNITS))] == EXPECTED
    assert fail_once.read_text(encoding="utf-8").startswith("unit ")  # one unit failed once


def test_ray_executor_on_a_local_instance_gives_the_same_results(fail_once: Path) -> None:
    pytest.importorskip("ray", reason="needs real2sim[ray]")
    results = _run(executors.make_executor("ray", 2), UNITS)
    assert [results[i] for i in range(len(UNITS))] == EXPECTED
    assert fail_once.is_file()  # the failure was injected in a Ray worker and retried


def test_a_unit_whose_worker_dies_every_time_is_one_error_after_the_others_were_kept() -> None:
    dying = Unit(os._exit, (3,), "the dying unit")
    results: dict[int, Any] = {}
    executor = executors.LocalProcesses(1, retries=1)  # one worker: the units run in order
    with pytest.raises(Real2SimError, match=r"the dying unit failed 2 time\(s\)"):
        executor.run([*UNITS[:2], dying], results.__setitem__)
    assert results == {0: EXPECTED[0], 1: EXPECTED[1]}


def test_a_real2sim_error_in_a_unit_is_not_retried_and_passes_unchanged(tmp_path: Path) -> None:
    unreadable = Unit(documents.read_document, (str(tmp_path / "missing.json"),), "reading")
    for workers in (1, 2):
        with pytest.raises(Real2SimError, match=r"missing\.json"):
            executors.make_executor("local", workers).run([unreadable], lambda i, r: None)


def test_the_options_are_checked_before_anything_runs() -> None:
    with pytest.raises(InputError, match="--workers must be at least 1"):
        executors.make_executor("local", 0)
    with pytest.raises(InputError, match="--executor 'dask'"):
        executors.make_executor("dask", 1)
    with pytest.raises(InputError, match="--ray-address needs --executor ray"):
        executors.make_executor("local", 2, "ray://head:10001")
