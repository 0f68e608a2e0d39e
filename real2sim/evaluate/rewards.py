"""The learned agents as the paper specifies them: each one's reward terms and observation.

The terms, after a step to node ``v`` at timestep ``t`` (:func:`step_reward`):

* ``R_dist = -alpha * hops(v, nearest unfound object at t)``. Paper: "Standard RL-based
  embodied navigation agents are trained with a reward to penalize the agent for being too far
  from the target: R_dist = -alpha ||v_c - v_o||". The paper gives no alpha. With
  ``distance_per="episode"`` the hops are divided by the graph's diameter and by ``T - 1``, so
  the term adds up to at most ``alpha`` over a whole episode: with ``alpha < gamma`` one more
  object found always outweighs any distance penalty, and finding never lowers the return.
* ``R_I = beta * #{o unfound before the step : P_o(s) = v for some s in t-4..t}``. Paper:
  "we swap out the distance reward R_dist with the intersection reward R_I [...] triggered
  whenever the agent encounters a node where a target object has been in the last 5
  timesteps".
* ``R_f = gamma * #objects found at t``. Paper: "R_I along with a standard target finding
  reward R_f allows for more informed agent decisions".

Observations: the agent's node (one-hot) and ``t / T``; TAP agents also get the per-node count
of unfound objects at ``t`` (the supplement's list ``l``, "passed to the observation space
along with the agent's current position and timestep"; the paper adds it for TAP-RL only: "We
modify a DD-PPO agent with temporal information about target objects in its observation
space").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

from real2sim.errors import InputError

if TYPE_CHECKING:
    import numpy as np

    from real2sim.evaluate.task import Episode


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the three reward terms (see the module docstring)."""

    distance: float = 0.0
    """alpha of R_dist."""
    interception: float = 0.0
    """beta of R_I, per unfound object that was at the node in the last ``window`` steps."""
    finding: float = 0.0
    """gamma of R_f, per object found."""
    window: int = 5
    """Timesteps R_I looks back, the current one included."""
    distance_per: Literal["hop", "episode"] = "hop"
    """R_dist's unit: alpha per hop each step ("hop"), or alpha per episode: hops / diameter /
    (T - 1) each step ("episode"), so the term never exceeds alpha in all."""


@dataclass(frozen=True)
class LearnedAgent:
    """A learned agent: its reward, what it observes, and what it stands for."""

    name: str
    reward: RewardConfig
    observe_objects: bool
    """The per-node object counts ``l`` are part of the observation (TAP)."""
    summary: str


LEARNED: dict[str, LearnedAgent] = {
    "ppo": LearnedAgent(
        "ppo",
        RewardConfig(distance=0.5, finding=1.0, distance_per="episode"),
        observe_objects=False,
        summary="the paper's RL baseline: R_dist + R_f, observes its node and t",
    ),
    "tap-ppo": LearnedAgent(
        "tap-ppo",
        RewardConfig(interception=0.1, finding=1.0),
        observe_objects=True,
        summary="the paper's TAP-RL: R_I + R_f, observes its node, t and the object counts l",
    ),
    "ppo-dist": LearnedAgent(
        "ppo-dist",
        RewardConfig(distance=0.1),
        observe_objects=True,
        summary="the former ppo, for comparison: R_dist alone (0.1 per hop), observes l too",
    ),
}
"""The learned agents by name (``agents.LEARNED_AGENTS`` lists the same names)."""

REWARDS: dict[str, RewardConfig] = {name: spec.reward for name, spec in LEARNED.items()}
"""The reward of each learned agent."""


def learned_agent(name: str) -> LearnedAgent:
    spec = LEARNED.get(name)
    if spec is None:
        raise InputError(f"unknown learned agent {name!r}; use one of {', '.join(LEARNED)}.")
    return spec


def observation_size(nodes: int, observe_objects: bool) -> int:
    """``|V| + 1`` (node one-hot, t/T), plus ``|V|`` object counts for TAP agents."""
    return 2 * nodes + 1 if observe_objects else nodes + 1


def encode_observation(
    episode: Episode, t: int, node: int, found: int, observe_objects: bool = True
) -> np.ndarray:
    """The observation vector (module docstring) at ``node`` and timestep ``t``; ``found`` is
    the bitset of objects found so far."""
    import numpy as np

    size = len(episode.dom.node_ids)
    vector = np.zeros(observation_size(size, observe_objects), dtype=np.float32)
    vector[node] = 1.0
    vector[size] = t / episode.steps
    if observe_objects:
        objects = max(1, len(episode.objects))
        counts = vector[size + 1 :]
        for k, v in enumerate(episode.positions[t - 1]):
            if not found >> k & 1:
                counts[v] += 1.0 / objects
    return vector


def nearest_unfound(episode: Episode, t: int, node: int, found: int) -> int:
    """Hops from ``node`` to the nearest object not in ``found`` at ``t`` (0 if none is
    reachable)."""
    hops = episode.dom.hops[node]
    distances = [
        hops[v]
        for k, v in enumerate(episode.positions[t - 1])
        if not found >> k & 1 and hops[v] >= 0
    ]
    return min(distances, default=0)


def distance_penalty(config: RewardConfig, hops: int, diameter: int, steps: int) -> float:
    """R_dist of one step (a value <= 0)."""
    if not config.distance or hops == 0:
        return 0.0
    if config.distance_per == "hop":
        return -config.distance * hops
    return -config.distance * hops / (max(1, diameter) * max(1, steps - 1))


def step_reward(
    config: RewardConfig, episode: Episode, t: int, node: int, before: int, recent: int
) -> float:
    """R_dist + R_I + R_f (weighted by ``config``) after a step to ``node`` at ``t``.

    ``before`` is the bitset found before the step and ``recent`` the objects at ``node`` in
    the last ``config.window`` timesteps (see :func:`recent_masks`)."""
    new = episode.masks[t - 1][node] & ~before
    reward = config.finding * new.bit_count()
    if config.interception:
        reward += config.interception * (recent & ~before).bit_count()
    if config.distance:
        hops = nearest_unfound(episode, t, node, before | new)
        reward += distance_penalty(config, hops, episode.dom.diameter, episode.steps)
    return reward


def recent_masks(episode: Episode, window: int) -> list[tuple[int, ...]]:
    """``recent[t-1][v]``: the objects at ``v`` at some timestep in ``t-window+1 .. t``."""
    masks = episode.masks
    window = max(1, window)
    table: list[tuple[int, ...]] = []
    for t in range(episode.steps):
        rows = masks[max(0, t - window + 1) : t + 1]
        row = [0] * len(episode.dom.node_ids)
        for earlier in rows:
            for v, bits in enumerate(earlier):
                row[v] |= bits
        table.append(tuple(row))
    return table


def episode_return(
    config: RewardConfig, episode: Episode, trajectory: list[int] | tuple[int, ...]
) -> float:
    """The return of a whole trajectory (node indices, ``trajectory[0]`` the start): the sum
    of :func:`step_reward` over its ``T - 1`` steps (the objects at the start are found at
    ``t = 1``, before any reward)."""
    recent = recent_masks(episode, config.window) if config.interception else None
    found = episode.masks[0][trajectory[0]]
    total = 0.0
    for t in range(2, len(trajectory) + 1):
        node = trajectory[t - 1]
        total += step_reward(config, episode, t, node, found, recent[t - 1][node] if recent else 0)
        found |= episode.masks[t - 1][node]
    return total
