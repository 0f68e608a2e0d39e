"""Where the units of a work plan run: in this process, on N local processes, or as Ray tasks.

A unit (:class:`Unit`) is a module-level function and its arguments, both picklable, whose
result depends on its arguments only; so whichever executor runs the units, the same results
come back, and the driver assembles them in the plan's order (never in the order they finish).

- :class:`InProcess` runs the units one after another in this process (``--workers 1``).
- :class:`LocalProcesses` runs them on ``workers`` processes of this machine (``--workers N``),
  started with ``spawn`` (a fork of a process holding torch threads can deadlock).
- :class:`RayExecutor` runs them as Ray tasks (``--executor ray``) on the cluster at
  ``address`` (``ray start --head`` printed it), or on a local Ray instance when no address is
  given. Ray is an optional extra: ``pip install 'real2sim[ray]'``.

A unit that raises is tried again, up to ``retries`` more times (Ray's own ``max_retries`` for
Ray; a resubmission for local processes, also after a worker process died); what finished is
kept, so a lost worker loses only the units it was running. A unit that still fails ends the
run with its error. ``on_done(done, total)`` is called as units finish, across workers.

Tests inject a failure with :data:`FAIL_ONCE_VARIABLE`: when it names a file that does not
exist yet, the first unit to start creates it and raises, once (any process, any machine that
sees the file).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from real2sim.errors import InputError, ModelUnavailable, Real2SimError
from real2sim.strict_json import cut

EXECUTORS: tuple[str, ...] = ("local", "ray")
"""``--executor``: local (this machine: ``--workers`` processes) or ray."""
DEFAULT_RETRIES = 2
"""Attempts after the first for a unit that raised (or whose worker died)."""
FAIL_ONCE_VARIABLE = "REAL2SIM_TEST_FAIL_ONCE"
RAY_HINT = "pip install 'real2sim[ray]'"

Done = Callable[[int, int], None]


@dataclass(frozen=True)
class Unit:
    """One independent piece of work: ``function(*arguments)``, named ``label`` in messages."""

    function: Callable[..., Any]
    arguments: tuple[Any, ...]
    label: str


class UnitFailed(Real2SimError):
    """A unit failed on every attempt (its own error, when it is a real2sim one, passes as is)."""


def run_unit(
    function: Callable[..., Any], arguments: tuple[Any, ...], label: str, marker: str | None
) -> Any:
    """What a worker runs: the test hook (module docstring; ``marker`` is read from the
    driver's environment, which a worker's may not be), then the unit."""
    if marker:
        try:
            with open(marker, "x", encoding="utf-8") as handle:
                handle.write(label)
        except FileExistsError:
            pass
        else:
            raise RuntimeError(f"injected failure of {label} ({FAIL_ONCE_VARIABLE})")
    return function(*arguments)


def _marker() -> str | None:
    return os.environ.get(FAIL_ONCE_VARIABLE) or None


def _call(unit: Unit) -> tuple[Any, ...]:
    """``run_unit``'s arguments for ``unit``."""
    return unit.function, unit.arguments, unit.label, _marker()


def _failure(unit: Unit, problem: BaseException, attempts: int) -> Real2SimError:
    if isinstance(problem, Real2SimError):
        return problem
    return UnitFailed(
        f"{unit.label} failed {attempts} time(s): {type(problem).__name__}: "
        f"{cut(str(problem))}. Run again to retry (finished units are kept)."
    )


class _Executor:
    """What every executor has: a name for messages, its retries, run() and close()."""

    name = "executor"

    def __init__(self, retries: int = DEFAULT_RETRIES) -> None:
        self.retries = retries

    def close(self) -> None:
        """Let go of what the executor started (nothing, unless it started Ray)."""


class InProcess(_Executor):
    """Every unit in this process, in order (the serial run)."""

    name = "serial"

    def run(
        self,
        units: Sequence[Unit],
        on_result: Callable[[int, Any], None],
        on_done: Done | None = None,
    ) -> None:
        for index, unit in enumerate(units):
            for attempt in range(self.retries + 1):
                try:
                    result = run_unit(unit.function, unit.arguments, unit.label, _marker())
                    break
                except Real2SimError:
                    raise  # a refusal with its own message: trying again would not help
                except Exception as problem:
                    if attempt == self.retries:
                        raise _failure(unit, problem, attempt + 1) from problem
            on_result(index, result)
            if on_done is not None:
                on_done(index + 1, len(units))


