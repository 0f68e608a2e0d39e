"""The training environment of ``n_envs`` episodes at once: one numpy call steps them all.

The single environment (:class:`~real2sim.evaluate.env.FindingSimulator` behind SB3's
``DummyVecEnv``) costs a Python loop over nodes and objects per step and per environment; here
every table is an array built once per DOM (object positions ``[episode, t, object]``, hop
distances, the move mask) and a step of all environments is a handful of array operations.

The rewards and observations are the single environment's, bit for bit: the same float64
operations in the same order for the reward terms, and the per-node object counts of the
observation read from a table of the very float32 sums the single environment accumulates.
Episodes end after the step to ``t = T`` (terminated, never truncated) and restart at once, as
SB3's vectorised environments do (the last observation is in ``info["terminal_observation"]``).
Each restart draws an episode and a start node from one generator seeded by SB3's ``seed()``,
so a training run is reproducible for a given seed and ``n_envs``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING, Any

from real2sim.errors import AgentError, InputError
from real2sim.evaluate.rewards import RewardConfig, observation_size
from real2sim.evaluate.task import DomView

if TYPE_CHECKING:
    import numpy as np


@dataclass(frozen=True)
class EpisodeTables:
    """A DOM's episodes and moves as arrays (built once per training run)."""

    positions: np.ndarray
    """``[i, t-1, k]``: node of object ``k`` at timestep ``t`` of the env's ``i``-th episode."""
    hops: np.ndarray
    """``[v, u]``: hop distance, -1 when unreachable."""
    moves: np.ndarray
    """``[v, u]``: moving from ``v`` to ``u`` is allowed (the action mask at ``v``)."""
    visible: np.ndarray
    """``[v, k]``: object ``k`` is found when it is at ``v`` (all True but with a perception:
    :attr:`DomView.visible`)."""
    counts: np.ndarray
    """``[m]``: the float32 value of ``m`` unfound objects at a node in the observation."""
    starts: np.ndarray
    """Start nodes a reset draws from."""
    diameter: int

    @classmethod
    def of(
        cls, dom: DomView, episodes: Sequence[int], starts: Sequence[int], no_stay: bool
    ) -> EpisodeTables:
        import numpy as np

        size = len(dom.node_ids)
        positions = np.array([dom.episode(i).positions for i in episodes], dtype=np.int64)
        positions = positions.reshape(len(episodes), dom.steps, len(dom.objects))
        moves = np.zeros((size, size), dtype=bool)
        for v, successors in enumerate(dom.successors(no_stay)):
            moves[v, list(successors)] = True
        visible = np.ones((size, len(dom.objects)), dtype=bool)
        detected = getattr(dom, "visible", None)
        if detected is not None:
            objects = range(len(dom.objects))
            rows = [[bool(seen >> k & 1) for k in objects] for seen in detected]
            visible = np.array(rows, dtype=bool).reshape(size, len(dom.objects))
        return cls(
            positions=positions,
            hops=np.array(dom.hops, dtype=np.int64).reshape(size, size),
            moves=moves,
            visible=visible,
            counts=_count_values(len(dom.objects)),
            starts=np.array(starts, dtype=np.int64),
            diameter=dom.diameter,
        )


def _count_values(objects: int) -> np.ndarray:
    """``m`` additions of ``1 / objects`` to a float32 zero, as the single environment's
    observation accumulates them (a product ``m * (1 / objects)`` can differ in the last bit)."""
    import numpy as np

    values = np.zeros(objects + 1, dtype=np.float32)
    cell = np.zeros(1, dtype=np.float32)
    for m in range(1, objects + 1):
        cell[0] += 1.0 / max(1, objects)
        values[m] = cell[0]
    return values


