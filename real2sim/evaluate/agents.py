"""Navigation agents for multi-object finding, and the loop that runs one through an episode.

An agent is a small object (subclass :class:`Agent`, or anything with the same methods)::

    start_trial(dom, start)        a trial begins: E episodes from the same start node
    reset(dom, episode, start)     an episode begins (``episode`` is the DOM's 1-based number)
    act(observation) -> node id    choose tau(t+1) from ``observation.moves`` (t = 1..T-1)
    finish(observation)            the episode ended; the observation of timestep T

Memory across the episodes of a trial is allowed (the transit-aware agents rely on it); an
agent that must not remember clears its state in ``reset``. An :class:`Observation` carries
what the agent perceives at its node; ``observation.episode`` also gives the true positions of
every object, which only *privileged* agents (the Oracle, and the TAP RL agents whose
observation is the supplement's per-node object counts) may read.

Built in: ``random``, ``oracle`` (greedy, privileged: steps towards the nearest unfound object),
``tap`` (transit-aware heuristic, not privileged: plans on the object sightings of earlier
episodes of the trial), and ``ppo`` / ``tap-ppo`` / ``ppo-dist`` (MaskablePPO policies, see
:mod:`real2sim.evaluate.rewards` and :mod:`real2sim.evaluate.env`). A user's own agent is
loaded and guarded by :mod:`real2sim.evaluate.user_agents`.
"""

from __future__ import annotations

import random
from collections import defaultdict
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from real2sim.errors import AgentError, InputError
from real2sim.evaluate.task import DomView, Episode

if TYPE_CHECKING:
    from collections.abc import Callable

BUILTIN_AGENTS: tuple[str, ...] = ("random", "oracle", "tap", "ppo", "tap-ppo", "ppo-dist")
LEARNED_AGENTS: tuple[str, ...] = ("ppo", "tap-ppo", "ppo-dist")
"""The MaskablePPO agents (:data:`real2sim.evaluate.rewards.LEARNED` describes each)."""


@dataclass(frozen=True)
class Observation:
    """What the agent knows at timestep ``t``."""

    t: int
    """The current timestep, 1..T."""
    steps: int
    """T."""
    node: str
    """tau(t), where the agent is."""
    moves: tuple[str, ...]
    """The allowed tau(t+1): neighbours, and ``node`` itself unless staying is forbidden."""
    seen: tuple[str, ...]
    """The portable objects at ``node`` at ``t`` (found now or before)."""
    found: frozenset[str]
    """Every object found so far, including at ``t``."""
    objects: tuple[str, ...]
    """The target objects of the DOM."""
    episode: Episode
    """Privileged: the episode itself (``episode.positions``). Honest agents do not read it."""

    @property
    def remaining(self) -> int:
        """Timesteps still to come after this one."""
        return self.steps - self.t


class Agent:
    """Base class of agents; subclasses override :meth:`act` and whatever else they need."""

    name = "agent"
    privileged = False
    """True if :meth:`act` reads ``observation.episode`` (documented, not enforced)."""

    def start_trial(self, dom: DomView, start: str) -> None:
        """A trial of E episodes from ``start`` begins on ``dom``."""

    def reset(self, dom: DomView, episode: int, start: str) -> None:
        """Episode ``episode`` (1-based DOM number) begins at ``start``."""

    def act(self, observation: Observation) -> str:
        raise NotImplementedError

    def finish(self, observation: Observation) -> None:
        """The episode ended; ``observation`` is that of timestep T."""


@dataclass(frozen=True)
class EpisodeRun:
    """One agent's episode: its trajectory and what it found when."""

    trajectory: tuple[str, ...]
    found_per_step: tuple[tuple[str, ...], ...]
    """``found_per_step[t-1]``: objects found for the first time at timestep t."""

    @property
    def found(self) -> int:
        """``|O_tau|``."""
        return sum(len(names) for names in self.found_per_step)


