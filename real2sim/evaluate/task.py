"""The multi-object finding task on a DOM: the graph indexed for search, episodes, trajectories.

The rules (paper, "Task: Multi-Object Finding"), exactly as every module here applies them:

* A **trajectory** ``tau`` is a list of ``T`` node ids, ``tau(1) .. tau(T)``; ``T`` is the DOM's
  ``steps``. The agent starts at the start node ``r``: ``tau(1) = r``.
* **Moves**: ``tau(t+1)`` is a neighbour of ``tau(t)`` or ``tau(t)`` itself (staying). With
  ``no_stay`` staying is forbidden and ``tau(t+1)`` must be a neighbour.
* **Finding**: at timestep ``t`` the agent finds the portable objects whose path is at its node:
  ``O(tau, t) = {o : P_o(t) = tau(t)}``, with ``P_o(t) = paths[o][t-1]`` (the DOM's convention).
  The objects at ``r`` at ``t = 1`` count.
* **Score**: ``|O_tau|`` with ``O_tau = O(tau, 1) | ... | O(tau, T)``, the distinct objects found.
* **Perception**: a DOM seen through a detector (:meth:`DomView.perceived`) keeps the graph and
  the true positions, but an object is found at a node only where the detector detects it:
  ``O(tau, t) = {o : P_o(t) = tau(t) and o is detectable at tau(t)}`` (see
  :mod:`~real2sim.evaluate.perception`). Finding, observations and the optimum all use it.

Internally nodes are integers (their order in the DOM's ``graph.nodes``) and sets of objects are
bitsets held in Python ints (bit ``k`` is the ``k``-th object of the DOM's ``objects`` list).
"""

from __future__ import annotations

import copy
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

from real2sim import documents
from real2sim.errors import DocumentError, GraphError, InputError


def dom_content_sha256(document: Mapping[str, Any]) -> str:
    """A hash of what a DOM *is* (graph, objects, T, episodes), not of who wrote it when."""
    return documents.sha256_json(
        {
            "graph": document["graph"],
            "objects": [entry["name"] for entry in document["objects"]],
            "steps": document["steps"],
            "episodes": [episode["paths"] for episode in document["episodes"]],
        }
    )


