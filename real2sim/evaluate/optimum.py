"""The exact optimum of an episode: the most objects any trajectory can find, and trajectory
alignment (TA) against the set of optimal trajectories, without enumerating trajectories.

The paper computes ground-truth paths "by brute force, simulating all possible trajectories",
which costs ``(degree + 1)^(T-1)`` per start. Here a trajectory prefix is summarised by a state
``(t, v, S)``: timestep, node, objects found so far. Two refinements keep the states few:

* **Live objects.** ``live(t, v)`` is the set of objects the agent could still find after
  ``t`` from ``v`` (computed backwards once per episode). A state keeps ``L = S & live(t, v)``
  and only the *count* ``d = |S - live(t, v)|`` of the others: those can never be found
  again, so which they were no longer matters. Objects no trajectory from ``r`` can reach never
  enter a state.
* **Dominance.** ``(L, d)`` dominates ``(L', d')`` at the same ``(t, v)`` when
  ``d >= d' + |L' - L|``: every continuation then finds at least as many objects from the
  first (``S' ⊆ S`` is the special case ``d = d'``, ``L' ⊆ L``). Dominated states are dropped.

**Optimum** (:meth:`EpisodeSearch.optimum`): a beam search (the same program keeping the 4 best
states per node) gives a lower bound ``LB``; the exact search then keeps only states whose upper
bound ``d + |L| + min(|live - L|, new(t, v))`` reaches ``LB + 1`` (``new(t, v)`` is the most
"new relative to the previous step" finds any walk can still make, a cheap backward program).
If none does, ``LB`` is the optimum. States are bitsets in Python ints.

**Suffix sets** (for TA and for listing optimal trajectories): backwards from ``T``, the
Pareto-maximal sets of objects a walk from ``(t, v)`` finds after ``t``, in the same
``(L, d)`` form (relative to the objects any prefix can have found by ``(t, v)``), keeping
only those that can still combine with some prefix into ``|O*|``. A forward state is then
*exactly* known to lie on an optimal trajectory or not (one vectorised test against the
suffix sets), so the TA program below and the trajectory listing never explore dead ends.

**TA** (:meth:`EpisodeSearch.alignment`): a forward program over states ``(t, v, L, d)`` carrying
the best agreement ``a`` with the agent's trajectory so far, restricted to states on optimal
trajectories; ``(L, d, a)`` dominates ``(L', d', a')`` when ``a >= a'`` and ``d >= d' + |L' - L|``.
The result is ``max a`` over final states with ``|S| = |O*|``: the largest number of timesteps at
which an optimal trajectory is where the agent is. A beam of the same program gives a lower
bound; the exact program then keeps only states whose agreement plus the most they can still
gain reaches it plus one, the most being bounded twice: along any walk through optimal
trajectories' nodes, and along walks that also find the objects the state still needs
(:class:`_ObjectFuture`).

**Compiled.** Where the objects fit 64 bits, the forward program and TA's bound tables run
compiled (:mod:`real2sim.evaluate.compiled`, numba): the same program on flat arrays, making,
merging, ordering and keeping states in the order below, so every value, trajectory and state
count is the Python program's (tests compare the two); about 10x faster. The Python program
stays for larger object sets and where numba cannot load.

Complexity: at most ``T * |V| * 2^K`` states for ``K`` reachable objects (the problem is an
orienteering problem, NP-hard in general); in practice dominance and the bounds keep a few
thousand to a few tens of thousands (see docs/evaluate.md for measured times).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import cached_property
from itertools import pairwise
from typing import Any

from real2sim.errors import GraphError, InputError
from real2sim.evaluate.task import Episode

BEAM_WIDTH = 4
"""States per node the beam search that bounds the optimum from below keeps."""

ALIGNMENT_BEAM_WIDTH = 4
"""States per node the beam search that bounds TA from below keeps. Measured over the ten scans
(session 7, with the object-aware bound): 4 is the fastest of 1 to 32 (1.3x faster than the
former 16). Its answer is the exact TA less often than 16's, but the exact program that proves
or corrects it costs less than the wider beam saves."""

_VECTOR_LIMIT = 64
"""Bitsets of at most this many objects fit numpy's uint64 for the vectorised test."""

_ALIVE_IN_PYTHON = 24
"""Suffix tests of fewer (states x suffix sets) than this run in Python, larger ones in numpy."""


_LOADED: list[bool] = []
"""Whether the compiled programs loaded, once known (see :func:`compiled_available`)."""


def compiled_available() -> bool:
    """Do the compiled programs load here? Where numba is missing or cannot keep its cache
    (the package's folder and the user's cache both read-only), the search runs in Python,
    with the same results, and says so once."""
    if not _LOADED:
        try:
            import real2sim.evaluate.compiled  # noqa: F401
        except (ImportError, RuntimeError, OSError) as error:
            from real2sim.console import warn

            warn(
                f"the compiled exact search did not load ({error}); it runs in Python instead: "
                "the same results, about 10x slower. If numba cannot write its cache, set "
                "NUMBA_CACHE_DIR to a writable folder."
            )
            _LOADED.append(False)
        else:
            _LOADED.append(True)
    return _LOADED[0]


@dataclass(frozen=True)
class Optimum:
    """The optimum of one (episode, start)."""

    start: str
    value: int
    """``|O_tau*|``: the most distinct objects any trajectory from ``start`` finds."""
    trajectory: tuple[str, ...]
    """One optimal trajectory (timesteps 1..T)."""
    reachable: int
    """Objects some trajectory from ``start`` can find at all (an upper bound on ``value``)."""
    lower_bound: int
    """The beam search's value (exact search was skipped when it equals ``reachable``)."""
    states: int
    """States the exact forward search kept (a measure of its work)."""


