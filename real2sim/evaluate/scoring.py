"""Scoring one DOM: every agent on every (start, episode), against the exact optimum, with both
TA readings; the records of a run and what the scoring cost."""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from real2sim.evaluate import metrics
from real2sim.evaluate.agents import Agent, run_episode
from real2sim.evaluate.aggregate import per_solve_ms
from real2sim.evaluate.optimum import Alignment, EpisodeSearch, Optimum
from real2sim.evaluate.set_alignment import SetAlignment, set_alignment
from real2sim.evaluate.task import DomView

TA_READINGS: tuple[str, ...] = ("time", "set")
"""``--ta``: which reading of TA the table shows (records hold both)."""


@dataclass
class Timing:
    optimum_seconds: float = 0.0
    optimum_solves: int = 0
    alignment_seconds: float = 0.0
    alignment_solves: int = 0
    set_alignment_seconds: float = 0.0
    set_alignment_solves: int = 0
    set_alignment_inexact: int = 0


class Scoring:
    """The records of one run, its training entries and what the scoring cost.

    ``episodes`` is E (each DOM's first E are scored); ``ta`` the reading each record's ``ta``
    holds (``ta_time`` and ``ta_set`` are both there, ``ta_set`` null when ``ta_set`` is False);
    ``no_stay`` the move rule of the agents
    and of the optimum alike.
    """

    def __init__(
        self,
        names: Sequence[str],
        *,
        episodes: int,
        no_stay: bool,
        ta: str,
        keep_trajectories: bool,
        ta_set: bool = True,
        total: int,
        progress: Callable[[int, int], None] | None,
    ) -> None:
        self.names = list(names)
        self.episodes = episodes
        self.no_stay = no_stay
        self.ta = ta
        self.ta_set = ta_set or ta == "set"
        self.keep_trajectories = keep_trajectories
        self.total = total
        self.progress = progress
        self.done = 0
        self.timing = Timing()
        self.agent_seconds: dict[str, float] = defaultdict(float)
        self.records: list[dict[str, Any]] = []
        self.training: list[dict[str, Any]] = []
        self.alignment_cache: dict[tuple[Any, ...], tuple[Alignment, SetAlignment | None]] = {}
        if progress is not None:
            progress(0, total)  # the bar shows its total while policies train

    def scenario(
        self, graph: int, scenario: str, view: DomView, starts: Sequence[str], agents: list[Agent]
    ) -> None:
        """Every agent on every (start, episode) of one DOM, scored against the optimum."""
        searches = [EpisodeSearch(view.episode(e), self.no_stay) for e in range(self.episodes)]
        optimum_cache: dict[tuple[Any, str], Optimum] = {}
        self.alignment_cache = {}
        for start in starts:
            for agent in agents:
                agent.start_trial(view, start)
            for search in searches:
                key = (search.episode.positions, start)
                optimum = optimum_cache.get(key)
                if optimum is None:
                    began = time.perf_counter()
                    optimum = search.optimum(start)
                    self.timing.optimum_seconds += time.perf_counter() - began
                    self.timing.optimum_solves += 1
                    optimum_cache[key] = optimum
                for name, agent in zip(self.names, agents, strict=True):
                    self._episode(graph, scenario, search, start, optimum, name, agent)
            for search in searches:
                search.clear_cache()

    def _episode(
        self, graph: int, scenario: str, search: EpisodeSearch, start: str, optimum: Optimum,
        name: str, agent: Agent,
    ) -> None:  # fmt: skip
        episode = search.episode
        began = time.perf_counter()
        outcome = run_episode(agent, episode, start, self.no_stay)
        self.agent_seconds[name] += time.perf_counter() - began
        alignment, by_set = self._alignments(search, start, optimum, outcome.trajectory)
        ta_time = alignment.agreement / episode.steps
        record: dict[str, Any] = {
            "graph": graph,
            "scenario": scenario,
            "agent": name,
            "start": start,
            "episode": episode.number,
            "found": outcome.found,
            "optimum": optimum.value,
            "agreement": alignment.agreement,
            "sr": metrics.success_rate(outcome.found, optimum.value),
            "ta": ta_time if self.ta == "time" or by_set is None else by_set.ta,
            "ta_time": ta_time,
            "ta_set": None if by_set is None else by_set.ta,
            "ttf": metrics.time_to_find(outcome.found_per_step),
        }
        if self.keep_trajectories:
            record["trajectory"] = list(outcome.trajectory)
            record["optimal"] = list(optimum.trajectory)
            record["aligned_optimal"] = list(alignment.trajectory)
            if by_set is not None:
                record["set_aligned_optimal"] = list(by_set.trajectory)
        self.records.append(record)
        self.done += 1
        if self.progress is not None:
            self.progress(self.done, self.total)

    def _alignments(
        self, search: EpisodeSearch, start: str, optimum: Optimum, trajectory: Sequence[str]
    ) -> tuple[Alignment, SetAlignment | None]:
        """Both TA readings of ``trajectory`` (the node-set one None when not asked for), exact
        (cached: agents often repeat a walk)."""
        key = (search.episode.positions, start, tuple(trajectory))
        cached = self.alignment_cache.get(key)
        if cached is not None:
            return cached
        timing = self.timing
        began = time.perf_counter()
        alignment = search.alignment(optimum, trajectory)
        timing.alignment_seconds += time.perf_counter() - began
        timing.alignment_solves += 1
        by_set = None
        if self.ta_set:
            began = time.perf_counter()
            by_set = set_alignment(search, optimum, trajectory, [alignment.trajectory])
            timing.set_alignment_seconds += time.perf_counter() - began
            timing.set_alignment_solves += 1
            timing.set_alignment_inexact += not by_set.exact
        self.alignment_cache[key] = (alignment, by_set)
        return alignment, by_set

    def timing_entry(self) -> dict[str, Any]:
        timing = self.timing
        return {
            "optimum_solves": timing.optimum_solves,
            "optimum_seconds": round(timing.optimum_seconds, 3),
            "optimum_ms_per_solve": per_solve_ms(timing.optimum_seconds, timing.optimum_solves),
            "alignment_solves": timing.alignment_solves,
            "alignment_seconds": round(timing.alignment_seconds, 3),
            "alignment_ms_per_solve": per_solve_ms(
                timing.alignment_seconds, timing.alignment_solves
            ),
            "set_alignment_solves": timing.set_alignment_solves,
            "set_alignment_seconds": round(timing.set_alignment_seconds, 3),
            "set_alignment_ms_per_solve": per_solve_ms(
                timing.set_alignment_seconds, timing.set_alignment_solves
            ),
            "agent_seconds": {name: round(self.agent_seconds[name], 3) for name in self.names},
        }

    def inexact_warning(self) -> list[str]:
        """A warning when some set-TA solves ran out of budget (their ta_set is a lower bound)."""
        count = self.timing.set_alignment_inexact
        if not count:
            return []
        return [
            f"{count} of {self.timing.set_alignment_solves} exact node-set TA solves (ta_set) "
            "reached their budget: those ta_set values are lower bounds (ta_time is exact)."
        ]