class VecFindingSimulator:
    """``n_envs`` episodes of multi-object finding stepped together (module docstring)."""

    def __init__(
        self,
        tables: EpisodeTables,
        reward: RewardConfig,
        n_envs: int,
        observe_objects: bool = True,
        seed: int | None = None,
    ) -> None:
        import numpy as np

        self.tables, self.reward, self.n_envs = tables, reward, n_envs
        self.observe_objects = observe_objects
        _, self.steps, self.objects = tables.positions.shape
        self.size = tables.moves.shape[0]
        self.rng = np.random.default_rng(seed)
        self.episode = np.zeros(n_envs, dtype=np.int64)
        self.t = np.ones(n_envs, dtype=np.int64)
        self.node = np.zeros(n_envs, dtype=np.int64)
        self.found = np.zeros((n_envs, self.objects), dtype=bool)
        self._rows = np.arange(n_envs)

    @property
    def observation_size(self) -> int:
        return observation_size(self.size, self.observe_objects)

    def seed(self, seed: int | None) -> None:
        import numpy as np

        self.rng = np.random.default_rng(seed)

    def begin(self, which: np.ndarray) -> None:
        """Restart the environments ``which`` (indices) on drawn episodes and start nodes."""
        count, starts = len(which), self.tables.starts
        self.episode[which] = self.rng.integers(self.tables.positions.shape[0], size=count)
        self.node[which] = starts[self.rng.integers(len(starts), size=count)]
        self.t[which] = 1
        here = self.tables.positions[self.episode[which], 0, :]
        start = self.node[which]
        self.found[which] = (here == start[:, None]) & self.tables.visible[start]

    def observations(self) -> np.ndarray:
        """Every environment's observation vector (see :func:`rewards.encode_observation`)."""
        import numpy as np

        size = self.size
        vectors = np.zeros((self.n_envs, self.observation_size), dtype=np.float32)
        vectors[self._rows, self.node] = 1.0
        vectors[:, size] = self.t / self.steps
        if self.observe_objects:
            at = self.tables.positions[self.episode, self.t - 1, :]
            cells = (self._rows[:, None] * size + at)[~self.found]
            counts = np.bincount(cells, minlength=self.n_envs * size).reshape(self.n_envs, size)
            vectors[:, size + 1 :] = self.tables.counts[counts]
        return vectors

    def action_masks(self) -> np.ndarray:
        return self.tables.moves[self.node]

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Move every environment; returns (rewards, done). Done environments are not reset."""
        import numpy as np

        actions = np.asarray(actions, dtype=np.int64).reshape(self.n_envs)
        allowed = self.tables.moves[self.node, actions]
        if not allowed.all():
            bad = int(np.flatnonzero(~allowed)[0])
            raise AgentError(
                f"action {int(actions[bad])} is not an allowed move from node index "
                f"{int(self.node[bad])} (environment {bad}); apply the action mask."
            )
        self.t += 1
        self.node = actions
        at = self.tables.positions[self.episode, self.t - 1, :]
        before = self.found
        new = (at == actions[:, None]) & self.tables.visible[actions] & ~before
        rewards = self._rewards(actions, at, before, new)
        self.found = before | new
        return rewards, self.t >= self.steps

    def _rewards(
        self, actions: np.ndarray, at: np.ndarray, before: np.ndarray, new: np.ndarray
    ) -> np.ndarray:
        """R_f + R_I + R_dist in :func:`rewards.step_reward`'s order of float operations."""
        import numpy as np

        config = self.reward
        rewards = config.finding * new.sum(axis=1).astype(np.float64)
        if config.interception:
            rewards += config.interception * self._recent_unfound(actions, before)
        if config.distance:
            hops = self._nearest_unfound(actions, at, before | new)
            if config.distance_per == "hop":
                penalty = -config.distance * hops
            else:
                scale = max(1, self.tables.diameter) * max(1, self.steps - 1)
                penalty = -config.distance * hops / scale
            rewards += np.where(hops == 0, 0.0, penalty)
        return rewards

    def _recent_unfound(self, actions: np.ndarray, before: np.ndarray) -> np.ndarray:
        """Objects unfound before the step that were at the new node in the last ``window``
        timesteps (the current one included)."""
        import numpy as np

        window = max(1, self.reward.window)
        times = np.maximum(self.t[:, None] - 1 - np.arange(window)[None, :], 0)
        seen = self.tables.positions[self.episode[:, None], times, :] == actions[:, None, None]
        found_there = seen.any(axis=1) & self.tables.visible[actions]
        return (found_there & ~before).sum(axis=1).astype(np.float64)

    def _nearest_unfound(
        self, actions: np.ndarray, at: np.ndarray, found: np.ndarray
    ) -> np.ndarray:
        """Hops to the nearest reachable unfound object (0 if none), per environment."""
        import numpy as np

        hops = self.tables.hops[actions[:, None], at]
        usable = ~found & (hops >= 0)
        nearest = np.where(usable, hops, np.iinfo(np.int64).max).min(axis=1)
        return np.where(usable.any(axis=1), nearest, 0).astype(np.float64)


