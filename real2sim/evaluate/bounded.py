"""SR denominators the paper could have computed instead of the exact optimum.

The paper finds ``|O*|`` "by brute force, simulating all possible trajectories from r over T
timesteps": about ``10^20`` trajectories per start at T = 30, which no one runs. Two bounded
searches it could have run instead, each a lower bound on ``|O*|`` (so SR against them is
higher than against the exact optimum):

* ``walks:N``: the best of ``N`` uniformly random walks (the moves every agent has), seeded
  by (start, episode);
* ``horizon:H``: exhaustive search over ``H`` timesteps at a time: the walk that finds the most
  new objects in the next ``H`` steps is taken whole, then the next ``H`` from where it ended,
  until T (``H >= T - 1`` is the exact optimum).

``sr_against`` scores an agent's records against such a denominator (capped at 1, since an agent
may beat a bounded search); the benchmark compares the Random and Oracle rows this gives with
the paper's.
"""

from __future__ import annotations

import random
from collections.abc import Mapping, Sequence
from typing import Any

from real2sim.errors import InputError
from real2sim.evaluate.task import Episode


def parse(spec: str) -> tuple[str, int]:
    """``"walks:1000"`` -> ("walks", 1000); ``"horizon:6"`` -> ("horizon", 6)."""
    kind, _, count = spec.partition(":")
    if kind not in ("walks", "horizon") or not count.isdigit() or int(count) < 1:
        raise InputError(
            f"bounded search {spec[:40]!r}: use walks:N (best of N random walks) or horizon:H "
            "(exhaustive over H timesteps at a time), N and H at least 1."
        )
    return kind, int(count)


def best_found(episode: Episode, start: str, spec: str, no_stay: bool = False) -> int:
    """The objects the bounded search ``spec`` finds in ``episode`` from ``start``."""
    kind, count = parse(spec)
    if kind == "walks":
        return best_of_walks(episode, start, count, no_stay)
    return receding_horizon(episode, start, count, no_stay)


def best_of_walks(episode: Episode, start: str, walks: int, no_stay: bool = False) -> int:
    """The most objects any of ``walks`` random walks finds (seeded by start and episode)."""
    dom = episode.dom
    succ, masks = dom.successors(no_stay), episode.masks
    r = dom.node_index(start)
    rng = random.Random(f"walks:{start}:{episode.number}")
    best = 0
    for _ in range(walks):
        v, found = r, masks[0][r]
        for t in range(1, episode.steps):
            moves = succ[v]
            if not moves:
                break
            v = moves[rng.randrange(len(moves))]
            found |= masks[t][v]
        best = max(best, found.bit_count())
    return best


def receding_horizon(episode: Episode, start: str, horizon: int, no_stay: bool = False) -> int:
    """Exhaustive search over ``horizon`` timesteps at a time (module docstring)."""
    dom = episode.dom
    succ, masks = dom.successors(no_stay), episode.masks
    v = dom.node_index(start)
    found = masks[0][v]
    t = 0
    while t < episode.steps - 1:
        block = min(horizon, episode.steps - 1 - t)
        v, found = _best_block(succ, masks, t, v, found, block)
        t += block
    return found.bit_count()


def _best_block(
    succ: Sequence[Sequence[int]],
    masks: Sequence[Sequence[int]],
    t: int,
    v: int,
    found: int,
    steps: int,
) -> tuple[int, int]:
    """The end node and objects found of the best walk of ``steps`` moves from (t, v): every
    walk, with walks meeting at a node with the same objects found merged (they have the same
    future), ties to the lowest node and then the smallest bitset."""
    layer: dict[tuple[int, int], None] = {(v, found): None}
    for s in range(t + 1, t + steps + 1):
        here = masks[s]
        layer = {(u, bits | here[u]): None for node, bits in layer for u in succ[node]}
        if not layer:
            return v, found
    end, bits = max(layer, key=lambda state: (state[1].bit_count(), -state[0], -state[1]))
    return end, bits


def sr_against(
    records: Sequence[Mapping[str, Any]], denominators: Mapping[tuple[Any, ...], int]
) -> float | None:
    """Mean SR (percent) of ``records`` against ``denominators[(graph, scenario, start,
    episode)]``, each episode's SR capped at 1 (1 when the denominator is 0)."""
    values = []
    for record in records:
        key = (record["graph"], record["scenario"], record["start"], record["episode"])
        bound = denominators[key]
        values.append(1.0 if bound == 0 else min(1.0, record["found"] / bound))
    return 100.0 * sum(values) / len(values) if values else None
