"""The RL side: a gymnasium environment over any DOM, MaskablePPO training, and the policy agent.

Environment (the supplement's TAP-PPO set-up, on any DOM):

* **Observation**: a float32 vector: the agent's node one-hot (``|V|``) and ``t / T``; for TAP
  agents also, for every node, the number of *unfound* objects there at ``t`` divided by the
  number of objects (``|V|`` more; the supplement's list ``l``, a snapshot of ``P[t]``; paths
  are never given). See :mod:`real2sim.evaluate.rewards`.
* **Action**: ``Discrete(|V|)``, the next node; ``action_masks()`` allows the neighbours of the
  current node and, unless ``no_stay``, the node itself (sb3-contrib's MaskablePPO reads it).
* **Episode**: a reset draws an episode and a start node (uniformly, from the env's own
  seeded generator) and puts the agent there at ``t = 1`` (finding what is there); each step
  moves to ``t + 1``; the episode ends after the step to ``t = T``.
* **Rewards** after each step: R_dist, R_I and R_f weighted by the agent's
  :class:`~real2sim.evaluate.rewards.RewardConfig` (``ppo``: R_dist + R_f, ``tap-ppo``:
  R_I + R_f, ``ppo-dist``: R_dist alone, the former ``ppo``).

Training uses sb3-contrib's MaskablePPO with its default parameters (``MlpPolicy``), seeded, on
CPU, with SB3's logger writing nowhere. A trained policy is saved under the directory the
caller gives as tensors and a JSON of its parameters (:mod:`real2sim.evaluate.policies`: never
a pickle); the key hashes the DOM's content and every training parameter, so a second run with
the same DOM and parameters rebuilds the model from the parameters and loads the weights
instead of training.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import documents
from real2sim.errors import InputError
from real2sim.evaluate import policies
from real2sim.evaluate.agents import Agent, AgentError, Observation
from real2sim.evaluate.rewards import (
    LEARNED,
    REWARDS,
    RewardConfig,
    encode_observation,
    learned_agent,
    observation_size,
    recent_masks,
    step_reward,
)
from real2sim.evaluate.task import DomView, Episode
from real2sim.strict_json import cut

if TYPE_CHECKING:
    import numpy as np


ROLLOUT_STEPS = 2048
"""MaskablePPO's default rollout (``n_steps`` with one env): kept whatever ``n_envs`` is."""

N_ENVS_CHOICES: tuple[int, ...] = (1, 2, 4, 8, 16, 32, 64)
"""``n_envs`` values that divide the rollout into equal parts per environment."""

DEFAULT_N_ENVS = 1
"""One env, SB3's own loop and update (the policies of every figure recorded so far). Eight
envs with the lean update train 3.3x faster here at the same learning (docs/evaluate.md), but
they are other policies: the default stays what reproduces the recorded ones."""


LEAN_UPDATE = "lean"
"""How several envs run PPO's update, named in their policies' key and params (``update``):
torch's fused Adam (one kernel for all parameters, the same update rule) and
:class:`~real2sim.evaluate.lean_policy.LeanMaskablePolicy`'s one-normalisation pass. Together
they halve the update phase, which dominates training. One env keeps sb3-contrib's own pass and
the per-tensor Adam: both round differently, and a one-env policy must stay the one every
recorded figure was trained with. Several-env policies trained before it have another key and
are trained again."""


def check_n_envs(n_envs: int) -> None:
    """Refuse an ``n_envs`` that does not divide the 2048-step rollout."""
    if n_envs not in N_ENVS_CHOICES:
        raise InputError(
            f"--envs {cut(str(n_envs), 20)}: use one of {', '.join(map(str, N_ENVS_CHOICES))} "
            f"(environments per policy; each takes an equal share of the {ROLLOUT_STEPS}-step "
            "rollout)."
        )