def run_episode(agent: Agent, episode: Episode, start: str, no_stay: bool = False) -> EpisodeRun:
    """Run ``agent`` for T timesteps of ``episode`` from ``start`` (the agent's ``reset`` is
    called here; ``start_trial`` is the caller's, once per trial)."""
    dom = episode.dom
    v = dom.node_index(start)
    agent.reset(dom, episode.number, start)
    masks = episode.masks
    successors = dom.successors(no_stay)
    trajectory = [start]
    found_bits = masks[0][v]
    found_per_step = [episode.names(found_bits)]
    found_names = frozenset(found_per_step[0])
    steps = episode.steps

    def observe(t: int) -> Observation:
        return Observation(
            t=t,
            steps=steps,
            node=dom.node_ids[v],
            moves=tuple(dom.node_ids[u] for u in successors[v]),
            seen=episode.names(masks[t - 1][v]),
            found=found_names,
            objects=dom.objects,
            episode=episode,
        )

    observation = observe(1)
    for t in range(1, steps):
        choice = agent.act(observation)
        u = dom.index.get(choice) if isinstance(choice, str) else None
        if u is None or u not in successors[v]:
            allowed = ", ".join(observation.moves)
            raise AgentError(
                f"agent {agent.name!r} moved from {observation.node!r} to {choice!r} at "
                f"timestep {t}; allowed moves are: {allowed}."
            )
        v = u
        trajectory.append(dom.node_ids[v])
        new = masks[t][v] & ~found_bits
        found_bits |= new
        found_per_step.append(episode.names(new))
        if new:
            found_names = found_names | set(found_per_step[-1])
        observation = observe(t + 1)
    agent.finish(observation)
    return EpisodeRun(tuple(trajectory), tuple(found_per_step))


# ---------------------------------------------------------------------- built-in agents