@dataclass(frozen=True)
class Alignment:
    """The best agreement of an agent's trajectory with an optimal trajectory: ``agreement =
    max over tau* of #{t : tau*(t) = agent(t)}`` out of ``steps`` (T), an optimal
    ``trajectory`` achieving it, and the ``states`` the exact pass kept."""

    agreement: int
    steps: int
    trajectory: tuple[str, ...]
    states: int

    @property
    def ta(self) -> float:
        """Trajectory alignment, ``agreement / T``."""
        return self.agreement / self.steps


_State = tuple[int, int, int, Any]  # (L, d, a, parent (v, i) or None)


@dataclass(frozen=True)
class _Suffixes:
    """Suffix sets of one (start, value): per timestep, node -> (L array, d array) or a list;
    ``pairs`` holds the same sets as lists of ``(L, d)`` (the forward program tests a few states
    at a time, where Python's loop beats numpy's set-up)."""

    value: int
    layers: list[dict[int, Any]]
    built_pairs: list[dict[int, list[tuple[int, int]]]] | None = None
    """``pairs`` as the Python program made them (None: made from ``layers`` when asked)."""
    flat: Any = None
    """For the compiled program: ``(on, begin, end, L, d)``, ``on[t, v]`` whether an optimal
    trajectory can be at v at t and ``[begin[t, v], end[t, v])`` its sets in ``L``, ``d``."""

    @cached_property
    def pairs(self) -> list[dict[int, list[tuple[int, int]]]]:
        """Per timestep, node -> its sets as ``(L, d)`` pairs."""
        if self.built_pairs is not None:
            return self.built_pairs
        return [
            {
                v: list(zip(live.tolist(), dead.tolist(), strict=True))
                for v, (live, dead) in layer.items()
            }
            for layer in self.layers
        ]