@dataclass(frozen=True)
class TrainingConfig:
    """How a learned agent is trained."""

    agent: str = "tap-ppo"
    """A learned agent (:data:`~real2sim.evaluate.rewards.LEARNED`): picks the reward and the
    observation, unless ``reward`` is given."""
    steps: int = 50_000
    """Environment steps of MaskablePPO training."""
    seed: int = 0
    no_stay: bool = False
    reward: RewardConfig | None = None
    """Overrides the agent's default reward."""
    threads: int = 1
    """torch threads while training and acting (1 keeps runs reproducible and polite)."""
    n_envs: int = DEFAULT_N_ENVS
    """Environments MaskablePPO steps at once (:data:`N_ENVS_CHOICES`): 1 is SB3's own loop
    over one gymnasium env; more are stepped together with numpy (:mod:`.vec_env`), each
    ``2048 / n_envs`` steps per rollout so every update still sees 2048 steps."""

    def resolved_reward(self) -> RewardConfig:
        if self.reward is not None:
            return self.reward
        return learned_agent(self.agent).reward

    @property
    def observe_objects(self) -> bool:
        """The agent observes the per-node object counts (TAP agents)."""
        spec = LEARNED.get(self.agent)
        return spec.observe_objects if spec is not None else True


class FindingSimulator:
    """The environment's logic without gymnasium: one episode at a time, numpy observations."""

    def __init__(
        self,
        dom: DomView,
        reward: RewardConfig,
        no_stay: bool = False,
        observe_objects: bool = True,
    ) -> None:
        self.dom, self.reward = dom, reward
        self.no_stay, self.observe_objects = no_stay, observe_objects
        self.successors = dom.successors(no_stay)
        self.size = len(dom.node_ids)
        self._recent: dict[int, list[tuple[int, ...]]] = {}
        self.episode: Episode | None = None
        self.t = 0
        self.node = 0
        self.found = 0

    @property
    def observation_size(self) -> int:
        return observation_size(self.size, self.observe_objects)

    def begin(self, episode_index: int, start: int) -> np.ndarray:
        self.episode = self.dom.episode(episode_index)
        self.t, self.node = 1, start
        self.found = self.episode.masks[0][start]
        return self.observation()

    def observation(self) -> np.ndarray:
        if self.episode is None:
            raise InputError("the environment needs a reset before it can be observed.")
        return encode_observation(self.episode, self.t, self.node, self.found, self.observe_objects)

    def action_mask(self) -> np.ndarray:
        import numpy as np

        mask = np.zeros(self.size, dtype=bool)
        mask[list(self.successors[self.node])] = True
        return mask

    def step(self, action: int) -> tuple[np.ndarray, float, bool, dict[str, Any]]:
        episode = self.episode
        if episode is None:
            raise InputError("the environment needs a reset before it can step.")
        if self.t >= episode.steps:
            raise InputError("the episode is over; reset the environment.")
        if action not in self.successors[self.node]:
            raise AgentError(
                f"action {action} ({self.dom.node_ids[action]!r}) is not an allowed move from "
                f"{self.dom.node_ids[self.node]!r}; apply the action mask."
            )
        before = self.found
        self.t += 1
        self.node = action
        new = episode.masks[self.t - 1][action] & ~before
        recent = 0
        if self.reward.interception:
            recent = self._recent_masks(episode)[self.t - 1][action]
        reward = step_reward(self.reward, episode, self.t, action, before, recent)
        self.found = before | new
        done = self.t >= episode.steps
        info = {"found": self.found.bit_count(), "new": new.bit_count()}
        return self.observation(), reward, done, info

    def _recent_masks(self, episode: Episode) -> list[tuple[int, ...]]:
        """recent[t-1][v]: objects at v at some timestep in t-window+1..t (cached)."""
        table = self._recent.get(episode.index)
        if table is None:
            table = self._recent[episode.index] = recent_masks(episode, self.reward.window)
        return table


