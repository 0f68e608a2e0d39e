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

The problem contains longest-path questions (NP-hard in general), and the bound above ignores
that a continuation must still collect ``|O*|`` objects: on a large graph under random transit
the search can expand 10^5 prefixes to prove an incumbent it found in its first hundred
(x8F5xyUWy9e: 30 s for one (start, episode)). An integer program
(:mod:`~real2sim.evaluate.set_alignment_ilp`, HiGHS in SciPy) knows the objects and proves
those in well under a second, but its relaxation is loose where many optimal trajectories
spread over a large graph (QUCTc6BB5sX: over a minute where the search needs 0.1 s). So they
take turns on one incumbent (:data:`TURNS`): the search to 10,000 expansions (most solves end
there, in milliseconds), the program for 1 s, the search to 60,000, the program for 3 s, the
search to :data:`BUDGET`, then the program for the rest of its time (none by default). Only
if both run out is the best found returned with ``exact`` False (a lower bound), and the run
says how many such episodes there were. ``proof_seconds=0`` gives the search alone.

After its first turn the search's bound also knows the objects (:class:`_ObjectReach`): when a
prefix still needs every object it can still find, its continuation stays where walks finding
each of them go (fewer agent nodes within reach), and each needed object that can only be
found outside the agent's and the visited nodes costs a new other node (and a step). With
``object_reach=False`` and ``proof_seconds=0`` the search is the former method.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

from real2sim.errors import InputError
from real2sim.evaluate import set_alignment_ilp
from real2sim.evaluate.optimum import EpisodeSearch, Optimum
from real2sim.evaluate.set_alignment_ilp import TIME_LIMIT_SECONDS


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
    solves: int = 0
    """Integer programs solved (0: the search decided alone)."""

    @property
    def ta(self) -> float:
        """TA by node sets, ``shared / size``."""
        return self.shared / self.size


TURNS = ((10_000, 1.0), (60_000, 3.0))
"""(expansions the search may have made in all, seconds the integer program then gets) before
the last turns (the search to :data:`BUDGET`, the program to ``proof_seconds``). Most solves end
in the search's first turn, in milliseconds; most of the rest in the program's first, well
under a second. An unfinished turn of the program leaves the incumbent as it was, so that what
the search goes on from does not depend on the machine's speed."""

BUDGET = 250_000
"""Prefixes the search may expand in all; with ``proof_seconds=0`` (the search alone, the
former method) past it the best found is returned with ``exact`` False."""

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
    proof_seconds: float = TIME_LIMIT_SECONDS,
    object_reach: bool = True,
) -> SetAlignment:
    """The exact node-set TA of ``trajectory`` (module docstring); ``candidates`` are optimal
    trajectories to start from (any that is not optimal is ignored). The search may expand
    ``budget`` prefixes and the integer program spend ``proof_seconds`` in all, in turns
    (:data:`TURNS`, then the rest of each);
    ``proof_seconds=0`` is the search alone. After the search's first turn its bound also
    knows where the needed objects let a continuation go (:class:`_ObjectReach`), unless
    ``object_reach`` is False (with ``proof_seconds=0``: the former method). ``reference`` runs
    the former dominance test (the same decisions, slower), kept for tests and benchmarks."""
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
        if is_optimal_path(search, path, r, optimum.value):
            best.offer(path, agent_nodes)
    if best.shared == best.size or search.steps == 1:  # nothing can do better
        return best.result(dom.node_ids, 0, exact=True)
    searcher = (_ReferenceSearch if reference else _Search)(search, optimum, agent_nodes, best)
    searcher.start(r)
    prover = set_alignment_ilp.Prover(search, optimum, agent_nodes)
    proof_left = proof_seconds
    # The search and the program fail on different episodes (the search when the objects bind,
    # the program when its relaxation is loose): short turns each, then long ones.
    turns = [(min(expansions, budget), seconds, False) for expansions, seconds in TURNS]
    for search_budget, proof_share, last in (*turns, (budget, proof_seconds, True)):
        if searcher.advance(search_budget):
            return best.result(dom.node_ids, searcher.expansions, True, prover.solves)
        if object_reach:
            searcher.tighten()
        seconds = min(proof_share, proof_left)
        if seconds <= 0:
            continue
        began = time.perf_counter()
        path, proven = prover.attempt(best.path, seconds, keep_unproven=last)
        proof_left -= time.perf_counter() - began
        best.offer(path, agent_nodes)
        if proven:
            return best.result(dom.node_ids, searcher.expansions, True, prover.solves)
    return best.result(dom.node_ids, searcher.expansions, False, prover.solves)