class EpisodeSearch:
    """Exact search on one episode; the per-episode tables are shared by every start."""

    def __init__(
        self, episode: Episode, no_stay: bool = False, compiled: bool | None = None
    ) -> None:
        """``compiled``: run the forward programs compiled (:mod:`real2sim.evaluate.compiled`);
        the default where the objects fit 64 bits. False runs them in Python (same results)."""
        self.episode = episode
        self.no_stay = no_stay
        self.dom = episode.dom
        self.succ = self.dom.successors(no_stay)
        self.masks = episode.masks
        self.steps = episode.steps
        self._live, self._findable, self._new = self._tables()
        self._suffix: dict[tuple[int, int], _Suffixes] = {}
        self._vector = len(self.dom.objects) <= _VECTOR_LIMIT
        self._compiled = self._vector and (compiled_available() if compiled is None else compiled)
        self._arrays: tuple[Any, ...] | None = None
        self._derived: dict[Any, Any] = {}
        self._edge_arrays: tuple[Any, Any, Any] | None = None
        self._found: Any = None

    def _edges(self) -> tuple[Any, Any, Any]:
        """(source, target) node-index arrays of every move, by source, and where each node's
        moves begin (cached)."""
        if self._edge_arrays is None:
            import numpy as np

            source = np.array([v for v, moves in enumerate(self.succ) for _ in moves], np.int64)
            target = np.array([u for moves in self.succ for u in moves], dtype=np.int64)
            begins = np.cumsum([0] + [len(moves) for moves in self.succ[:-1]])
            # A last node without moves would begin past the end: reduceat needs an index in
            # range (its result is overwritten as a node without moves).
            begins = np.minimum(begins, max(len(target) - 1, 0))
            self._edge_arrays = (source, target, begins)
        return self._edge_arrays

    def _found_table(self) -> Any:
        """(T, n, K) bools: is object k at node v at t (cached)."""
        if self._found is None:
            import numpy as np

            count = len(self.dom.objects)
            if count <= _VECTOR_LIMIT:
                bits = np.array(self.masks, dtype=np.uint64)[..., None]
                shifts = np.arange(count, dtype=np.uint64)
                self._found = ((bits >> shifts) & np.uint64(1)).astype(bool)
            else:
                self._found = np.array(
                    [[[bool(m >> k & 1) for k in range(count)] for m in row] for row in self.masks],
                    dtype=bool,
                ).reshape(self.steps, len(self.succ), count)
        return self._found

    def _episode_arrays(self) -> tuple[Any, ...]:
        """(successors' begin, successors, masks, live, new) as arrays (cached)."""
        if self._arrays is None:
            import numpy as np

            begin = np.cumsum([0] + [len(moves) for moves in self.succ], dtype=np.int64)
            flat = np.array([u for moves in self.succ for u in moves], dtype=np.int64)
            self._arrays = (
                begin,
                flat,
                np.array(self.masks, dtype=np.uint64).reshape(self.steps, len(self.succ)),
                np.array(self._live, dtype=np.uint64).reshape(self.steps, len(self.succ)),
                np.array(self._new, dtype=np.int64).reshape(self.steps, len(self.succ)),
            )
        return self._arrays

    def clear_cache(self) -> None:
        """Forget the suffix sets kept for TA (they are per start; free them between starts)."""
        self._suffix.clear()
        self._derived.clear()

    def derived(self, key: Any, build: Callable[[], Any]) -> Any:
        """What ``build`` makes for ``key``, kept with the suffix sets (a start's tables that
        every agent's TA uses; forgotten by :meth:`clear_cache`)."""
        if key not in self._derived:
            self._derived[key] = build()
        return self._derived[key]

    # ------------------------------------------------------------------ per-episode tables

    def _tables(self) -> tuple[list[list[int]], list[list[int]], list[list[int]]]:
        """live[t][v], findable[t][v] (live plus what is at v at t), new[t][v] (see module)."""
        n, steps, succ, masks = len(self.succ), self.steps, self.succ, self.masks
        findable: list[list[int]] = [[] for _ in range(steps)]
        live: list[list[int]] = [[] for _ in range(steps)]
        new: list[list[int]] = [[] for _ in range(steps)]
        findable[-1] = list(masks[-1])
        live[-1] = [0] * n
        new[-1] = [0] * n
        for t in range(steps - 2, -1, -1):
            after, here, later, nxt = findable[t + 1], masks[t], masks[t + 1], new[t + 1]
            live_t = [0] * n
            new_t = [0] * n
            for v in range(n):
                bits = 0
                best = 0
                for u in succ[v]:
                    bits |= after[u]
                    gain = (later[u] & ~here[v]).bit_count() + nxt[u]
                    if gain > best:
                        best = gain
                live_t[v] = bits
                new_t[v] = best
            live[t] = live_t
            new[t] = new_t
            findable[t] = [here[v] | live_t[v] for v in range(n)]
        return live, findable, new

    def _start_index(self, start: str) -> int:
        return self.dom.node_index(start)

    # ------------------------------------------------------------------ optimum

    def optimum(self, start: str) -> Optimum:
        """The exact ``|O_tau*|`` from ``start`` and one optimal trajectory."""
        r = self._start_index(start)
        if self.steps > 1 and not self.succ[r]:
            raise GraphError(
                f"{start!r} has no neighbour: with no_stay no trajectory of T = {self.steps} "
                "timesteps starts there. Start elsewhere or allow staying."
            )
        reachable = self._findable[0][r].bit_count()
        upper = min(reachable, self.masks[0][r].bit_count() + self._new[0][r])
        lower, trajectory, _ = self._program(r, 0, beam=BEAM_WIDTH)
        value, states = lower, 0
        if lower < upper:
            found, path, states = self._program(r, lower + 1)
            if path:
                value, trajectory = found, path
        return Optimum(
            start=start,
            value=value,
            trajectory=tuple(self.dom.node_ids[v] for v in trajectory),
            reachable=reachable,
            lower_bound=lower,
            states=states,
        )

    def _forward(
        self,
        r: int,
        threshold: int,
        agent: Sequence[int] | None = None,
        beam: int | None = None,
        suffix: _Suffixes | None = None,
        agreement_floor: int = 0,
        agreement_future: list[list[int]] | None = None,
        object_future: _ObjectFuture | None = None,
    ) -> list[dict[int, list[_State]]]:
        """The forward program; every layer maps node -> its non-dominated states.

        ``threshold``: drop states whose object bound is below it; ``suffix``: drop states no
        suffix completes to the optimum; ``agreement_floor`` with ``agreement_future``: drop
        states whose agreement plus the most they can still gain is below the floor (and, with
        ``object_future``, the most they can gain while finding the objects they still need).
        """
        succ, masks, live, new = self.succ, self.masks, self._live, self._new
        objects_value = object_future.value if object_future is not None else 0  # 0: no bound
        objects_top = object_future.top if object_future is not None else 0
        start_bits = masks[0][r]
        start_live = start_bits & live[0][r]
        start_agree = 1 if agent is not None and agent[0] == r else 0
        layers: list[dict[int, list[_State]]] = [
            {
                r: [
                    (
                        start_live,
                        start_bits.bit_count() - start_live.bit_count(),
                        start_agree,
                        None,
                    )
                ]
            }
        ]
        if (
            suffix is not None
            and not self._alive(suffix, 0, r, [(start_live, layers[0][r][0][1])])[0]
        ):
            layers[0] = {}
        for t in range(self.steps - 1):
            here_next, live_next, new_next = masks[t + 1], live[t + 1], new[t + 1]
            target = agent[t + 1] if agent is not None else -1
            # Nodes no optimal trajectory is at after t, and states whose agreement cannot reach
            # the floor, are dropped before they are merged (the tests below would drop them).
            on_next = suffix.layers[t + 1] if suffix is not None else None
            future_next = agreement_future[t + 1] if agreement_future else None
            candidates: dict[int, dict[tuple[int, int], tuple[int, tuple[int, int]]]] = {}
            for v, states in layers[-1].items():
                for u in succ[v]:
                    if on_next is not None and u not in on_next:
                        continue
                    found, keep, gain = here_next[u], live_next[u], 1 if u == target else 0
                    least = agreement_floor - future_next[u] - gain if future_next else 0
                    bucket = candidates.get(u)
                    if bucket is None:
                        bucket = candidates[u] = {}
                    for i, (live_found, dead, agree, _) in enumerate(states):
                        if agree < least:
                            continue
                        merged = live_found | found
                        kept = merged & keep
                        key = (kept, dead + merged.bit_count() - kept.bit_count())
                        old = bucket.get(key)
                        if old is None or old[0] < agree + gain:
                            bucket[key] = (agree + gain, (v, i))
            layer: dict[int, list[_State]] = {}
            for u, bucket in candidates.items():
                keep, cap = live_next[u], new_next[u]
                need = agreement_floor - agreement_future[t + 1][u] if agreement_future else 0
                items = []
                # _ObjectFuture.prunes, inlined: it runs for most states of the exact program.
                levels = object_future.levels(t + 1, u) if object_future and objects_value else None
                for (live_found, dead), (agree, parent) in bucket.items():
                    if agree < need:
                        continue
                    count = live_found.bit_count()
                    if levels is not None and dead + count < objects_value:
                        wanted = agreement_floor - agree
                        if wanted > objects_top or (
                            (keep & ~live_found & levels[max(wanted, 0)]).bit_count()
                            < objects_value - dead - count
                        ):
                            continue
                    bound = dead + count + min((keep & ~live_found).bit_count(), cap)
                    if bound >= threshold:
                        items.append((dead + count, agree, dead, live_found, parent))
                if not items:
                    continue
                if beam is not None and agent is not None:
                    items.sort(key=_agreement_first, reverse=True)
                else:
                    items.sort(key=_count_first, reverse=True)
                # Dominance before the suffix test: a state that dominates an alive one is alive
                # (its objects and agreement complete whatever suffix completes the other), so
                # the front of the alive states is the alive part of the front, and the beam can
                # stop at its first ``beam`` alive front states.
                if beam is not None:
                    pairs = suffix.pairs[t + 1][u] if suffix is not None else None
                    front = _beam_front(items, beam, pairs, suffix.value if suffix else 0)
                else:
                    front = _front(items, self._vector)
                    if suffix is not None:
                        alive = self._alive(
                            suffix, t + 1, u, [(item[3], item[2]) for item in front]
                        )
                        front = [item for item, ok in zip(front, alive, strict=True) if ok]
                if front:
                    layer[u] = [(item[3], item[2], item[1], item[4]) for item in front]
            layers.append(layer)
        return layers

    def _program(
        self,
        r: int,
        threshold: int,
        agent: Sequence[int] | None = None,
        beam: int | None = None,
        suffix: _Suffixes | None = None,
        agreement_floor: int = 0,
        agreement_future: Any = None,
        object_future: _ObjectFuture | None = None,
    ) -> tuple[int, list[int], int]:
        """The forward program, compiled or in Python: the best final state with at least
        ``threshold`` objects (with an agent: the most agreement; else the most objects), as
        ``(its objects or agreement, its trajectory, states kept)``; ``(-1, [], states)`` if
        no final state is left."""
        arguments = (agent, beam, suffix, agreement_floor, agreement_future, object_future)
        if self._compiled:
            run = self._compiled_program(r, threshold, *arguments)
            figure, path = self._compiled_best(run, threshold, agent is not None)
            return figure, path, len(run[1])
        layers = self._forward(r, threshold, *arguments)
        states = sum(len(states_at) for layer in layers for states_at in layer.values())
        if not layers[-1]:
            return -1, [], states
        if agent is not None:
            return (*self._best_agreement(layers, threshold), states)
        return (*self._best(layers, threshold), states)

    def _compiled_program(
        self,
        r: int,
        threshold: int,
        agent: Sequence[int] | None = None,
        beam: int | None = None,
        suffix: _Suffixes | None = None,
        agreement_floor: int = 0,
        agreement_future: Any = None,
        object_future: _ObjectFuture | None = None,
    ) -> tuple[Any, ...]:
        """:meth:`_forward` compiled: the same arguments (``agreement_future`` as a (T, n)
        array), its layers as the flat arrays of :func:`real2sim.evaluate.compiled.forward`."""
        import numpy as np

        from real2sim.evaluate import compiled

        begin, flat, masks, live, new = self._episode_arrays()
        steps = masks.shape[0]
        agent_array = np.array(agent if agent is not None else [-1] * steps, dtype=np.int64)
        if suffix is not None:
            on, suffix_begin, suffix_end, suffix_live, suffix_dead = suffix.flat
        else:
            on = np.zeros((1, 1), dtype=bool)
            suffix_begin = suffix_end = np.zeros((1, 1), dtype=np.int64)
            suffix_live, suffix_dead = np.zeros(0, np.uint64), np.zeros(0, np.int64)
        future = agreement_future if agreement_future is not None else np.zeros((1, 1), np.int64)
        objects_value, objects_top, levels = 0, 0, np.zeros((1, 1, 1), dtype=np.uint64)
        if object_future is not None and object_future.value:
            objects_value, objects_top = object_future.value, object_future.top
            levels = object_future.table()
        return compiled.forward(
            r,
            steps,
            begin,
            flat,
            masks,
            live,
            new,
            agent_array,
            threshold,
            beam or 0,
            beam is not None and agent is not None,
            suffix is not None,
            on,
            suffix_begin,
            suffix_end,
            suffix_live,
            suffix_dead,
            suffix.value if suffix is not None else 0,
            agreement_floor,
            agreement_future is not None,
            future,
            objects_value,
            objects_top,
            levels,
        )

    @staticmethod
    def _compiled_best(
        run: tuple[Any, ...], threshold: int, agreement_only: bool
    ) -> tuple[int, list[int]]:
        """(:meth:`_best` or :meth:`_best_agreement`)'s answer from a compiled run: the best
        final state's objects (or agreement) and trajectory; an empty trajectory if none."""
        from real2sim.evaluate import compiled

        layer_begin, node, kept_live, dead, agree, parent = run
        figure, path = compiled.best_final(
            layer_begin, node, kept_live, dead, agree, parent, threshold, agreement_only
        )
        return int(figure), path.tolist()

    def _best(self, layers: list[dict[int, list[_State]]], threshold: int) -> tuple[int, list[int]]:
        """The best final state (most objects, then most agreement) and its trajectory."""
        best: tuple[int, int, int, int] | None = None
        for v, states in layers[-1].items():
            for i, (live_found, dead, agree, _) in enumerate(states):
                total = dead + live_found.bit_count()
                if total >= threshold and (best is None or (total, agree) > best[:2]):
                    best = (total, agree, v, i)
        if best is None:
            raise AssertionError("no final state")  # callers check the last layer is not empty
        total, _, v, i = best
        trajectory = [v]
        for t in range(len(layers) - 1, 0, -1):
            parent = layers[t][v][i][3]
            v, i = parent
            trajectory.append(v)
        trajectory.reverse()
        return total, trajectory

    # ------------------------------------------------------------------ suffix sets

    def _prefix_union(self, r: int) -> list[list[int]]:
        """pre[t][v]: objects some walk from r found by t if it is at v at t; -1 if unreachable."""
        n, succ, masks = len(self.succ), self.succ, self.masks
        pre = [[-1] * n for _ in range(self.steps)]
        pre[0][r] = masks[0][r]
        for t in range(self.steps - 1):
            row, nxt, here = pre[t], pre[t + 1], masks[t + 1]
            for v in range(n):
                bits = row[v]
                if bits < 0:
                    continue
                for u in succ[v]:
                    merged = bits | here[u]
                    nxt[u] = merged if nxt[u] < 0 else nxt[u] | merged
        return pre

    def suffix_sets(self, r: int, value: int) -> _Suffixes:
        """Per timestep, node -> the Pareto-maximal suffix sets that can still reach ``value``."""
        key = (r, value)
        cached = self._suffix.get(key)
        if cached is not None:
            return cached
        if self._compiled:
            suffixes = self._compiled_suffix_sets(r, value)
            self._suffix[key] = suffixes
            return suffixes
        n, succ, masks, steps = len(self.succ), self.succ, self.masks, self.steps
        pre = self._prefix_union(r)
        layers: list[dict[int, list[tuple[int, int]]]] = [{} for _ in range(steps)]
        layers[-1] = {v: [(0, 0)] for v in range(n) if pre[-1][v] >= 0}
        for t in range(steps - 2, -1, -1):
            after, here_next, row = layers[t + 1], masks[t + 1], pre[t]
            layer: dict[int, list[tuple[int, int]]] = {}
            for v in range(n):
                before = row[v]
                if before < 0:
                    continue
                room = before.bit_count()
                bucket: dict[int, int] = {}
                for u in succ[v]:
                    states = after.get(u)
                    if states is None:
                        continue
                    found = here_next[u]
                    for live_found, dead in states:
                        merged = live_found | found
                        kept = merged & before
                        extra = dead + merged.bit_count() - kept.bit_count()
                        if room + extra >= value and bucket.get(kept, -1) < extra:
                            bucket[kept] = extra
                if bucket:
                    layer[v] = _maximal(bucket, self._vector)
            layers[t] = layer
        result: list[dict[int, Any]] = list(layers)
        flat = None
        if len(self.dom.objects) <= _VECTOR_LIMIT:
            import numpy as np

            on = np.zeros((steps, n), dtype=bool)
            begin = np.zeros((steps, n), dtype=np.int64)
            end = np.zeros((steps, n), dtype=np.int64)
            ordered = [
                (t, v, states) for t, layer in enumerate(layers) for v, states in layer.items()
            ]
            at = 0
            for t, v, states in ordered:
                on[t, v] = True
                begin[t, v] = at
                at += len(states)
                end[t, v] = at
            every = [pair for _, _, states in ordered for pair in states]
            flat = (
                on,
                begin,
                end,
                np.fromiter((pair[0] for pair in every), dtype=np.uint64, count=len(every)),
                np.fromiter((pair[1] for pair in every), dtype=np.int64, count=len(every)),
            )

            result = [
                {
                    v: (
                        np.array([s[0] for s in states], dtype=np.uint64),
                        np.array([s[1] for s in states], dtype=np.int64),
                    )
                    for v, states in layer.items()
                }
                for layer in layers
            ]
        suffixes = _Suffixes(value, result, layers, flat)
        self._suffix[key] = suffixes
        return suffixes

    def _compiled_suffix_sets(self, r: int, value: int) -> _Suffixes:
        """:meth:`suffix_sets` by the compiled program (the same sets, in the same order)."""
        import numpy as np

        from real2sim.evaluate import compiled

        begin_moves, moves, masks = self._episode_arrays()[:3]
        flat = compiled.suffix_sets(r, value, begin_moves, moves, masks)
        on, begin, end, suffix_live, suffix_dead = flat
        layers: list[dict[int, Any]] = []
        for t in range(self.steps):
            starts, ends = begin[t].tolist(), end[t].tolist()
            layers.append(
                {
                    v: (suffix_live[starts[v] : ends[v]], suffix_dead[starts[v] : ends[v]])
                    for v in np.flatnonzero(on[t]).tolist()
                }
            )
        return _Suffixes(value, layers, None, flat)

    def live(self, t: int, v: int) -> int:
        """The objects a walk at ``v`` at timestep index ``t`` (0-based) can still find later."""
        return self._live[t][v]

    def on_optimal(self, suffix: _Suffixes, t: int, v: int, found: int) -> bool:
        """Can a prefix at (t, v) that has found ``found`` still end in an optimal trajectory?"""
        kept = found & self._live[t][v]
        return self._alive(suffix, t, v, [(kept, found.bit_count() - kept.bit_count())])[0]

    @staticmethod
    def suffix_nodes(suffix: _Suffixes) -> list[set[int]]:
        """Per timestep index, the nodes where an optimal trajectory can be."""
        return [set(layer) for layer in suffix.layers]

    @staticmethod
    def _alive(suffix: _Suffixes, t: int, v: int, states: Sequence[tuple[int, int]]) -> list[bool]:
        """For forward states ``(L, d)`` at (t, v): does some suffix complete them to |O*|?"""
        value = suffix.value
        entry = suffix.layers[t].get(v)
        if entry is None:
            return [False] * len(states)
        if isinstance(entry, tuple) and len(states) * len(entry[1]) < _ALIVE_IN_PYTHON:
            # A few pairs: Python's loop beats numpy's set-up (most calls, in the TA program).
            pairs = suffix.pairs[t][v]
            return [
                any(dead + d + (live_found | bits).bit_count() >= value for bits, d in pairs)
                for live_found, dead in states
            ]
        if isinstance(entry, tuple):
            import numpy as np

            suffix_live, suffix_dead = entry
            live_found = np.fromiter((s[0] for s in states), dtype=np.uint64, count=len(states))
            dead = np.fromiter((s[1] for s in states), dtype=np.int64, count=len(states))
            total = (
                dead[:, None]
                + suffix_dead[None, :]
                + np.bitwise_count(live_found[:, None] | suffix_live[None, :])
            )
            return [bool(x) for x in (total >= value).any(axis=1)]
        return [
            any(
                dead + other_dead + (live_found | other).bit_count() >= value
                for other, other_dead in entry
            )
            for live_found, dead in states
        ]

    # ------------------------------------------------------------------ TA and listing

    def alignment(self, optimum: Optimum, trajectory: Sequence[str]) -> Alignment:
        """The most timesteps at which an optimal trajectory agrees with ``trajectory``."""
        if len(trajectory) != self.steps:
            raise InputError(
                f"TA needs a trajectory of T = {self.steps} nodes, got {len(trajectory)}."
            )
        agent = [self.dom.node_index(node) for node in trajectory]
        if self.episode.found_bits(agent).bit_count() >= optimum.value and _is_walk(
            agent, self.succ, self._start_index(optimum.start)
        ):
            return Alignment(self.steps, self.steps, tuple(trajectory), 0)
        r = self._start_index(optimum.start)
        suffix = self.suffix_sets(r, optimum.value)
        # Upper bound: the best agreement of any walk through nodes where optimal trajectories
        # can be. Lower bound: a beam search that only keeps states on optimal trajectories
        # (so it always ends in one). The exact program then only keeps states that can beat it.
        future = self._agreement_future(agent, suffix)
        start_agree = 1 if agent[0] == r else 0
        upper = start_agree + int(future[0][r])
        lower, best, _ = self._program(
            r, optimum.value, agent, beam=ALIGNMENT_BEAM_WIDTH, suffix=suffix
        )
        if not best:
            raise AssertionError("no optimal trajectory survived the search")
        states = 0
        by_object = None
        if lower < upper:  # the object-aware bound costs a little: only when it can help
            by_object = _ObjectFuture.of(self, agent, suffix, r)
            start_bits = self.masks[0][r]
            start_live = start_bits & self._live[0][r]
            start_dead = start_bits.bit_count() - start_live.bit_count()
            upper = min(upper, start_agree + by_object.bound(0, r, start_live, start_dead))
        if lower < upper:
            _, path, states = self._program(
                r,
                optimum.value,
                agent,
                suffix=suffix,
                agreement_floor=lower + 1,
                agreement_future=future,
                object_future=by_object,
            )
            if path:
                best = path
        aligned = tuple(self.dom.node_ids[v] for v in best)
        agreement = sum(1 for a, b in zip(aligned, trajectory, strict=True) if a == b)
        return Alignment(agreement, self.steps, aligned, states)

    def _agreement_future(self, agent: Sequence[int], suffix: _Suffixes) -> Any:
        """future[t][v]: the most agreement after t of a walk from v through suffix-set nodes
        (a (T, n) array when the programs run compiled, else lists)."""
        if self._compiled:
            import numpy as np

            from real2sim.evaluate import compiled

            begin, flat = self._episode_arrays()[:2]
            return compiled.agreement_future(
                begin, flat, suffix.flat[0], np.array(agent, dtype=np.int64)
            )
        n, succ, layers = len(self.succ), self.succ, suffix.layers
        future = [[0] * n for _ in range(self.steps)]
        for t in range(self.steps - 2, -1, -1):
            after, nodes_after, target = future[t + 1], layers[t + 1], agent[t + 1]
            row = future[t]
            for v in layers[t]:
                best = -1
                for u in succ[v]:
                    if u in nodes_after:
                        gain = after[u] + (1 if u == target else 0)
                        if gain > best:
                            best = gain
                row[v] = max(best, 0)
        return future

    def _best_agreement(
        self, layers: list[dict[int, list[_State]]], value: int
    ) -> tuple[int, list[int]]:
        best: tuple[int, int, int] | None = None
        for v, states in layers[-1].items():
            for i, (live_found, dead, agree, _) in enumerate(states):
                if dead + live_found.bit_count() >= value and (best is None or agree > best[0]):
                    best = (agree, v, i)
        if best is None:
            raise AssertionError("no optimal trajectory survived the search")
        agree, v, i = best
        trajectory = [v]
        for t in range(len(layers) - 1, 0, -1):
            v, i = layers[t][v][i][3]
            trajectory.append(v)
        trajectory.reverse()
        return agree, trajectory

    def optimal_trajectories(self, optimum: Optimum) -> Iterator[tuple[str, ...]]:
        """Every optimal trajectory from the optimum's start, in lexicographic index order.

        Lazy and output-sensitive: each branch it explores ends in at least one optimal
        trajectory (the suffix sets say so exactly). There can be very many; take what you need.
        """
        r = self._start_index(optimum.start)
        suffix = self.suffix_sets(r, optimum.value)
        masks, succ, ids = self.masks, self.succ, self.dom.node_ids
        last = self.steps - 1

        def alive(t: int, v: int, found: int) -> bool:
            return self.on_optimal(suffix, t, v, found)

        def walk(t: int, v: int, found: int, path: list[int]) -> Iterator[tuple[str, ...]]:
            if t == last:
                if found.bit_count() >= optimum.value:
                    yield tuple(ids[x] for x in path)
                return
            for u in succ[v]:
                merged = found | masks[t + 1][u]
                if alive(t + 1, u, merged):
                    path.append(u)
                    yield from walk(t + 1, u, merged, path)
                    path.pop()

        if alive(0, r, masks[0][r]):
            yield from walk(0, r, masks[0][r], [r])