@cache
def _environment_class() -> type:
    import gymnasium
    import numpy as np
    from gymnasium import spaces

    class DomFindingEnv(gymnasium.Env):
        """Multi-object finding on a DOM (see :mod:`real2sim.evaluate.env`)."""

        metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

        def __init__(
            self,
            dom: DomView,
            reward: RewardConfig,
            no_stay: bool = False,
            episodes: Sequence[int] | None = None,
            starts: Sequence[str] | None = None,
            observe_objects: bool = True,
        ) -> None:
            super().__init__()
            self.simulator = FindingSimulator(dom, reward, no_stay, observe_objects)
            shape = (self.simulator.observation_size,)
            size = self.simulator.size
            self.observation_space = spaces.Box(0.0, 1.0, shape=shape, dtype=np.float32)
            self.action_space = spaces.Discrete(size)
            self.episodes = (
                list(episodes) if episodes is not None else list(range(dom.num_episodes))
            )
            nodes = list(starts) if starts is not None else list(dom.node_ids)
            if no_stay:
                nodes = [node for node in nodes if dom.neighbours[dom.node_index(node)]]
            if not self.episodes or not nodes:
                raise InputError("the environment needs at least one episode and one start node.")
            self.starts = [dom.node_index(node) for node in nodes]

        def reset(
            self, *, seed: int | None = None, options: dict[str, Any] | None = None
        ) -> tuple[np.ndarray, dict[str, Any]]:
            super().reset(seed=seed)
            options = options or {}
            episode = options.get("episode")
            if episode is None:
                episode = self.episodes[int(self.np_random.integers(len(self.episodes)))]
            start = options.get("start")
            if start is None:
                start_index = self.starts[int(self.np_random.integers(len(self.starts)))]
            else:
                start_index = self.simulator.dom.node_index(start)
            observation = self.simulator.begin(int(episode), start_index)
            return observation, {"episode": int(episode), "start": start_index}

        def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
            observation, reward, done, info = self.simulator.step(int(action))
            return observation, reward, done, False, info

        def action_masks(self) -> np.ndarray:
            return self.simulator.action_mask()

    return DomFindingEnv


def make_env(
    dom: DomView,
    reward: RewardConfig | str = "tap-ppo",
    no_stay: bool = False,
    episodes: Sequence[int] | None = None,
    starts: Sequence[str] | None = None,
    observe_objects: bool | None = None,
) -> Any:
    """A gymnasium environment over ``dom`` (``reward`` is a RewardConfig or an agent name, whose
    observation it then takes unless ``observe_objects`` says; a RewardConfig observes them).

    ``reset(options={"episode": i, "start": node})`` picks the episode and start explicitly.
    """
    config = REWARDS[reward] if isinstance(reward, str) and reward in REWARDS else reward
    if not isinstance(config, RewardConfig):
        raise InputError(f"unknown reward {reward!r}; use one of {', '.join(REWARDS)}.")
    if observe_objects is None:
        observe_objects = LEARNED[reward].observe_objects if isinstance(reward, str) else True
    return _environment_class()(dom, config, no_stay, episodes, starts, observe_objects)


# ---------------------------------------------------------------------- training


@dataclass(frozen=True)
class TrainedPolicy:
    """A MaskablePPO policy for one DOM."""

    agent: str
    model: Any
    key: str
    steps: int
    seconds: float
    """Training time (the original training's, when reused)."""
    reused: bool
    path: Path | None = None
    """The parameters file (``<agent>-<key>.policy.json``; the weights are beside it)."""
    info: dict[str, Any] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    """Why a stored policy was not used (damaged, old format): the run's warnings."""
    observe_objects: bool = True
    """The policy's observation includes the per-node object counts (TAP agents)."""


def policy_key(dom: DomView, config: TrainingConfig) -> str:
    """The cache key of a policy: DOM content, reward, steps, seed, rules, library version."""
    import sb3_contrib

    return documents.sha256_json(
        {
            "dom": dom.sha256,
            **training_params(config),
            "algorithm": "MaskablePPO/MlpPolicy/defaults",
            "sb3_contrib": sb3_contrib.__version__,
        }
    )


def training_params(config: TrainingConfig) -> dict[str, Any]:
    """What a policy is trained with (its key and its document's ``params``)."""
    return {
        "agent": config.agent,
        "reward": asdict(config.resolved_reward()),
        "steps": config.steps,
        "seed": config.seed,
        "no_stay": config.no_stay,
        "observe_objects": config.observe_objects,
        # Only when not 1: a one-env policy keeps the key (and file) it had before n_envs.
        **({"n_envs": config.n_envs, "update": LEAN_UPDATE} if config.n_envs != 1 else {}),
    }


class _TorchThreads:
    """Sets torch's thread count for a block, and turns off torch.distributions' argument
    checks there; restores both.

    The checks (every Categorical validates its logits, twice per masked distribution) cost a
    quarter of a training run and change no number: the masks always allow a move, so the
    logits they check are always valid. Measured bit-identical weights with and without."""

    def __init__(self, threads: int) -> None:
        self.threads = threads
        self.previous = 0
        self.previous_checks = True

    def __enter__(self) -> None:
        import torch

        self.previous = torch.get_num_threads()
        if self.threads > 0:
            torch.set_num_threads(self.threads)
        self.previous_checks = torch.distributions.Distribution._validate_args
        torch.distributions.Distribution.set_default_validate_args(False)

    def __exit__(self, *exc: object) -> None:
        import torch

        torch.set_num_threads(self.previous)
        torch.distributions.Distribution.set_default_validate_args(self.previous_checks)


