"""An object's walk: its node sequence, and the shortest paths it takes between destinations.

The paths are the very ones ``networkx.single_source_dijkstra_path`` gives (ties included), so
DOMs stay byte-identical, but each is computed on demand with bounded memory: a source's
Dijkstra runs only until the target asked for is settled, resumes when a farther one is asked,
and only the searches of the most recently used sources are kept.
"""

from __future__ import annotations

import heapq
import random
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from real2sim.errors import GraphError
from real2sim.strict_json import shown

if TYPE_CHECKING:
    import networkx as nx

# Timesteps an object stays at a destination (the supplement: "either 2 or 3 timesteps").
STAY_CHOICES: tuple[int, ...] = (2, 3)

SEARCH_BUDGET = 2_000_000
"""Node slots (about 40 bytes each) the kept searches may hold together: every source of a
small graph, a few hundred of a 10k-node one, at least one whatever the size."""


class _Search:
    """One source's Dijkstra, networkx's ``_dijkstra_multisource`` step for step so that ties
    go the same way: nodes settle in (distance, push order) order, and a node's predecessor is
    the first settled neighbour that gave it its final distance. Nodes are graph indices."""

    __slots__ = ("fringe", "predecessor", "pushes", "settled", "source", "tentative")

    def __init__(self, source: int, size: int) -> None:
        self.source = source
        self.tentative: list[Any] = [None] * size  # networkx's `seen`
        self.settled = bytearray(size)  # networkx's `dist` keys
        self.predecessor = [-1] * size
        self.pushes = 0  # networkx's `count()`: ties in distance settle in push order
        self.tentative[source] = 0
        self.fringe: list[tuple[Any, int, int]] = [(0, 0, source)]

    def settle(self, goal: int, adjacency: list[list[tuple[int, Any]]]) -> bool:
        """Run until ``goal`` is settled (True) or the fringe is empty (False: unreachable).

        A settled node's neighbours are relaxed before returning, unlike networkx's early stop,
        so that the state is exactly that of a full run and can be resumed for other goals.
        A settled neighbour needs no test: its distance is final, so it is never improved.
        """
        fringe, tentative, settled = self.fringe, self.tentative, self.settled
        predecessor, pushes = self.predecessor, self.pushes
        pop, push = heapq.heappop, heapq.heappush
        while fringe and not settled[goal]:
            distance, _, node = pop(fringe)
            if settled[node]:
                continue
            settled[node] = 1
            for neighbour, cost in adjacency[node]:
                reached = distance + cost
                best = tentative[neighbour]
                if best is None or reached < best:
                    tentative[neighbour] = reached
                    predecessor[neighbour] = node
                    pushes += 1
                    push(fringe, (reached, pushes, neighbour))
        self.pushes = pushes
        return bool(settled[goal])

    def path_to(self, goal: int) -> list[int]:
        path = [goal]
        while path[-1] != self.source:
            path.append(self.predecessor[path[-1]])
        path.reverse()
        return path


class ShortestPaths:
    """Shortest paths by edge ``distance``, as networkx's Dijkstra gives them, on demand.

    ``budget`` bounds the node slots of the searches kept (least recently used go first).
    """

    def __init__(self, graph: nx.Graph, budget: int = SEARCH_BUDGET) -> None:
        self._nodes = list(graph)
        self._index = {node: index for index, node in enumerate(self._nodes)}
        multigraph = graph.is_multigraph()
        self._adjacency: list[list[tuple[int, Any]]] = []
        for node in self._nodes:
            edges = []
            for neighbour, data in graph.adj[node].items():
                # networkx's weight function for weight="distance"; None hides an edge
                if multigraph:
                    cost = min(attr.get("distance", 1) for attr in data.values())
                else:
                    cost = data.get("distance", 1)
                if cost is not None:
                    edges.append((self._index[neighbour], cost))
            self._adjacency.append(edges)
        self._kept = max(1, budget // max(1, len(self._nodes)))
        self._searches: OrderedDict[int, _Search] = OrderedDict()

    def __call__(self, source: str, target: str) -> list[str]:
        start, goal = self._index[source], self._index[target]
        search = self._searches.pop(start, None)
        if search is None:
            while len(self._searches) >= self._kept:
                self._searches.popitem(last=False)
            search = _Search(start, len(self._nodes))
        self._searches[start] = search
        if not search.settle(goal, self._adjacency):
            raise GraphError(f"no path from node {shown(source)} to node {shown(target)}.")
        return [self._nodes[index] for index in search.path_to(goal)]


def object_path(
    rng: random.Random,
    candidates: Sequence[str],
    steps: int,
    shortest_path: ShortestPaths,
    static: bool = False,
    component_of: Mapping[str, int] | None = None,
) -> list[str]:
    """One object's node sequence of length ``steps`` (the supplement's algorithm)."""
    first = candidates[rng.randrange(len(candidates))]
    if static:
        return [first] * steps
    if component_of is not None:
        # A disconnected graph: the object keeps to the component it starts in.
        home = component_of[first]
        candidates = [node for node in candidates if component_of[node] == home]
    path: list[str] = [first] * STAY_CHOICES[rng.randrange(len(STAY_CHOICES))]
    current = first
    while len(path) < steps:
        target = candidates[rng.randrange(len(candidates))]
        if target != current:
            path.extend(shortest_path(current, target)[1:-1])
        path.extend([target] * STAY_CHOICES[rng.randrange(len(STAY_CHOICES))])
        current = target
    del path[steps:]
    return path