def vec_environment(
    dom: DomView,
    reward: RewardConfig,
    n_envs: int,
    no_stay: bool = False,
    observe_objects: bool = True,
) -> Any:
    """An SB3 VecEnv of ``n_envs`` environments over every episode of ``dom``, starting
    anywhere (anywhere with a neighbour when ``no_stay``), as the training env does."""
    starts = [v for v in range(len(dom.node_ids)) if not no_stay or dom.neighbours[v]]
    if not starts or not dom.num_episodes:
        raise InputError("the environment needs at least one episode and one start node.")
    tables = EpisodeTables.of(dom, range(dom.num_episodes), starts, no_stay)
    simulator = VecFindingSimulator(tables, reward, n_envs, observe_objects)
    return _vec_env_class()(simulator)


@cache
def _vec_env_class() -> type:
    import numpy as np
    from gymnasium import spaces
    from stable_baselines3.common.vec_env import VecEnv

    class DomFindingVecEnv(VecEnv):
        """SB3's VecEnv over a :class:`VecFindingSimulator` (see the module docstring)."""

        render_mode = None

        def __init__(self, simulator: VecFindingSimulator) -> None:
            self.simulator = simulator
            shape = (simulator.observation_size,)
            observation_space = spaces.Box(0.0, 1.0, shape=shape, dtype=np.float32)
            super().__init__(simulator.n_envs, observation_space, spaces.Discrete(simulator.size))
            self._actions: np.ndarray | None = None

        def reset(self) -> np.ndarray:
            if self._seeds[0] is not None:
                self.simulator.seed(self._seeds[0])
            self._reset_seeds()
            self._reset_options()
            self.simulator.begin(np.arange(self.num_envs))
            return self.simulator.observations()

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = actions

        def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
            if self._actions is None:
                raise InputError("step_wait() needs a step_async() first.")
            simulator = self.simulator
            rewards, dones = simulator.step(self._actions)
            self._actions = None
            infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
            finished = np.flatnonzero(dones)
            if len(finished):
                last = simulator.observations()
                for i in finished.tolist():
                    infos[i] = {"terminal_observation": last[i], "TimeLimit.truncated": False}
                simulator.begin(finished)
            return simulator.observations(), rewards.astype(np.float32), dones, infos

        def action_masks(self) -> np.ndarray:
            return self.simulator.action_masks()

        def close(self) -> None:
            return None

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            return [getattr(self, attr_name) for _ in self._get_indices(indices)]

        def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
            setattr(self, attr_name, value)

        def env_method(
            self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
        ) -> Any:
            if method_name == "action_masks" and indices is None:
                return self.simulator.action_masks()  # get_action_masks np.stack()s the rows
            method = getattr(self, method_name)
            return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

        def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
            return [False for _ in self._get_indices(indices)]

    return DomFindingVecEnv