def _progress_callback(progress: Callable[[int, int], None], total: int) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class ReportProgress(BaseCallback):
        def _on_training_start(self) -> None:
            progress(0, total)  # the bar shows its total before the first 512 steps

        def _on_step(self) -> bool:
            if self.num_timesteps % 512 == 0 or self.num_timesteps >= total:
                progress(min(self.num_timesteps, total), total)
            return True

    return ReportProgress()


def _new_model(env: Any, seed: int, net_arch: Any = None) -> Any:
    """A MaskablePPO on ``env`` with the default parameters (the rollout of ``n_steps`` per
    env adds up to the default 2048 steps), its logger writing nowhere.

    SB3's own logger would make an empty ``$TMPDIR/SB3-<timestamp>`` folder per model."""
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.logger import Logger

    n_envs = int(getattr(env, "num_envs", 1))
    policy_kwargs: dict[str, Any] = {"net_arch": net_arch} if net_arch is not None else {}
    algorithm: Any = MaskablePPO
    policy: Any = "MlpPolicy"
    if n_envs != 1:  # LEAN_UPDATE
        from real2sim.evaluate.lean_policy import LeanMaskablePolicy, LeanMaskablePPO

        algorithm, policy = LeanMaskablePPO, LeanMaskablePolicy
        policy_kwargs["optimizer_kwargs"] = {"fused": True}
    model = algorithm(
        policy,
        env,
        n_steps=ROLLOUT_STEPS // n_envs,
        seed=seed,
        device="cpu",
        verbose=0,
        policy_kwargs=policy_kwargs or None,
    )
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def _stored_policy(
    files: policies.PolicyFiles, dom: DomView, config: TrainingConfig, key: str
) -> tuple[Any, dict[str, Any]] | str | None:
    """The stored policy rebuilt (model, its real2sim/policy document); None when there is
    none; the reason it cannot be used otherwise (a damaged, planted or old-format file is
    trained again)."""
    size = len(dom.node_ids)
    inputs = observation_size(size, config.observe_objects)
    expected = policies.expected_model(inputs, size)
    several = {"n_envs": config.n_envs, "update": LEAN_UPDATE} if config.n_envs != 1 else None
    stored = policies.load(files, key, expected, several)
    if not isinstance(stored, policies.Stored):
        return stored
    env = _training_env(dom, config)
    with _TorchThreads(config.threads):
        model = _new_model(env, config.seed, stored.document["model"]["net_arch"])
        try:
            model.policy.load_state_dict(stored.state)
        except (RuntimeError, ValueError) as error:  # tensors of other names or shapes
            reason = cut(str(error).splitlines()[0], 120)
            return (
                f"{files.weights}: weights that do not fit the network ({reason}); trained again."
            )
    return model, stored.document


def _training_env(dom: DomView, config: TrainingConfig) -> Any:
    """One gymnasium env (SB3 wraps it in its DummyVecEnv: the original path) or
    ``n_envs`` environments stepped together."""
    if config.n_envs == 1:
        return make_env(
            dom, config.resolved_reward(), config.no_stay, observe_objects=config.observe_objects
        )
    from real2sim.evaluate.vec_env import vec_environment

    return vec_environment(
        dom, config.resolved_reward(), config.n_envs, config.no_stay, config.observe_objects
    )