class RandomAgent(Agent):
    """Picks uniformly among the allowed moves; seeded by (seed, start, episode), so the same
    start and episode number give the same walk on every DOM of a graph."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed
        self._rng = random.Random(seed)

    def reset(self, dom: DomView, episode: int, start: str) -> None:
        self._rng = random.Random(f"{self.seed}:{start}:{episode}")

    def act(self, observation: Observation) -> str:
        return observation.moves[self._rng.randrange(len(observation.moves))]


class OracleAgent(Agent):
    """The paper's greedy Oracle: knows where every object is now and steps towards the
    nearest unfound one (hops; ties: more unfound objects there, then graph order)."""

    name = "oracle"
    privileged = True

    def act(self, observation: Observation) -> str:
        episode = observation.episode
        dom = episode.dom
        v = dom.index[observation.node]
        no_stay = observation.node not in observation.moves
        hops = dom.hops[v]
        unfound_at: dict[int, int] = defaultdict(int)
        for name, node in zip(episode.objects, episode.positions[observation.t - 1], strict=True):
            if name not in observation.found and hops[node] >= 0:
                unfound_at[node] += 1
        if not unfound_at:
            return observation.node if not no_stay else observation.moves[0]
        target = min(unfound_at, key=lambda node: (hops[node], -unfound_at[node], node))
        return dom.node_ids[dom.step_towards(v, target, no_stay)]


class TransitAwareAgent(Agent):
    """``tap``: the TAP idea without learning. Not privileged: it only uses what it saw.

    Memory, over the episodes of a trial: per object, at which (timestep, node) it was seen,
    and how often each (timestep, node) was observed at all. Each step it scores nodes by the
    estimated number of unfound objects there when it could arrive
    (``P_o(node, t) = max(seen at node at t+-1 / looks, seen at node / looks / 2)``), and nodes
    not looked at in this episode (or not for ``revisit`` steps) by an exploration bonus that
    grows with how often objects were seen there; scores are discounted by travel time
    (``discount ** hops``) and it steps towards the best node on a shortest path.
    """

    name = "tap"

    def __init__(
        self, seed: int = 0, discount: float = 0.85, exploration: float = 0.3, revisit: int = 6
    ) -> None:
        self.seed = seed
        self.discount = discount
        self.exploration = exploration
        self.revisit = revisit
        self._rng = random.Random(seed)
        self._clear()

    def _clear(self) -> None:
        # object -> (t, node) -> times seen there; (t, node) -> times observed
        self._seen_at: dict[str, dict[tuple[int, int], int]] = defaultdict(dict)
        self._observed: dict[tuple[int, int], int] = defaultdict(int)
        self._seen_node: dict[str, dict[int, int]] = defaultdict(dict)  # object -> node -> times
        self._observed_node: dict[int, int] = defaultdict(int)
        self._sightings_node: dict[int, int] = defaultdict(int)  # node -> objects seen, total
        self._recent: dict[int, int] = {}  # node -> last timestep observed in this episode
        self._dom_key: int | None = None

    def start_trial(self, dom: DomView, start: str) -> None:
        self._clear()
        self._dom_key = id(dom)

    def reset(self, dom: DomView, episode: int, start: str) -> None:
        if self._dom_key != id(dom):  # used without start_trial: a trial per DOM
            self._clear()
            self._dom_key = id(dom)
        self._rng = random.Random(f"{self.seed}:{start}:{episode}")
        self._recent = {}

    def _record(self, observation: Observation, v: int) -> None:
        key = (observation.t, v)
        self._observed[key] += 1
        self._observed_node[v] += 1
        self._recent[v] = observation.t
        self._sightings_node[v] += len(observation.seen)
        for name in observation.seen:
            self._seen_at[name][key] = self._seen_at[name].get(key, 0) + 1
            self._seen_node[name][v] = self._seen_node[name].get(v, 0) + 1

    def finish(self, observation: Observation) -> None:
        dom = observation.episode.dom
        self._record(observation, dom.index[observation.node])

    def _estimate(self, name: str, node: int, t: int) -> float:
        seen_at, observed = self._seen_at.get(name, {}), self._observed
        hits = sum(seen_at.get((s, node), 0) for s in (t - 1, t, t + 1))
        looks = sum(observed.get((s, node), 0) for s in (t - 1, t, t + 1))
        at_time = hits / (looks + 1)
        seen_node = self._seen_node.get(name, {})
        anywhere = seen_node.get(node, 0) / (self._observed_node.get(node, 0) + 2)
        return max(at_time, anywhere / 2)

    def act(self, observation: Observation) -> str:
        dom = observation.episode.dom  # the graph only: positions are never read
        v = dom.index[observation.node]
        self._record(observation, v)
        no_stay = observation.node not in observation.moves
        hops = dom.hops[v]
        t = observation.t
        unfound = [name for name in observation.objects if name not in observation.found]
        if not unfound:
            return observation.node if not no_stay else observation.moves[0]
        best: tuple[float, int, int] | None = None  # (score, -hops, -node) maximised

        def consider(score: float, node: int) -> None:
            nonlocal best
            candidate = (score, -hops[node], -node)
            if best is None or candidate > best:
                best = candidate

        habit_nodes: set[int] = set()
        for name in unfound:
            habit_nodes.update(self._seen_node.get(name, {}))
        for node in habit_nodes:
            distance = hops[node]
            arrival = t + max(1, distance)
            if distance < 0 or arrival > observation.steps:
                continue
            value = sum(self._estimate(name, node, arrival) for name in unfound)
            last = self._recent.get(node)
            if last is not None and arrival - last <= 2:
                value *= 0.5  # just looked there: none of these objects was there
            consider(value * self.discount ** max(1, distance), node)
        share = self.exploration * len(unfound) / len(observation.objects)
        for node, distance in enumerate(hops):
            if distance <= 0 or t + distance > observation.steps:
                continue
            last = self._recent.get(node)
            if last is not None and t - last < self.revisit:
                continue
            looks = self._observed_node.get(node, 0)
            richness = min(1.0, self._sightings_node.get(node, 0) / (looks + 1)) if looks else 0.5
            consider(share * (0.5 + richness) * self.discount**distance, node)
        if best is None or (best[2] == -v and no_stay):
            moves = self._unvisited_moves(observation)
            return moves[self._rng.randrange(len(moves))]
        return dom.node_ids[dom.step_towards(v, -best[2], no_stay)]

    def _unvisited_moves(self, observation: Observation) -> tuple[str, ...]:
        """Moves to nodes not yet observed in this episode, else all moves."""
        dom = observation.episode.dom
        fresh = tuple(node for node in observation.moves if dom.index[node] not in self._recent)
        return fresh or observation.moves


AGENT_FACTORIES: dict[str, Callable[..., Agent]] = {
    "random": RandomAgent,
    "oracle": lambda seed=0, **_: OracleAgent(),
    "tap": TransitAwareAgent,
}
"""The built-in agents that need no training, by name: a plain dict, so another family of
agents (e.g. LLM agents) can add its entries."""


def make_agent(name: str, seed: int = 0, **options: Any) -> Agent:
    """A built-in agent that needs no training (:data:`AGENT_FACTORIES`)."""
    from real2sim.evaluate import llm  # noqa: F401  (registers lgx-embed, tap-lgx-embed)

    key = name.strip().lower()
    if key in LEARNED_AGENTS:
        raise InputError(
            f"agent {name!r} is a learned policy: train it on a DOM first "
            "(real2sim.evaluate.env.train_policy) or let evaluate() do it."
        )
    factory = AGENT_FACTORIES.get(key)
    if factory is None:
        known = ", ".join(dict.fromkeys([*AGENT_FACTORIES, *LEARNED_AGENTS]))
        raise InputError(f"unknown agent {name!r}; built-in agents: {known}.")
    return factory(seed=seed, **options)
