"""TA read as node-set overlap, exactly: ``max over tau* in Pi* of |set(tau) & set(tau*)| /
|set(tau*)|``, the other plausible reading of the paper's ``max |tau_pi ∩ tau_pi*|``.

The timestep reading (``ta_time``, :meth:`EpisodeSearch.alignment`) counts the timesteps at
which an optimal trajectory is where the agent is; this one counts the *nodes* the two share,
as a share of the optimal trajectory's distinct nodes, whenever each was there.

Exact search: a depth-first branch and bound over the optimal trajectories only (the suffix
sets of :class:`~real2sim.evaluate.optimum.EpisodeSearch` say exactly whether a prefix can still
end in one). A prefix has visited ``a`` of the agent's nodes and ``o`` others; every
continuation adds at most ``k`` agent nodes (those not yet visited that some optimal
continuation can still reach, at most one per remaining step) and no fewer others, so
``(a + k) / (a + o + k)`` bounds what it can reach and prunes it against the best found. Of
two prefixes at the same (timestep, node), one that has visited a superset of the other's agent
nodes and a subset of its other nodes, and found objects at least as good (the optimum's
dominance, ``d >= d' + |L' - L|``), is at least as good in every continuation, so the other is
dropped. The search starts from the best of the
candidate optimal trajectories given (the one TA-by-timestep aligned), so it mostly proves.

The problem contains longest-path questions (NP-hard in general); a budget of expansions
keeps a pathological episode from running for hours: past it the best found is returned with
``exact`` False (a lower bound), and the run says how many such episodes there were.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

from real2sim.errors import InputError
from real2sim.evaluate.optimum import EpisodeSearch, Optimum


@dataclass(frozen=True)
class SetAlignment:
    """The best node-set overlap of an agent's trajectory with an optimal trajectory: that
    trajectory, ``shared = |set(tau) & set(tau*)|`` and ``size = |set(tau*)|``, the prefixes the
    search expanded (0 when a candidate was already the best), and whether it is ``exact``
    (False when the budget ran out: ``ta`` is then a lower bound)."""

    trajectory: tuple[str, ...]
    shared: int
    size: int
    expansions: int
    exact: bool = True

    @property
    def ta(self) -> float:
        """TA by node sets, ``shared / size``."""
        return self.shared / self.size


BUDGET = 250_000
"""Prefixes one solve may expand before it returns its best (``exact`` False)."""

_MEMO_WIDTH = 1000
"""Prefixes remembered per (timestep, node) for the dominance test."""


def overlap(trajectory: Sequence[str], optimal: Sequence[str]) -> tuple[int, int]:
    """``(|set(trajectory) & set(optimal)|, |set(optimal)|)``."""
    nodes = set(optimal)
    return len(set(trajectory) & nodes), len(nodes)


def set_alignment_by_definition(
    trajectory: Sequence[str], optimal: Iterable[Sequence[str]]
) -> float:
    """TA (node sets) by definition, given the optimal trajectories explicitly (tests)."""
    best = None
    for tau in optimal:
        shared, size = overlap(trajectory, tau)
        if best is None or shared * best[1] > best[0] * size:
            best = (shared, size)
    if best is None:
        raise InputError("TA needs at least one optimal trajectory.")
    return best[0] / best[1]


def set_alignment(
    search: EpisodeSearch,
    optimum: Optimum,
    trajectory: Sequence[str],
    candidates: Iterable[Sequence[str]] = (),
    budget: int = BUDGET,
    reference: bool = False,
) -> SetAlignment:
    """The exact node-set TA of ``trajectory`` (module docstring); ``candidates`` are optimal
    trajectories to start from (any that is not optimal is ignored). ``reference`` runs the
    former dominance test (the same decisions, slower), kept for tests and benchmarks."""
    dom = search.dom
    if len(trajectory) != search.steps:
        raise InputError(
            f"TA needs a trajectory of T = {search.steps} nodes, got {len(trajectory)}."
        )
    agent_nodes = 0
    for node in trajectory:
        agent_nodes |= 1 << dom.node_index(node)
    r = dom.node_index(optimum.start)
    best = _Best()
    for candidate in (trajectory, optimum.trajectory, *candidates):
        path = [dom.node_index(node) for node in candidate]
        if _is_optimal(search, path, r, optimum.value):
            best.offer(path, agent_nodes)
    if best.shared == best.size or search.steps == 1:  # nothing can do better
        return best.result(dom.node_ids, 0, exact=True)
    searcher = (_ReferenceSearch if reference else _Search)(
        search, optimum, agent_nodes, best, budget
    )
    searcher.run(r)
    return best.result(dom.node_ids, searcher.expansions, exact=not searcher.exhausted)


class _Best:
    """The incumbent: the best ratio found so far and its trajectory."""

    def __init__(self) -> None:
        self.shared, self.size = 0, 1
        self.path: list[int] = []

    def offer(self, path: Sequence[int], agent_nodes: int) -> None:
        visited = 0
        for v in path:
            visited |= 1 << v
        shared, size = (visited & agent_nodes).bit_count(), visited.bit_count()
        if not self.path or shared * self.size > self.shared * size:
            self.shared, self.size, self.path = shared, size, list(path)

    def beats(self, shared: int, size: int) -> bool:
        """Is ``shared / size`` no better than the incumbent?"""
        return bool(self.path) and shared * self.size <= self.shared * size

    def result(self, ids: Sequence[str], expansions: int, exact: bool) -> SetAlignment:
        trajectory = tuple(ids[v] for v in self.path)
        return SetAlignment(trajectory, self.shared, self.size, expansions, exact)


def _is_optimal(search: EpisodeSearch, path: Sequence[int], r: int, value: int) -> bool:
    if len(path) != search.steps or path[0] != r:
        return False
    if not all(b in search.succ[a] for a, b in pairwise(path)):
        return False
    return search.episode.found_bits(path).bit_count() >= value


class _Search:
    """The branch and bound of :func:`set_alignment` (module docstring)."""

    python_pairs = 48
    """Suffix-set entries of at most this many pairs are tested in Python (a loop over a few
    pairs is faster than numpy's set-up), larger ones with numpy."""

    def __init__(
        self,
        search: EpisodeSearch,
        optimum: Optimum,
        agent_nodes: int,
        best: _Best,
        budget: int,
    ) -> None:
        self.search = search
        self.agent_nodes = agent_nodes
        self.best = best
        self.budget = budget
        self.expansions = 0
        self.exhausted = False
        r = search.dom.node_index(optimum.start)
        self.suffix = search.suffix_sets(r, optimum.value)
        self.reach = _future_nodes(search, self.suffix)
        self.memo: dict[tuple[int, int], list[tuple[int, int, int, int]]] = {}
        self.alive: dict[tuple[int, int, int], bool] = {}
        self.entries: dict[tuple[int, int], list[tuple[int, int]] | None] = {}

    def run(self, r: int) -> None:
        search = self.search
        found = search.masks[0][r]
        if not search.on_optimal(self.suffix, 0, r, found):
            return
        path = [r]
        # Each frame: (t, node, found, visited, the children still to try).
        stack = [(0, r, found, 1 << r, iter(self._children(0, r, found, 1 << r)))]
        last = search.steps - 1
        while stack:
            t, _, _, visited, children = stack[-1]
            child = next(children, None)
            if child is None:
                stack.pop()
                path.pop()
                continue
            u, merged = child
            seen = visited | 1 << u
            path.append(u)
            if t + 1 == last:
                self.best.offer(path, self.agent_nodes)
                path.pop()
                continue
            if self._prune(t + 1, u, merged, seen):
                path.pop()
                continue
            self.expansions += 1
            if self.expansions > self.budget:
                self.exhausted = True
                return
            stack.append((t + 1, u, merged, seen, iter(self._children(t + 1, u, merged, seen))))

    def _children(self, t: int, v: int, found: int, visited: int) -> list[tuple[int, int]]:
        """The successors of (t, v) on an optimal trajectory: new agent nodes first, then
        nodes already visited, then the others."""
        search, agent_nodes = self.search, self.agent_nodes
        here = search.masks[t + 1]
        ranked = []
        for u in search.succ[v]:
            merged = found | here[u]
            if not self._on_optimal(t + 1, u, merged):
                continue
            bit = 1 << u
            rank = 1 if visited & bit else (0 if agent_nodes & bit else 2)
            ranked.append((rank, u, merged))
        ranked.sort()
        return [(u, merged) for _, u, merged in ranked]

    def _on_optimal(self, t: int, v: int, found: int) -> bool:
        """:meth:`EpisodeSearch.on_optimal`, remembered (prefixes meet the same states often)."""
        key = (t, v, found)
        known = self.alive.get(key)
        if known is None:
            entry = self._entry(t, v)
            if entry is None:
                known = self.search.on_optimal(self.suffix, t, v, found)
            else:
                live = found & self.search.live(t, v)
                dead = found.bit_count() - live.bit_count()
                need = self.suffix.value - dead
                known = any(d + (live | bits).bit_count() >= need for bits, d in entry)
            self.alive[key] = known
        return known

    def _entry(self, t: int, v: int) -> list[tuple[int, int]] | None:
        """The suffix sets at (t, v) as Python pairs when there are few; None for many."""
        key = (t, v)
        if key in self.entries:
            return self.entries[key]
        raw = self.suffix.layers[t].get(v)
        entry: list[tuple[int, int]] | None = []
        if raw is not None:
            pairs = list(zip(*raw, strict=True)) if isinstance(raw, tuple) else list(raw)
            entry = (
                [(int(b), int(d)) for b, d in pairs] if len(pairs) <= self.python_pairs else None
            )
        self.entries[key] = entry
        return entry

    def _cannot_beat(self, t: int, v: int, visited: int) -> bool:
        """No continuation of a prefix at (t, v) that visited ``visited`` beats the incumbent:
        at best it visits a new agent node at each remaining step it can reach one."""
        agent_nodes = self.agent_nodes
        shared = (visited & agent_nodes).bit_count()
        size = visited.bit_count()
        reachable = (self.reach[t][v] & agent_nodes & ~visited).bit_count()
        more = min(reachable, self.search.steps - 1 - t)
        return self.best.beats(shared + more, size + more)

    def _prune(self, t: int, v: int, found: int, visited: int) -> bool:
        """Cannot beat the incumbent (bound), or another prefix dominates this one: at the same
        (t, v) it visited a superset of this one's agent nodes and a subset of its others, and
        found objects at least as good (``d' >= d + |L - L'|``, as in the optimum's search)."""
        if self._cannot_beat(t, v, visited):
            return True
        agent_nodes = self.agent_nodes
        live = found & self.search.live(t, v)
        dead = found.bit_count() - live.bit_count()
        mine, not_others = visited & agent_nodes, ~visited | agent_nodes
        entries = self.memo.setdefault((t, v), [])
        # Entries hold complements (~theirs, ~their_live): one AND per test instead of two
        # operations on Python's big ints, in the loop that dominates TA-by-set's time.
        for not_theirs, their_others, not_their_live, their_dead in entries:
            if mine & not_theirs or their_others & not_others:
                continue
            if their_dead >= dead + (live & not_their_live).bit_count():
                return True
        if len(entries) < _MEMO_WIDTH:
            entries.append((~mine, visited & ~agent_nodes, ~live, dead))
        return False


class _ReferenceSearch(_Search):
    """:class:`_Search` with the former dominance loop (two big-int operations per test)."""

    def _prune(self, t: int, v: int, found: int, visited: int) -> bool:
        if self._cannot_beat(t, v, visited):
            return True
        agent_nodes = self.agent_nodes
        live = found & self.search.live(t, v)
        dead = found.bit_count() - live.bit_count()
        mine, others = visited & agent_nodes, visited & ~agent_nodes
        entries = self.memo.setdefault((t, v), [])
        for theirs, their_others, their_live, their_dead in entries:
            if mine & ~theirs or their_others & ~others:
                continue
            if their_dead >= dead + (live & ~their_live).bit_count():
                return True
        if len(entries) < _MEMO_WIDTH:
            entries.append((mine, others, live, dead))
        return False


def _future_nodes(search: EpisodeSearch, suffix: Any) -> list[list[int]]:
    """reach[t][v]: the nodes some walk from (t, v) through suffix-set nodes visits after t."""
    layers = search.suffix_nodes(suffix)
    n, steps, succ = len(search.succ), search.steps, search.succ
    reach = [[0] * n for _ in range(steps)]
    for t in range(steps - 2, -1, -1):
        after, nodes_after, row = reach[t + 1], layers[t + 1], reach[t]
        for v in layers[t]:
            bits = 0
            for u in succ[v]:
                if u in nodes_after:
                    bits |= 1 << u | after[u]
            row[v] = bits
    return reach
