"""The node-set TA as an integer program: the partner of the branch and bound in
:func:`~real2sim.evaluate.set_alignment.set_alignment` (they take turns; see there).

Why a program: the branch and bound's bound ignores that a continuation must still collect
``|O*|`` objects, so on a large graph under random transit it can expand 10^5 prefixes to prove
an incumbent it found in the first hundred (x8F5xyUWy9e: 30 s for one (start, episode)). The
LP relaxation of the program below knows the objects, and HiGHS (in SciPy) closes those cases in
well under a second.

The program, over the time-expanded graph restricted to the (timestep, node) pairs on which an
optimal trajectory can be (the optimum's suffix sets):

* ``x[t, v]`` (binary): the trajectory is at ``v`` at timestep ``t``; exactly one per ``t``,
  ``x[0, r] = 1``, and ``x[t + 1, u] <= sum of x[t, v]`` over the predecessors ``v`` of ``u``
  (with one node per timestep, this makes the chosen pairs a walk under the run's move rule);
* ``f[o]`` (binary): object ``o`` is found, ``f[o] <= sum of x[t, v]`` over the pairs where
  ``o`` is, and ``sum f >= |O*|`` (so every solution is an optimal trajectory);
* ``z[v]`` (binary): node ``v`` is visited: ``z[v] <= sum_t x[t, v]`` for the agent's nodes
  (which the objective rewards) and ``z[v] >= x[t, v]`` for the others (which it penalises).

The objective is a ratio, ``shared / size``; Dinkelbach's method turns it into a sequence of
linear ones. With the incumbent ``a / b``, maximise ``b * shared - a * size`` (integer
coefficients) subject to it being at least 1: a solution is a trajectory with a better ratio
(the new incumbent, and solve again); infeasibility proves the incumbent. Telling the solver
that only a strictly better ratio counts lets it prune with it (0.01-0.6 s per solve on
x8F5xyUWy9e against 0.7-2.9 s without). One or two solves are typical.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from real2sim.evaluate.optimum import EpisodeSearch, Optimum

TIME_LIMIT_SECONDS = 4.0
"""What the program may spend on one (start, episode) in all; past it (and past the search's
budget) the best found is returned, inexact."""


class _Program:
    """The constraint matrix of one (start, episode); the objective changes per solve."""

    def __init__(self, search: EpisodeSearch, optimum: Optimum, agent_nodes: int) -> None:
        import numpy as np

        self.np = np
        r = search.dom.node_index(optimum.start)
        suffix = search.suffix_sets(r, optimum.value)
        layers = [sorted(layer) for layer in search.suffix_nodes(suffix)]
        layers[0] = [r]
        self.steps = len(layers)
        succ = search.succ
        self.pair_index: dict[tuple[int, int], int] = {}
        for t, layer in enumerate(layers):
            for v in layer:
                self.pair_index[(t, v)] = len(self.pair_index)
        self.layers = layers
        self.nodes = sorted({v for layer in layers for v in layer})
        first_node = len(self.pair_index)
        self.node_index = {v: first_node + i for i, v in enumerate(self.nodes)}
        where: dict[int, list[int]] = {}
        for (t, v), column in self.pair_index.items():
            bits = search.masks[t][v]
            while bits:
                low = bits & -bits
                where.setdefault(low.bit_length() - 1, []).append(column)
                bits ^= low
        first_object = first_node + len(self.nodes)
        object_index = {o: first_object + i for i, o in enumerate(sorted(where))}
        self.columns = first_object + len(object_index)
        self.agent = {v for v in self.nodes if agent_nodes >> v & 1}

        rows: list[int] = []
        cols: list[int] = []
        values: list[float] = []
        lower: list[float] = []
        upper: list[float] = []

        def add(entries: Sequence[tuple[int, float]], low: float, high: float) -> None:
            row = len(lower)
            for column, value in entries:
                rows.append(row)
                cols.append(column)
                values.append(value)
            lower.append(low)
            upper.append(high)

        pair = self.pair_index
        for t, layer in enumerate(layers):
            add([(pair[(t, v)], 1.0) for v in layer], 1.0, 1.0)
        for t in range(self.steps - 1):
            following = set(layers[t + 1])
            for u in layers[t + 1]:
                predecessors = [v for v in layers[t] if u in succ[v]]
                add(
                    [(pair[(t + 1, u)], 1.0)] + [(pair[(t, v)], -1.0) for v in predecessors],
                    -np.inf,
                    0.0,
                )
            # Redundant for integer points (the walk goes on), but it tightens the relaxation.
            for v in layers[t]:
                successors = [u for u in succ[v] if u in following]
                add(
                    [(pair[(t, v)], 1.0)] + [(pair[(t + 1, u)], -1.0) for u in successors],
                    -np.inf,
                    0.0,
                )
        for v in self.nodes:
            visits = [pair[(t, v)] for t in range(self.steps) if (t, v) in pair]
            z = self.node_index[v]
            if v in self.agent:
                add([(z, 1.0)] + [(k, -1.0) for k in visits], -np.inf, 0.0)
            else:
                for k in visits:
                    add([(z, 1.0), (k, -1.0)], 0.0, np.inf)
        for o, columns in where.items():
            add([(object_index[o], 1.0)] + [(k, -1.0) for k in columns], -np.inf, 0.0)
        add([(column, 1.0) for column in object_index.values()], float(optimum.value), np.inf)

        from scipy.sparse import coo_array

        self.matrix = coo_array((values, (rows, cols)), shape=(len(lower), self.columns)).tocsr()
        self.lower = np.array(lower)
        self.upper = np.array(upper)

    def solve(self, shared: int, size: int, seconds: float) -> tuple[list[int] | None, bool]:
        """The best trajectory for ``size * shared' - shared * size'`` (None if the solver
        found none in time) and whether the solver proved it best."""
        from scipy.optimize import Bounds, LinearConstraint, milp

        np = self.np
        cost = np.zeros(self.columns)
        for v in self.nodes:
            # milp minimises: reward the agent's nodes, penalise the others.
            cost[self.node_index[v]] = -(size - shared) if v in self.agent else shared
        # Only a strictly better ratio is of use: say so, and the solver prunes with it.
        better = LinearConstraint(cost.reshape(1, -1), -np.inf, -1.0)
        result: Any = milp(
            cost,
            constraints=[LinearConstraint(self.matrix, self.lower, self.upper), better],
            integrality=np.ones(self.columns),
            bounds=Bounds(0.0, 1.0),
            options={"time_limit": max(seconds, 0.01), "mip_rel_gap": 0.0},
        )
        if result.status == 2:  # infeasible: nothing beats the incumbent
            return None, True
        if result.x is None:
            return None, False
        path = []
        for t, layer in enumerate(self.layers):
            chosen = [v for v in layer if result.x[self.pair_index[(t, v)]] > 0.5]
            if len(chosen) != 1:
                return None, False
            path.append(chosen[0])
        return path, result.status == 0


class Prover:
    """The program of one (start, episode, agent trajectory), built on its first attempt and
    kept for the next (the search may improve the incumbent in between)."""

    def __init__(self, search: EpisodeSearch, optimum: Optimum, agent_nodes: int) -> None:
        self.search = search
        self.optimum = optimum
        self.agent_nodes = agent_nodes
        self.program: _Program | None = None
        self.solves = 0

    def attempt(
        self, incumbent: Sequence[int], seconds: float, keep_unproven: bool = True
    ) -> tuple[list[int], bool]:
        """The best optimal trajectory found from ``incumbent`` (node indices) in at most
        ``seconds``, and whether it is proven the best (False: the time ran out, or the
        solver returned something that is not an optimal trajectory). ``keep_unproven`` False
        gives back ``incumbent`` itself unless the attempt ends in a proof: what the search
        goes on from then does not depend on how fast this machine is."""
        import time

        from real2sim.evaluate.set_alignment import is_optimal_path, overlap_of

        deadline = time.perf_counter() + seconds
        if self.program is None:
            self.program = _Program(self.search, self.optimum, self.agent_nodes)
        r = self.search.dom.node_index(self.optimum.start)
        best = list(incumbent)
        shared, size = overlap_of(best, self.agent_nodes)
        proven = True
        while shared < size:
            left = deadline - time.perf_counter()
            if left <= 0:
                proven = False
                break
            path, proven = self.program.solve(shared, size, left)
            self.solves += 1
            if path is None:
                break
            if not is_optimal_path(self.search, path, r, self.optimum.value):
                proven = False
                break
            new_shared, new_size = overlap_of(path, self.agent_nodes)
            if new_shared * size <= shared * new_size:
                break
            best, shared, size = path, new_shared, new_size
        if not proven and not keep_unproven:
            return list(incumbent), False
        return best, proven