class DomView:
    """A DOM document indexed for evaluation: node indices, neighbours, hop distances, episodes.

    Built once per DOM; episodes and successor tables are computed on first use and cached.
    """

    def __init__(self, document: Mapping[str, Any], source: str = "<dom>") -> None:
        if str(document.get("format", "")) != "real2sim/dom":
            raise DocumentError(
                f"{source}: field 'format' is {document.get('format')!r}, expected real2sim/dom."
            )
        self.document = document
        self.source = source
        graph = document["graph"]
        self.node_ids: tuple[str, ...] = tuple(str(node["id"]) for node in graph["nodes"])
        self.index: dict[str, int] = {node: i for i, node in enumerate(self.node_ids)}
        neighbours: list[set[int]] = [set() for _ in self.node_ids]
        self._distance: dict[tuple[int, int], float] = {}
        for edge in graph["edges"]:
            a, b = self.index[str(edge["source"])], self.index[str(edge["target"])]
            if a == b:
                continue
            neighbours[a].add(b)
            neighbours[b].add(a)
            weight = float(edge.get("distance", 1.0))
            self._distance[(a, b)] = self._distance[(b, a)] = weight
        self.neighbours: tuple[tuple[int, ...], ...] = tuple(tuple(sorted(n)) for n in neighbours)
        self.objects: tuple[str, ...] = tuple(str(entry["name"]) for entry in document["objects"])
        self.steps: int = int(document["steps"])
        self.num_episodes: int = len(document["episodes"])
        params = document.get("params", {})
        self.scenario: str = str(params.get("scenario", "unknown"))
        self.visible: tuple[int, ...] | None = None
        """Per node index, the bitset of the objects a perception detects there; None: every
        object at a node is found (perfect perception)."""
        self._episodes: dict[int, Episode] = {}
        self._successors: dict[bool, tuple[tuple[int, ...], ...]] = {}

    def __repr__(self) -> str:
        return (
            f"DomView({self.source!r}, scenario={self.scenario!r}, nodes={len(self.node_ids)}, "
            f"objects={len(self.objects)}, steps={self.steps}, episodes={self.num_episodes})"
        )

    def perceived(self, visible: Sequence[int], source: str) -> DomView:
        """This DOM as a perception sees it: the same graph, positions and :attr:`sha256` (so
        policies trained on the DOM are its policies), but object ``k`` is found at node index
        ``v`` only when bit ``k`` of ``visible[v]`` is set."""
        view = copy.copy(self)  # shares the graph's tables; episodes are made anew
        view.visible = tuple(visible)
        view.source = source
        view._episodes = {}
        return view

    @cached_property
    def sha256(self) -> str:
        """:func:`dom_content_sha256` of the document (the key trained policies are cached by)."""
        return dom_content_sha256(self.document)

    @property
    def graph_sha256(self) -> str:
        return str(
            self.document.get("graph_sha256") or documents.sha256_json(self.document["graph"])
        )

    def successors(self, no_stay: bool = False) -> tuple[tuple[int, ...], ...]:
        """Per node index, the node indices the agent may be at next, ascending."""
        table = self._successors.get(no_stay)
        if table is None:
            if no_stay:
                table = self.neighbours
            else:
                table = tuple(tuple(sorted((v, *near))) for v, near in enumerate(self.neighbours))
            self._successors[no_stay] = table
        return table

    def moves(self, node: str, no_stay: bool = False) -> tuple[str, ...]:
        """The node ids the agent may move to from ``node`` (itself included unless no_stay)."""
        return tuple(self.node_ids[u] for u in self.successors(no_stay)[self.node_index(node)])

    def node_index(self, node: str) -> int:
        try:
            return self.index[node]
        except KeyError:
            raise GraphError(f"{self.source}: {node!r} is not a node of the DOM's graph.") from None

    def distance(self, a: int, b: int) -> float:
        """The edge ``distance`` between two adjacent node indices."""
        return self._distance[(a, b)]

    @cached_property
    def hops(self) -> tuple[tuple[int, ...], ...]:
        """All-pairs hop distances (breadth-first); -1 where no path exists."""
        table: list[tuple[int, ...]] = []
        for source in range(len(self.node_ids)):
            dist = [-1] * len(self.node_ids)
            dist[source] = 0
            queue = deque([source])
            while queue:
                v = queue.popleft()
                for u in self.neighbours[v]:
                    if dist[u] < 0:
                        dist[u] = dist[v] + 1
                        queue.append(u)
            table.append(tuple(dist))
        return tuple(table)

    @cached_property
    def diameter(self) -> int:
        """The largest finite hop distance between two nodes (0 for a graph without edges)."""
        return max((d for row in self.hops for d in row), default=0)

    def step_towards(self, v: int, target: int, no_stay: bool = False) -> int:
        """The successor of ``v`` on a shortest hop path to ``target`` (lowest index on ties)."""
        if v == target and not no_stay:
            return v
        hops = self.hops
        best: tuple[int, int] | None = None
        for u in self.successors(no_stay)[v]:
            d = hops[u][target]
            if d < 0:
                continue
            if best is None or d < best[0]:
                best = (d, u)
        return best[1] if best is not None else self.successors(no_stay)[v][0]

    def episode(self, index: int) -> Episode:
        """Episode ``index`` (0-based position in the DOM's ``episodes`` list)."""
        if not 0 <= index < self.num_episodes:
            raise InputError(
                f"{self.source}: episode index {index} out of range (the DOM has "
                f"{self.num_episodes} episodes)."
            )
        episode = self._episodes.get(index)
        if episode is None:
            entry = self.document["episodes"][index]
            paths = entry["paths"]
            positions: list[tuple[int, ...]] = []
            for t in range(self.steps):
                positions.append(tuple(self.index[paths[name][t]] for name in self.objects))
            episode = Episode(
                dom=self,
                index=index,
                number=int(entry["episode"]),
                positions=tuple(positions),
                visible=self.visible,
            )
            self._episodes[index] = episode
        return episode


