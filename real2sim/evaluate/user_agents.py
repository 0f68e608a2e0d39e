"""A user's own agent: loading it, and running each of its calls in a thread with a deadline, so
an exception, a ``sys.exit()`` or a hang is reported as that agent's failure (AgentError).

Why a thread: the agent is the user's code, inside real2sim's process. Each call (loading it,
``start_trial``, ``reset``, ``act``, ``finish``) is handed to one worker thread per agent, and
the evaluation waits at most ``timeout`` seconds for the answer. A call that does not return in
time is sent an exception (which stops a Python loop at once) and the run ends with an
AgentError naming the agent; the worker is a daemon thread, so even an agent stuck in C code
cannot keep ``real2sim evaluate`` from exiting. Handing a call over costs about 30 microseconds.

The default time-out, :data:`DEFAULT_AGENT_TIMEOUT` (60 s per call), is far above what an honest
move takes (the built-in agents need well under a millisecond, a policy a few milliseconds, an
agent that asks a local model a few seconds) and short enough that a hung run ends within a
minute; it is per call, so it does not depend on T. ``timeout=0`` means no limit (the calls
then run in the caller's thread, exceptions still reported as the agent's).
"""

from __future__ import annotations

import math
import queue
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

from real2sim.errors import AgentError, InputError, Real2SimError
from real2sim.evaluate.agents import Agent, Observation
from real2sim.strict_json import cut

if TYPE_CHECKING:
    from real2sim.evaluate.task import DomView

DEFAULT_AGENT_TIMEOUT = 60.0
"""Seconds one call of a user's agent may take (``--agent-timeout``; 0: no limit)."""

_OK, _RAISED, _LATE = "ok", "raised", "late"


def check_timeout(timeout: float) -> float:
    """``timeout`` if it is a number of seconds >= 0, else InputError naming the option."""
    if not math.isfinite(timeout) or timeout < 0:
        raise InputError(
            f"--agent-timeout must be a number of seconds >= 0 (0: no limit), got {timeout}."
        )
    return float(timeout)