def train_policy(
    dom: DomView,
    config: TrainingConfig,
    directory: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> TrainedPolicy:
    """Train (or load, when ``directory`` holds one with the same key) a MaskablePPO policy."""
    if config.steps < 1:
        raise InputError(f"--train-steps must be at least 1, got {config.steps}.")
    check_n_envs(config.n_envs)
    key = policy_key(dom, config)
    files = policies.PolicyFiles.of(directory, config.agent, key) if directory is not None else None
    notes: tuple[str, ...] = ()
    if files is not None:
        stored = _stored_policy(files, dom, config, key)
        if isinstance(stored, tuple):
            model, info = stored
            return TrainedPolicy(
                agent=config.agent,
                model=model,
                key=key,
                steps=int(info["params"]["steps"]),
                seconds=float(info["seconds"]),
                reused=True,
                path=files.params,
                info=info,
                observe_objects=config.observe_objects,
            )
        notes = (stored,) if stored else ()
    env = _training_env(dom, config)
    with _TorchThreads(config.threads):
        model = _new_model(env, config.seed)
        began = time.perf_counter()
        callback = _progress_callback(progress, config.steps) if progress else None
        model.learn(total_timesteps=config.steps, callback=callback)
        seconds = time.perf_counter() - began
    params = training_params(config)
    facts = {
        "key": key,
        "algorithm": "sb3-contrib MaskablePPO, MlpPolicy, default parameters",
        "dom_sha256": dom.sha256,
        "timesteps_done": int(model.num_timesteps),
        "seconds": round(seconds, 3),
    }
    info = {"params": params, **facts}
    if files is not None:
        info = policies.save(files, model, params, dom.sha256, facts)
    path = files.params if files is not None else None
    return TrainedPolicy(
        agent=config.agent,
        model=model,
        key=key,
        steps=config.steps,
        seconds=seconds,
        reused=False,
        path=path,
        info=info,
        notes=notes,
        observe_objects=config.observe_objects,
    )


class PolicyAgent(Agent):
    """A trained policy as an agent (privileged when it observes the per-node object counts).

    ``deterministic`` takes the most probable allowed move (SB3's evaluation default);
    otherwise the move is drawn from the masked policy with a generator seeded by
    (seed, start, episode), so runs stay reproducible. Short training often leaves a
    deterministic policy that stays put; sampling shows what the policy has learned.
    """

    def __init__(
        self, policy: TrainedPolicy, deterministic: bool = True, threads: int = 1, seed: int = 0
    ) -> None:
        self.policy = policy
        self.name = policy.agent
        self.privileged = policy.observe_objects
        self.deterministic = deterministic
        self.threads = threads
        self.seed = seed
        self._rng: Any = None

    def reset(self, dom: DomView, episode: int, start: str) -> None:
        if not self.deterministic:
            import numpy as np

            key = documents.sha256_json([self.seed, start, episode, self.name])
            self._rng = np.random.default_rng(int(key[:16], 16))

    def act(self, observation: Observation) -> str:
        import numpy as np

        episode = observation.episode
        dom = episode.dom
        v = dom.index[observation.node]
        found = 0
        if self.policy.observe_objects:
            for k, name in enumerate(episode.objects):
                if name in observation.found:
                    found |= 1 << k
        vector = encode_observation(episode, observation.t, v, found, self.policy.observe_objects)
        mask = np.zeros(len(dom.node_ids), dtype=bool)
        mask[[dom.index[node] for node in observation.moves]] = True
        with _TorchThreads(self.threads):
            if self.deterministic or self._rng is None:
                action, _ = self.policy.model.predict(vector, action_masks=mask, deterministic=True)
                return dom.node_ids[int(action)]
            probabilities = _masked_probabilities(self.policy.model, vector, mask)
        return dom.node_ids[int(self._rng.choice(len(probabilities), p=probabilities))]


def _masked_probabilities(model: Any, vector: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The policy's move probabilities for one observation, zero outside the mask."""
    import numpy as np
    import torch

    policy = model.policy
    observation, _ = policy.obs_to_tensor(vector)
    with torch.no_grad():
        distribution = policy.get_distribution(observation, action_masks=mask)
        probabilities = distribution.distribution.probs[0].cpu().numpy().astype(np.float64)
    probabilities[~mask] = 0.0
    return probabilities / probabilities.sum()


def mean_episode_reward(
    model: Any,
    dom: DomView,
    reward: RewardConfig,
    cases: Sequence[tuple[int, str]],
    no_stay: bool = False,
    deterministic: bool = True,
    observe_objects: bool = True,
) -> float:
    """The mean return of ``model`` over (episode index, start) ``cases`` of ``dom``."""
    import numpy as np

    simulator = FindingSimulator(dom, reward, no_stay, observe_objects)
    total = 0.0
    for episode_index, start in cases:
        observation = simulator.begin(episode_index, dom.node_index(start))
        done = False
        while not done:
            action, _ = model.predict(
                observation, action_masks=simulator.action_mask(), deterministic=deterministic
            )
            observation, gained, done, _ = simulator.step(int(np.asarray(action)))
            total += gained
    return total / max(1, len(cases))