class _Best:
    """The incumbent: the best ratio found so far and its trajectory."""

    def __init__(self) -> None:
        self.shared, self.size = 0, 1
        self.path: list[int] = []

    def offer(self, path: Sequence[int], agent_nodes: int) -> None:
        shared, size = overlap_of(path, agent_nodes)
        if not self.path or shared * self.size > self.shared * size:
            self.shared, self.size, self.path = shared, size, list(path)

    def beats(self, shared: int, size: int) -> bool:
        """Is ``shared / size`` no better than the incumbent?"""
        return bool(self.path) and shared * self.size <= self.shared * size

    def result(
        self, ids: Sequence[str], expansions: int, exact: bool, solves: int = 0
    ) -> SetAlignment:
        trajectory = tuple(ids[v] for v in self.path)
        return SetAlignment(trajectory, self.shared, self.size, expansions, exact, solves)


def overlap_of(path: Sequence[int], agent_nodes: int) -> tuple[int, int]:
    """``(shared, size)`` of an index trajectory against the agent's node bitset."""
    visited = 0
    for v in path:
        visited |= 1 << v
    return (visited & agent_nodes).bit_count(), visited.bit_count()


def is_optimal_path(search: EpisodeSearch, path: Sequence[int], r: int, value: int) -> bool:
    """Is ``path`` (node indices) a walk from ``r`` of T nodes that finds ``value`` objects?"""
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
    ) -> None:
        self.search = search
        self.agent_nodes = agent_nodes
        self.best = best
        self.expansions = 0
        self.stack: list[tuple[int, int, int, int, Iterator[tuple[int, int]]]] = []
        self.path: list[int] = []
        r = search.dom.node_index(optimum.start)
        self.start_index = r
        self.suffix = search.suffix_sets(r, optimum.value)
        self.reach = _future_nodes(search, self.suffix)
        self.objects: _ObjectReach | None = None  # after the first turn: see tighten()
        self.memo: dict[tuple[int, int], list[tuple[int, int, int, int]]] = {}
        self.alive: dict[tuple[int, int, int], bool] = {}
        self.entries: dict[tuple[int, int], list[tuple[int, int]] | None] = {}

    def start(self, r: int) -> None:
        """Set the search at the start (no prefix at all if the start is on no optimal one)."""
        search = self.search
        found = search.masks[0][r]
        if not search.on_optimal(self.suffix, 0, r, found):
            return
        self.path = [r]
        # Each frame: (t, node, found, visited, the children still to try).
        self.stack = [(0, r, found, 1 << r, iter(self._children(0, r, found, 1 << r)))]

    def advance(self, budget: int) -> bool:
        """Search on until ``budget`` expansions in all (False) or the end (True: the incumbent
        is then the best)."""
        stack, path = self.stack, self.path
        last = self.search.steps - 1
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
            if self.expansions >= budget:
                # Put the child back (untested: the dominance test records what it passes).
                path.pop()
                stack[-1] = (t, *stack[-1][1:4], itertools.chain(((u, merged),), children))
                return False
            if self._prune(t + 1, u, merged, seen):
                path.pop()
                continue
            self.expansions += 1
            stack.append((t + 1, u, merged, seen, iter(self._children(t + 1, u, merged, seen))))
        return True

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

    def tighten(self) -> None:
        """Bound by where the needed objects let a continuation go (:class:`_ObjectReach`)
        from now on. Its tables cost about what a short search does, so the searches that end
        in their first turn (most) do without; they are kept for the start's other agents."""
        if self.objects is None:
            search, suffix, r = self.search, self.suffix, self.start_index
            self.objects = search.derived(
                ("object reach", r, suffix.value), lambda: _ObjectReach.of(search, suffix, r)
            )

    def _cannot_beat(self, t: int, v: int, visited: int, live: int, dead: int) -> bool:
        """No continuation of a prefix at (t, v) that visited ``visited`` beats the incumbent:
        at best it visits a new agent node it can reach at each remaining step, but for the
        new other nodes the objects it needs make it visit (after the first turn)."""
        agent_nodes = self.agent_nodes
        shared = (visited & agent_nodes).bit_count()
        size = visited.bit_count()
        left = self.search.steps - 1 - t
        if self.objects is None:
            reach, others = self.reach[t][v], 0
        else:
            reach, others = self.objects.bound(t, v, live, dead, self.reach, visited | agent_nodes)
        reachable = (reach & agent_nodes & ~visited).bit_count()
        more = max(0, min(reachable, left - others))
        return self.best.beats(shared + more, size + more + others)

    def _prune(self, t: int, v: int, found: int, visited: int) -> bool:
        """Cannot beat the incumbent (bound), or another prefix dominates this one: at the same
        (t, v) it visited a superset of this one's agent nodes and a subset of its others, and
        found objects at least as good (``d' >= d + |L - L'|``, as in the optimum's search)."""
        live = found & self.search.live(t, v)
        dead = found.bit_count() - live.bit_count()
        if self._cannot_beat(t, v, visited, live, dead):
            return True
        agent_nodes = self.agent_nodes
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
        live = found & self.search.live(t, v)
        dead = found.bit_count() - live.bit_count()
        if self._cannot_beat(t, v, visited, live, dead):
            return True
        agent_nodes = self.agent_nodes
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