@dataclass(frozen=True, eq=False)
class Episode:
    """One episode of a DOM: where every object is at every timestep."""

    dom: DomView
    index: int
    """0-based position in the DOM's episode list."""
    number: int
    """The DOM's ``episode`` field (1-based)."""
    positions: tuple[tuple[int, ...], ...]
    """``positions[t-1][k]``: node index of object ``k`` at timestep ``t``."""
    visible: tuple[int, ...] | None = None
    """The DOM's :attr:`DomView.visible`: what can be found at each node (None: all)."""
    _masks: list[tuple[int, ...]] = field(default_factory=list, repr=False)

    @property
    def steps(self) -> int:
        return len(self.positions)

    @property
    def objects(self) -> tuple[str, ...]:
        return self.dom.objects

    @property
    def masks(self) -> list[tuple[int, ...]]:
        """``masks[t-1][v]``: bitset of the objects found at node index ``v`` at timestep ``t``:
        those there, or with a perception those there that it detects."""
        if not self._masks:
            n = len(self.dom.node_ids)
            for at_t in self.positions:
                row = [0] * n
                for k, v in enumerate(at_t):
                    row[v] |= 1 << k
                if self.visible is not None:
                    row = [bits & seen for bits, seen in zip(row, self.visible, strict=True)]
                self._masks.append(tuple(row))
        return self._masks

    def objects_at(self, t: int, node: str) -> tuple[str, ...]:
        """The objects found at ``node`` at timestep ``t`` (1-based), in the DOM's object order
        (with a perception: those it detects there)."""
        return self.names(self.masks[t - 1][self.dom.node_index(node)])

    def names(self, bits: int) -> tuple[str, ...]:
        """The object names of a bitset."""
        return tuple(name for k, name in enumerate(self.objects) if bits >> k & 1)

    def found_bits(self, trajectory: Sequence[int]) -> int:
        """The bitset ``O_tau`` of an index trajectory."""
        masks = self.masks
        found = 0
        for t, v in enumerate(trajectory):
            found |= masks[t][v]
        return found

    def found_per_step(self, trajectory: Sequence[str]) -> list[tuple[str, ...]]:
        """For t = 1..T, the objects found *for the first time* at t along ``trajectory``."""
        masks = self.masks
        found = 0
        result: list[tuple[str, ...]] = []
        for t, node in enumerate(trajectory):
            new = masks[t][self.dom.node_index(node)] & ~found
            found |= new
            result.append(self.names(new))
        return result

    def score(self, trajectory: Sequence[str]) -> int:
        """``|O_tau|``: the distinct objects found along ``trajectory``."""
        return self.found_bits([self.dom.node_index(node) for node in trajectory]).bit_count()


def check_trajectory(
    dom: DomView, trajectory: Sequence[str], start: str | None = None, no_stay: bool = False
) -> list[int]:
    """Check a trajectory against the rules; return it as node indices.

    Raises InputError naming the first timestep that breaks a rule.
    """
    if len(trajectory) != dom.steps:
        raise InputError(
            f"a trajectory must have T = {dom.steps} nodes (timesteps 1..T), got {len(trajectory)}."
        )
    indices = [dom.node_index(node) for node in trajectory]
    if start is not None and trajectory[0] != start:
        raise InputError(f"the trajectory starts at {trajectory[0]!r}, not at {start!r} (t=1).")
    successors = dom.successors(no_stay)
    for t in range(1, len(indices)):
        if indices[t] not in successors[indices[t - 1]]:
            rule = "a neighbour" if no_stay else "a neighbour or the same node"
            raise InputError(
                f"timestep {t + 1}: {trajectory[t]!r} is not {rule} of {trajectory[t - 1]!r}."
            )
    return indices