_Item = tuple[int, int, int, int, Any]  # (d + |L|, a, d, L, parent)


def _count_first(item: _Item) -> tuple[int, int, int, int]:
    return (item[0], item[1], item[2], item[3])


def _agreement_first(item: _Item) -> tuple[int, int, int, int]:
    return (item[1], item[0], item[2], item[3])


_NUMPY_FROM = 48
"""Fronts of at least this many candidates are filtered with numpy (the loop is quadratic)."""


def _front(items: list[_Item], vector: bool) -> list[_Item]:
    """The items no other item dominates (``a' >= a`` and ``d' >= d + |L - L'|``), in order.

    ``items`` are sorted so that a dominating item always comes before those it dominates.
    """
    if vector and len(items) >= _NUMPY_FROM:
        import numpy as np

        n = len(items)
        live_found = np.fromiter((item[3] for item in items), dtype=np.uint64, count=n)
        dead = np.fromiter((item[2] for item in items), dtype=np.int64, count=n)
        agree = np.fromiter((item[1] for item in items), dtype=np.int64, count=n)
        not_live = ~live_found
        dominated = np.zeros(n, dtype=bool)
        block = max(1, 2_000_000 // n)
        for begin in range(1, n, block):
            # Only earlier items can dominate (the sort order), so rows meet columns [0, end).
            end = min(begin + block, n)
            rows = slice(begin, end)
            missing = np.bitwise_count(live_found[rows, None] & not_live[None, :end])
            beats = (agree[None, :end] >= agree[rows, None]) & (
                dead[None, :end] - dead[rows, None] >= missing
            )
            beats &= np.arange(end)[None, :] < np.arange(begin, end)[:, None]
            dominated[rows] = beats.any(axis=1)
        return [items[i] for i in np.flatnonzero(~dominated).tolist()]
    front: list[_Item] = []
    inverses: list[int] = []
    for item in items:
        _, agree_i, dead_i, live_i, _ = item
        for other, inverse in zip(front, inverses, strict=True):
            if other[1] >= agree_i and other[2] >= dead_i:
                missing = live_i & inverse
                if not missing or (other[2] > dead_i and missing.bit_count() <= other[2] - dead_i):
                    break
        else:
            front.append(item)
            inverses.append(~live_i)
    return front


def _beam_front(
    items: list[_Item], width: int, pairs: list[tuple[int, int]] | None, value: int
) -> list[_Item]:
    """The first ``width`` items of ``_front(items)`` that some suffix set of ``pairs``
    completes to ``value`` objects (``pairs`` None: no suffix test), without the rest."""
    front: list[_Item] = []
    inverses: list[int] = []
    for item in items:
        _, agree_i, dead_i, live_i, _ = item
        for other, inverse in zip(front, inverses, strict=True):
            if other[1] >= agree_i and other[2] >= dead_i:
                missing = live_i & inverse
                if not missing or (other[2] > dead_i and missing.bit_count() <= other[2] - dead_i):
                    break
        else:
            if pairs is not None and not any(
                dead_i + d + (live_i | bits).bit_count() >= value for bits, d in pairs
            ):
                # Not alive: neither is anything it dominates, so it need not join the front.
                continue
            front.append(item)
            if len(front) == width:
                break
            inverses.append(~live_i)
    return front


def _maximal(bucket: dict[int, int], vector: bool) -> list[tuple[int, int]]:
    """The non-dominated ``(L, d)`` pairs of ``L -> d``."""
    items: list[_Item] = [
        (dead + live_found.bit_count(), 0, dead, live_found, None)
        for live_found, dead in bucket.items()
    ]
    items.sort(key=_count_first, reverse=True)
    return [(item[3], item[2]) for item in _front(items, vector)]


class _ObjectFuture:
    """An object-aware bound on the agreement a TA state can still gain.

    ``future[t][v]`` (:meth:`EpisodeSearch._agreement_future`) ignores the objects, so on a
    large graph it bounds almost every state by T: the exact program then proves the beam's
    answer over tens of thousands of states. Here ``gain[t][v][o]`` is the most agreement after
    ``t`` of a walk from ``v`` through the optimal trajectories' nodes that finds object ``o``
    after ``t``. A state that has found ``d + |L|`` objects must find ``need = |O*| - d - |L|``
    more among ``live(t, v) - L``; whichever it finds, its agreement is at most the smallest
    of their ``gain``, so at most the ``need``-th largest ``gain`` among those candidates.
    One backward program per (trajectory, start), in numpy: objects x edges per timestep.

    A state is tested with one AND and a popcount: ``levels(t, v)[g]`` is the set of objects
    whose ``gain`` is at least ``g`` (built when (t, v) is first met)."""

    NONE = -(10**6)
    """``gain`` of an object no walk from there finds."""

    def __init__(self, value: int, objects: list[int], gain: Any, live: list[list[int]]) -> None:
        self.value = value
        self.objects = objects
        self.gain = gain  # (T, n, K) int64, or None when nothing constrains
        self.live = live
        self.top = int(gain.shape[0]) if gain is not None else 0  # gains are at most T - 1
        self._levels: dict[tuple[int, int], list[int]] = {}
        self._table: Any = None

    def table(self) -> Any:
        """:meth:`levels` of every (t, v) as one (T, n, T + 1) uint64 array (cached)."""
        if self._table is None:
            import numpy as np

            from real2sim.evaluate import compiled

            self._table = compiled.gain_levels(
                self.gain, np.array(self.objects, dtype=np.int64), self.top
            )
        return self._table

    @classmethod
    def of(
        cls, search: EpisodeSearch, agent: Sequence[int], suffix: _Suffixes, r: int
    ) -> _ObjectFuture:
        import numpy as np

        reachable = search._live[0][r]
        objects = [k for k in range(reachable.bit_length()) if reachable >> k & 1]
        steps, n = search.steps, len(search.succ)
        source, target, begins = search._edges()
        if not len(source) or not objects:  # a bound that never prunes (value 0)
            return cls(0, [], None, search._live)
        if search._compiled:
            from real2sim.evaluate import compiled

            begin, flat, masks = search._episode_arrays()[:3]
            gains = compiled.object_gains(
                begin,
                flat,
                masks,
                suffix.flat[0],
                np.array(agent, dtype=np.int64),
                np.array(objects, dtype=np.int64),
                cls.NONE,
            )
            return cls(suffix.value, objects, gains, search._live)
        found = search._found_table()[:, :, objects]  # (T, n, K)
        on = np.zeros((steps, n), dtype=bool)
        for t, layer in enumerate(suffix.layers):
            on[t, list(layer)] = True
        none = cls.NONE
        moves_none = np.array([not moves for moves in search.succ], dtype=bool)
        every = np.zeros(n, dtype=np.int64)  # the most agreement after t, any walk
        gains = np.full((steps, n, len(objects)), none, dtype=np.int64)
        for t in range(steps - 2, -1, -1):
            gain = gains[t + 1]
            usable = on[t, source] & on[t + 1, target]
            step = (target == agent[t + 1]).astype(np.int64)
            through_every = np.where(usable, step + every[target], none)
            through = np.where(found[t + 1][target], every[target][:, None], gain[target])
            through = np.where(usable[:, None], through + step[:, None], none)
            # Edges are grouped by source: the best per node is a segmented maximum.
            every = np.maximum.reduceat(through_every, begins)
            best = np.maximum(np.maximum.reduceat(through, begins, axis=0), none)
            every[moves_none] = none  # reduceat reads a node without moves as the next's
            best[moves_none] = none
            gains[t] = best
        return cls(suffix.value, objects, gains, search._live)

    def levels(self, t: int, v: int) -> list[int]:
        """``[g]``: the objects (bits) whose gain from (t, v) is at least ``g``, g = 0..T."""
        key = (t, v)
        known = self._levels.get(key)
        if known is None:
            top = self.top
            by_gain = [0] * (top + 1)
            for k, gain in zip(self.objects, self.gain[t, v].tolist(), strict=True):
                if gain >= 0:
                    by_gain[min(gain, top)] |= 1 << k
            for g in range(top - 1, -1, -1):
                by_gain[g] |= by_gain[g + 1]
            known = self._levels[key] = by_gain
        return known

    def prunes(self, t: int, v: int, live_found: int, dead: int, wanted: int) -> bool:
        """Can a state at (t, v) with ``(L, d)`` not gain ``wanted`` agreement after t?"""
        need = self.value - dead - live_found.bit_count()
        if need <= 0:
            return False
        levels = self.levels(t, v)
        at_least = levels[min(max(wanted, 0), self.top)] if wanted <= self.top else 0
        return (self.live[t][v] & ~live_found & at_least).bit_count() < need

    def bound(self, t: int, v: int, live_found: int, dead: int) -> int:
        """The most agreement after ``t`` of a state at (t, v) with ``(L, d)``."""
        need = self.value - dead - live_found.bit_count()
        if need <= 0:
            return -self.NONE  # no object constrains it: no bound from here
        candidates = self.live[t][v] & ~live_found
        levels = self.levels(t, v)
        for g in range(self.top, -1, -1):
            if (candidates & levels[g]).bit_count() >= need:
                return g
        return self.NONE


def _is_walk(trajectory: Sequence[int], succ: Sequence[Sequence[int]], start: int) -> bool:
    return trajectory[0] == start and all(b in succ[a] for a, b in pairwise(trajectory))


def solve(episode: Episode, start: str, no_stay: bool = False) -> Optimum:
    """The optimum of one (episode, start); see :class:`EpisodeSearch` to reuse tables."""
    return EpisodeSearch(episode, no_stay).optimum(start)


# ---------------------------------------------------------------------- reference


def enumerate_trajectories(
    episode: Episode, start: str, no_stay: bool = False
) -> Iterator[tuple[str, ...]]:
    """Every trajectory from ``start`` (``(degree + 1)^(T-1)`` of them): the paper's brute force."""
    dom = episode.dom
    succ = dom.successors(no_stay)
    ids = dom.node_ids
    last = episode.steps - 1

    def walk(t: int, v: int, path: list[int]) -> Iterator[tuple[str, ...]]:
        if t == last:
            yield tuple(ids[x] for x in path)
            return
        for u in succ[v]:
            path.append(u)
            yield from walk(t + 1, u, path)
            path.pop()

    yield from walk(0, dom.node_index(start), [dom.node_index(start)])


def brute_force(
    episode: Episode, start: str, no_stay: bool = False
) -> tuple[int, frozenset[tuple[str, ...]]]:
    """Reference optimum by full enumeration: ``(|O*|, the set of optimal trajectories)``."""
    best = -1
    optimal: set[tuple[str, ...]] = set()
    masks = episode.masks
    index = episode.dom.index
    for trajectory in enumerate_trajectories(episode, start, no_stay):
        found = 0
        for t, node in enumerate(trajectory):
            found |= masks[t][index[node]]
        score = found.bit_count()
        if score > best:
            best, optimal = score, {trajectory}
        elif score == best:
            optimal.add(trajectory)
    return best, frozenset(optimal)