class LocalProcesses(_Executor):
    """``workers`` spawned processes of this machine."""

    name = "local processes"

    def __init__(self, workers: int, retries: int = DEFAULT_RETRIES) -> None:
        super().__init__(retries)
        self.workers = workers

    def run(
        self,
        units: Sequence[Unit],
        on_result: Callable[[int, Any], None],
        on_done: Done | None = None,
    ) -> None:
        import multiprocessing
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool

        context = multiprocessing.get_context("spawn")
        attempts = dict.fromkeys(range(len(units)), 0)
        waiting = list(range(len(units)))
        done = 0
        while waiting:
            with ProcessPoolExecutor(self.workers, mp_context=context) as pool:
                running = {pool.submit(run_unit, *_call(units[i])): i for i in waiting}
                waiting = []
                broken = False
                while running:
                    finished, _ = wait(running, return_when=FIRST_COMPLETED)
                    for future in finished:
                        index = running.pop(future)
                        attempts[index] += 1
                        try:
                            result = future.result()
                        except BrokenProcessPool as problem:
                            broken = True
                            self._again(units[index], index, attempts, problem, waiting)
                            continue
                        except Real2SimError:
                            raise
                        except Exception as problem:
                            if broken:  # the pool cannot take a resubmission: next round
                                self._again(units[index], index, attempts, problem, waiting)
                                continue
                            self._again(units[index], index, attempts, problem, [])
                            running[pool.submit(run_unit, *_call(units[index]))] = index
                            continue
                        done += 1
                        on_result(index, result)
                        if on_done is not None:
                            on_done(done, len(units))

    def _again(
        self,
        unit: Unit,
        index: int,
        attempts: dict[int, int],
        problem: BaseException,
        queue: list[int],
    ) -> None:
        """Queue ``index`` for another attempt, or end the run when it has had them all."""
        if attempts[index] > self.retries:
            raise _failure(unit, problem, attempts[index]) from problem
        queue.append(index)


class RayExecutor(_Executor):
    """Ray tasks on the cluster at ``address`` (or a local instance of ``workers`` CPUs)."""

    name = "ray"

    def __init__(
        self, address: str | None, workers: int | None, retries: int = DEFAULT_RETRIES
    ) -> None:
        super().__init__(retries)
        self.ray = ray_module()
        self.address = address
        self._started = False
        if not self.ray.is_initialized():
            options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if address:
                options["address"] = address
            elif workers:
                options["num_cpus"] = workers
            try:
                self.ray.init(**options)
            except Exception as problem:  # Ray raises ConnectionError, RuntimeError, ...
                where = f"the Ray cluster at {cut(address, 120)}" if address else "a local Ray"
                raise ModelUnavailable(
                    f"could not start or reach {where}: {type(problem).__name__}: "
                    f"{cut(str(problem))}. Start it with `ray start --head` and give the "
                    "address it prints with --ray-address, or leave --ray-address out for a "
                    "local instance."
                ) from None
            self._started = True
        self._remote = self.ray.remote(max_retries=retries, retry_exceptions=True)(run_unit)

    def run(
        self,
        units: Sequence[Unit],
        on_result: Callable[[int, Any], None],
        on_done: Done | None = None,
    ) -> None:
        ray = self.ray
        pending = {self._remote.remote(*_call(unit)): index for index, unit in enumerate(units)}
        done = 0
        while pending:
            finished, _ = ray.wait(list(pending), num_returns=1)
            for reference in finished:
                index = pending.pop(reference)
                try:
                    result = ray.get(reference)
                except Exception as problem:
                    cause = getattr(problem, "cause", None)
                    if isinstance(cause, Real2SimError):
                        raise cause from None
                    raise _failure(units[index], cause or problem, self.retries + 1) from None
                done += 1
                on_result(index, result)
                if on_done is not None:
                    on_done(done, len(units))

    def close(self) -> None:
        if self._started:
            self.ray.shutdown()
            self._started = False


Executor = InProcess | LocalProcesses | RayExecutor


def ray_module() -> Any:
    """``ray``, or ModelUnavailable saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ModelUnavailable(
            f"--executor ray needs Ray, which is not installed: {RAY_HINT}."
        ) from None
    return ray


def check(executor: str, workers: int, address: str | None) -> None:
    """The options' own rules, before anything runs."""
    if executor not in EXECUTORS:
        raise InputError(f"--executor {cut(executor, 40)!r}: use one of {', '.join(EXECUTORS)}.")
    if workers < 1:
        raise InputError(f"--workers must be at least 1, got {workers}.")
    if address and executor != "ray":
        raise InputError("--ray-address needs --executor ray.")


def make_executor(
    executor: str = "local",
    workers: int = 1,
    address: str | None = None,
    retries: int = DEFAULT_RETRIES,
) -> Executor:
    """The executor the options ask for (module docstring)."""
    check(executor, workers, address)
    if executor == "ray":
        return RayExecutor(address, workers if workers > 1 else None, retries)
    if workers > 1:
        return LocalProcesses(workers, retries)
    return InProcess(retries)