class _ObjectReach:
    """Where a continuation can go while it still finds the objects it needs.

    ``nodes[o][t][v]``: the nodes that walks from (t, v) through the optimal trajectories'
    nodes visit after t *and find object o after t*. A prefix that has found ``d + |L|`` objects
    must find ``need = |O*| - d - |L|`` more among ``live(t, v) - L``. When that is all of them
    (every object still findable is needed, as when |O*| is every object reachable), each is
    found by the continuation, so the continuation stays inside every one of their node sets:
    it can visit only agent nodes of their intersection. (When some may be missed, the plain
    reach, which ignores the objects, is used.) Shared by every agent at a start."""

    def __init__(
        self,
        value: int,
        nodes: dict[int, list[list[int]]],
        finders: dict[int, list[list[int]]],
        live: list[list[int]],
    ):
        self.value = value
        self.nodes = nodes
        self.finders = finders
        """``finders[o][t][v]``: nodes at which a walk from (t, v) can find o after t."""
        self.live = live
        self._met: dict[tuple[int, int, int], int] = {}
        self._finders_met: dict[tuple[int, int, int], list[int]] = {}

    @classmethod
    def of(cls, search: EpisodeSearch, suffix: Any, r: int) -> _ObjectReach:
        layers = search.suffix_nodes(suffix)
        n, steps, succ, masks = len(search.succ), search.steps, search.succ, search.masks
        reachable = search.live(0, r)
        every = _future_nodes(search, suffix)
        nodes: dict[int, list[list[int]]] = {}
        finders: dict[int, list[list[int]]] = {}
        for k in range(reachable.bit_length()):
            if not reachable >> k & 1:
                continue
            bit = 1 << k
            # -1: no walk from (t, v) finds the object after t.
            reach = [[-1] * n for _ in range(steps)]
            found_at = [[0] * n for _ in range(steps)]
            for t in range(steps - 2, -1, -1):
                after, nodes_after, here, row = reach[t + 1], layers[t + 1], masks[t + 1], reach[t]
                all_after, finders_after, finders_row = every[t + 1], found_at[t + 1], found_at[t]
                for v in layers[t]:
                    bits = -1
                    where = 0
                    for u in succ[v]:
                        if u not in nodes_after:
                            continue
                        if here[u] & bit:
                            through = 1 << u | all_after[u]
                            where |= 1 << u | finders_after[u]
                        elif after[u] >= 0:
                            through = 1 << u | after[u]
                            where |= finders_after[u]
                        else:
                            continue
                        bits = through if bits < 0 else bits | through
                    row[v] = bits
                    finders_row[v] = where
            nodes[k] = reach
            finders[k] = found_at
        return cls(suffix.value, nodes, finders, search._live)

    def reach(self, t: int, v: int, live_found: int, dead: int, plain: list[list[int]]) -> int:
        """The nodes a continuation of a prefix at (t, v) with ``(L, d)`` can visit."""
        return self.bound(t, v, live_found, dead, plain, 0)[0]

    def new_others(self, t: int, v: int, live_found: int, dead: int, free: int) -> int:
        """How many nodes outside ``free`` (the agent's nodes and those already visited) a
        continuation of a prefix at (t, v) with ``(L, d)`` must still visit, at least: when
        every candidate object is needed, each one whose finding nodes all lie outside
        ``free`` costs a new such node, and objects with disjoint finding nodes cost
        different ones (a greedy disjoint family of them is counted)."""
        return self.bound(t, v, live_found, dead, None, free)[1]

    def bound(
        self, t: int, v: int, live_found: int, dead: int, plain: Any, free: int
    ) -> tuple[int, int]:
        """(:meth:`reach`, :meth:`new_others`) in one pass (the set search's bound asks both)."""
        candidates = self.live[t][v] & ~live_found
        need = self.value - dead - live_found.bit_count()
        if need <= 0 or need < candidates.bit_count():
            return (plain[t][v] if plain is not None else 0), 0
        key = (t, v, candidates)
        known = self._met.get(key)  # the intersection of the candidates' reaches
        if known is None:
            known = -1  # every node
            sets = []
            for k, reach in self.nodes.items():
                if candidates >> k & 1:
                    bits = reach[t][v]
                    known = 0 if bits < 0 else known & bits
                    sets.append(self.finders[k][t][v])
            self._met[key] = known
            self._finders_met[key] = sets
        count = 0
        taken = 0
        for where in self._finders_met[key]:
            if not where & free and not where & taken:
                count += 1
                taken |= where
        return (known & plain[t][v] if plain is not None else known), count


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