class _Worker:
    """A daemon thread running the calls it is given, one at a time."""

    def __init__(self, name: str) -> None:
        self._requests: queue.SimpleQueue[tuple[Callable[..., Any], tuple[Any, ...]] | None] = (
            queue.SimpleQueue()
        )
        self._replies: queue.SimpleQueue[tuple[str, Any]] = queue.SimpleQueue()
        self._stopped = False
        self._thread = threading.Thread(target=self._serve, name=f"agent {name}", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        try:
            while not self._stopped:
                request = self._requests.get()
                if request is None:
                    return
                function, arguments = request
                try:
                    reply = (_OK, function(*arguments))
                except BaseException as problem:  # SystemExit too: the agent's, reported
                    reply = (_RAISED, problem)
                self._replies.put(reply)
        except BaseException:  # the exception sent to stop a late call may land here
            return

    def call(self, function: Callable[..., Any], arguments: tuple[Any, ...], timeout: float) -> Any:
        """(status, value): the call's result, its exception, or _LATE after ``timeout``."""
        self._requests.put((function, arguments))
        try:
            return self._replies.get(timeout=timeout)
        except queue.Empty:
            self.stop(interrupt=True)
            return _LATE, None

    def stop(self, interrupt: bool = False) -> None:
        """End the thread: after its current call, or (``interrupt``) by raising in it now."""
        self._stopped = True
        self._requests.put(None)
        ident = self._thread.ident
        if interrupt and ident is not None and self._thread.is_alive():
            import ctypes

            ctypes.pythonapi.PyThreadState_SetAsyncExc(
                ctypes.c_ulong(ident), ctypes.py_object(SystemExit)
            )


class GuardedAgent(Agent):
    """A user's agent whose calls run in a worker thread with a deadline (module docstring)."""

    def __init__(self, agent: Any, timeout: float = DEFAULT_AGENT_TIMEOUT) -> None:
        self.agent = agent
        self.name = str(agent.name)
        self.privileged = bool(getattr(agent, "privileged", False))
        self.timeout = check_timeout(timeout)
        self._worker: _Worker | None = None
        self._failure: AgentError | None = None
        self._where = ""

    def start_trial(self, dom: DomView, start: str) -> None:
        self._where = f"trial from start {cut(start, 60)!r}"
        self._call("start_trial", dom, start)

    def reset(self, dom: DomView, episode: int, start: str) -> None:
        self._where = f"episode {episode} from start {cut(start, 60)!r}"
        self._call("reset", dom, episode, start)

    def act(self, observation: Observation) -> str:
        return cast("str", self._call("act", observation, when=f"timestep {observation.t}, "))

    def finish(self, observation: Observation) -> None:
        self._call("finish", observation)

    def close(self) -> None:
        """Stop the worker thread (a later call starts a new one)."""
        if self._worker is not None:
            self._worker.stop()
            self._worker = None

    def _call(self, method: str, *arguments: Any, when: str = "") -> Any:
        if self._failure is not None:
            raise self._failure
        function = getattr(self.agent, method)
        where = f"{method}() at {when}{self._where}" if self._where else f"{method}()"
        if not self.timeout:
            try:
                return function(*arguments)
            except (Exception, SystemExit) as problem:
                if self._reports_its_own(problem):
                    raise
                raise self._failed(where, problem) from problem
        if self._worker is None:
            self._worker = _Worker(self.name)
        status, value = self._worker.call(function, arguments, self.timeout)
        if status == _OK:
            return value
        if status == _LATE:
            self._worker = None
            self._failure = AgentError(
                f"agent {cut(self.name, 60)!r} did not return from {where} within "
                f"{self.timeout:g} s and was stopped; fix the agent, or give it more time with "
                "--agent-timeout SECONDS (0: no limit)."
            )
            raise self._failure
        if isinstance(value, KeyboardInterrupt) or self._reports_its_own(value):
            raise value
        raise self._failed(where, value) from value

    def _reports_its_own(self, problem: BaseException) -> bool:
        """A built-in agent that says what went wrong itself (e.g. the LLM agents' endpoint
        errors, which name the URL and what to do): its real2sim error passes unchanged."""
        return isinstance(problem, Real2SimError) and bool(
            getattr(self.agent, "reports_own_errors", False)
        )

    def _failed(self, where: str, problem: BaseException) -> AgentError:
        name = cut(self.name, 60)
        if isinstance(problem, SystemExit):
            return AgentError(
                f"agent {name!r} called sys.exit({cut(repr(problem.code), 40)}) in {where}; an "
                "agent returns a move, it does not end the run. Nothing was written."
            )
        return AgentError(
            f"agent {name!r} failed in {where}: {type(problem).__name__}: "
            f"{cut(str(problem))}. Fix the agent (-v shows its traceback)."
        )


def guarded(agent: Any, timeout: float) -> GuardedAgent:
    """``agent`` with its calls guarded (an agent already guarded keeps its own time-out)."""
    return agent if isinstance(agent, GuardedAgent) else GuardedAgent(agent, timeout)


def load_user_agent(spec: str, seed: int = 0, timeout: float = DEFAULT_AGENT_TIMEOUT) -> Agent:
    """Your own agent from ``module.path:Factory`` or ``path/to/file.py:Factory``, guarded.

    ``Factory`` is a class or function returning an agent; it is called with ``seed=seed`` when it
    accepts that, else with no arguments. The agent needs ``act``; ``start_trial``, ``reset`` and
    ``finish`` are optional (the :class:`Agent` defaults do nothing). Importing and the factory
    call have the same time-out as each later call.
    """
    target, _, attribute = spec.strip().rpartition(":")
    shown = cut(spec, 120)
    if not target or not attribute:
        raise InputError(f"agent {shown!r}: give your agent as module:Factory or file.py:Factory.")
    check_timeout(timeout)
    worker = _Worker(attribute) if timeout else None
    try:
        module = _in_worker(worker, timeout, shown, f"importing {target}", _import, shown, target)
        factory = getattr(module, attribute, None)
        if not callable(factory):
            raise InputError(f"agent {shown!r}: {target} has no class or function {attribute!r}.")
        agent = _in_worker(worker, timeout, shown, f"{attribute}()", _make, factory, seed)
    finally:
        if worker is not None:
            worker.stop()
    if not callable(getattr(agent, "act", None)):
        raise InputError(f"agent {shown!r}: {attribute}() returned an object without act().")
    for method in ("start_trial", "reset", "finish"):
        if not hasattr(agent, method):
            setattr(agent, method, getattr(Agent(), method))
    if not isinstance(getattr(agent, "name", None), str) or not agent.name:
        agent.name = attribute
    return GuardedAgent(agent, timeout)


def _in_worker(
    worker: _Worker | None, timeout: float, spec: str, what: str, function: Callable[..., Any],
    *arguments: Any,
) -> Any:  # fmt: skip
    """``function(*arguments)`` for loading an agent, in the worker when there is one; every way
    it fails is an InputError naming the agent and what failed."""
    if worker is None:
        try:
            return function(*arguments)
        except InputError:
            raise
        except (Exception, SystemExit) as problem:
            raise _load_failure(spec, what, problem) from problem
    status, value = worker.call(function, arguments, timeout)
    if status == _OK:
        return value
    if status == _LATE:
        raise InputError(
            f"agent {spec!r}: {what} did not finish within {timeout:g} s and was stopped; "
            "fix it, or give it more time with --agent-timeout SECONDS (0: no limit)."
        )
    if isinstance(value, (InputError, KeyboardInterrupt)):
        raise value
    raise _load_failure(spec, what, value) from value


def _load_failure(spec: str, what: str, problem: BaseException) -> InputError:
    if isinstance(problem, SystemExit):
        return InputError(
            f"agent {spec!r}: {what} called sys.exit({cut(repr(problem.code), 40)}); an agent "
            "must not end the run."
        )
    return InputError(
        f"agent {spec!r}: {what} failed ({type(problem).__name__}: {cut(str(problem))})."
    )


def _import(spec: str, target: str) -> Any:
    import importlib
    import importlib.util
    from pathlib import Path

    if not target.endswith(".py"):
        return importlib.import_module(target)
    path = Path(target)
    if not path.is_file():
        raise InputError(f"agent {spec!r}: {cut(str(path))} is not a file.")
    module_spec = importlib.util.spec_from_file_location(f"real2sim_user_{path.stem}", path)
    if module_spec is None or module_spec.loader is None:
        raise InputError(f"agent {spec!r}: cannot load {cut(str(path))} as Python.")
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    return module


def _make(factory: Callable[..., Any], seed: int) -> Any:
    import inspect

    try:
        accepts_seed = "seed" in inspect.signature(factory).parameters
    except (TypeError, ValueError):
        accepts_seed = False
    return factory(seed=seed) if accepts_seed else factory()
