"""The counts ``evaluate`` accepts, checked before anything is derived, trained or scored.

An evaluation's size is known from the options and the given DOMs alone: per graph, ``agents x
scenarios (the static baseline + each dynamic one) x starts x episodes`` scored episodes, with
``starts`` at most the graph's nodes. A request over a limit is refused at once with that
estimate, before the static baseline is derived (which alone costs ``episodes`` DOM episodes).
"""

from __future__ import annotations

from collections.abc import Sequence

from real2sim.errors import InputError
from real2sim.strict_json import cut

MAX_SCORED_EPISODES = 200_000
"""Agent episodes one run may score, summed over graphs: five times the paper's full table
(40,000 on its ten scans). Each is a record in memory (about 1 KB) and in the results file
(about 250 bytes) and needs an exact TA solve (about 0.1 s on the paper's scans), so the limit
keeps a run within a few hundred MB and hours rather than days."""

MAX_TRAIN_STEPS = 10_000_000
"""MaskablePPO steps per learned policy: 200 times the default (about 3 hours per policy on a
2-core machine, where 50,000 steps take about 50 s)."""


def check_options(*, starts: int, episodes: int, train_steps: int, learning: bool) -> None:
    """The counts that are wrong whatever the DOMs are."""
    if starts < 1:
        raise InputError(f"--starts must be at least 1, got {cut(str(starts))}.")
    if episodes < 1:
        raise InputError(f"--episodes must be at least 1, got {cut(str(episodes))}.")
    if learning and not 1 <= train_steps <= MAX_TRAIN_STEPS:
        raise InputError(
            f"--train-steps must be between 1 and {MAX_TRAIN_STEPS:,} per policy, got "
            f"{cut(str(train_steps))}."
        )


def scored_episodes(
    graphs: Sequence[tuple[int, int]], *, agents: int, starts: int, episodes: int
) -> int:
    """The episodes a run scores; ``graphs`` holds (scenarios, nodes) per graph."""
    return sum(scenarios * min(starts, nodes) * episodes * agents for scenarios, nodes in graphs)


def check_work(
    graphs: Sequence[tuple[int, int]], *, agents: int, starts: int, episodes: int
) -> int:
    """The estimate of :func:`scored_episodes`; InputError with it when over the limit."""
    total = scored_episodes(graphs, agents=agents, starts=starts, episodes=episodes)
    if total <= MAX_SCORED_EPISODES:
        return total
    if len(graphs) == 1:
        scenarios, nodes = graphs[0]
        formula = (
            f"{agents} agents x {scenarios} scenarios x {min(starts, nodes)} starts x "
            f"{cut(str(episodes))} episodes"
        )
    else:
        formula = f"agents x scenarios x starts x episodes, over {len(graphs)} graphs"
    raise InputError(
        f"--episodes {cut(str(episodes))}, --starts {cut(str(starts))}: evaluate would score "
        f"{cut(f'{total:,}')} episodes ({formula}), more than its limit of "
        f"{MAX_SCORED_EPISODES:,} (docs/evaluate.md, Limits); ask for fewer episodes, starts "
        "or agents, or split the run (protocol.merge_results pools the results)."
    )
