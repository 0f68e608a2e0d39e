"""Training on several environments at once (issue 17, item 1): the numpy-stepped environments
give the single environment's rewards, observations and masks bit for bit; training with them
is seeded; a policy records its ``n_envs`` and is not reused for another; the lean update
computes sb3-contrib's quantities; and a policy trained with ``n_envs=4`` learns as well as the
single-env one at the same number of env steps.

Runs on the small Matterport3D scan in ../shared (skipped without it).
"""

from __future__ import annotations

import random
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from real2sim import documents, domify, mp3d
from real2sim.errors import InputError
from real2sim.evaluate import env, rewards, vec_env
from real2sim.evaluate.task import DomView

SHARED = Path(__file__).resolve().parents[2] / "shared"
SMALL_SCAN = "8194nk5LbLH"  # 20 nodes

pytestmark = pytest.mark.skipif(
    not (SHARED / "data" / "mp3d").is_dir(), reason="needs ../shared/data/mp3d"
)


@pytest.fixture(scope="module")
def small_dom() -> DomView:
    scans = mp3d.run(mp3d.ImportConfig(connectivity=(SHARED / "data" / "mp3d",)))
    document = next(scan.document for scan in scans if scan.scan == SMALL_SCAN)
    config = domify.DomifyConfig(scenario="random", steps=30, episodes=4, seed=0)
    return DomView(domify.run(config, document).document, SMALL_SCAN)


def _lockstep(dom: DomView, agent: str, no_stay: bool, envs: int = 5) -> None:
    """Step the vectorised simulator and one FindingSimulator per env with the same random
    actions; every observation, mask, reward and end must be equal."""
    spec = rewards.LEARNED[agent]
    starts = [v for v in range(len(dom.node_ids)) if not no_stay or dom.neighbours[v]]
    tables = vec_env.EpisodeTables.of(dom, range(dom.num_episodes), starts, no_stay)
    together = vec_env.VecFindingSimulator(tables, spec.reward, envs, spec.observe_objects, 7)
    together.begin(np.arange(envs))
    alone = [
        env.FindingSimulator(dom, spec.reward, no_stay, spec.observe_objects) for _ in range(envs)
    ]
    observations = [
        sim.begin(int(together.episode[i]), int(together.node[i])) for i, sim in enumerate(alone)
    ]
    rng = random.Random(0)
    for _ in range(dom.steps - 1):
        assert np.array_equal(together.observations(), np.stack(observations))
        masks = together.action_masks()
        assert np.array_equal(masks, np.stack([sim.action_mask() for sim in alone]))
        actions = np.array([rng.choice(np.flatnonzero(row).tolist()) for row in masks])
        gained, done = together.step(actions)
        for i, sim in enumerate(alone):
            observations[i], reward, finished, _ = sim.step(int(actions[i]))
            assert gained[i] == reward and done[i] == finished
    assert done.all()


@pytest.mark.parametrize("agent", sorted(rewards.LEARNED))
@pytest.mark.parametrize("no_stay", [False, True])
def test_numpy_environments_equal_the_single_environment_bit_for_bit(
    small_dom: DomView, agent: str, no_stay: bool
) -> None:
    _lockstep(small_dom, agent, no_stay)


def test_they_equal_it_through_a_perception_too(small_dom: DomView) -> None:
    if not hasattr(small_dom, "perceived"):
        pytest.skip("DomView.perceived is not in this tree")
    visible = [
        random.Random(v).getrandbits(len(small_dom.objects)) for v in small_dom.index.values()
    ]
    seen = small_dom.perceived(visible, "perceived")
    for agent in sorted(rewards.LEARNED):
        _lockstep(seen, agent, no_stay=True)


def test_the_vec_env_restarts_finished_episodes_and_reports_the_last_observation(
    small_dom: DomView,
) -> None:
    venv = vec_env.vec_environment(small_dom, rewards.REWARDS["tap-ppo"], 3, no_stay=True)
    venv.seed(5)
    first = venv.reset()
    assert first.shape == (3, venv.observation_space.shape[0])
    masks = np.stack(venv.env_method("action_masks"))  # what sb3-contrib's get_action_masks does
    assert masks.shape == (3, len(small_dom.node_ids)) and venv.has_attr("action_masks")
    for _ in range(small_dom.steps - 1):
        actions = np.array([np.flatnonzero(row)[0] for row in venv.action_masks()])
        observations, gained, dones, infos = venv.step(actions)
        assert gained.dtype == np.float32
    assert dones.all() and all(not info["TimeLimit.truncated"] for info in infos)
    assert all(info["terminal_observation"][len(small_dom.node_ids)] == 1.0 for info in infos)
    assert np.allclose(observations[:, len(small_dom.node_ids)], 1 / small_dom.steps)
    venv.seed(5)
    assert np.array_equal(venv.reset(), first)  # the same seed draws the same episodes


def _weights(policy: env.TrainedPolicy) -> list[Any]:
    return [tensor.numpy().copy() for tensor in policy.model.policy.state_dict().values()]


def test_training_with_four_envs_is_seeded_and_recorded(small_dom: DomView, tmp_path: Path) -> None:
    config = env.TrainingConfig(agent="tap-ppo", steps=512, seed=3, no_stay=True, n_envs=4)
    first = env.train_policy(small_dom, config, tmp_path)
    again = env.train_policy(small_dom, config)
    assert all(np.array_equal(a, b) for a, b in zip(_weights(first), _weights(again), strict=True))
    assert first.info["params"]["n_envs"] == 4 and first.path is not None
    assert documents.read_document(first.path, expected="policy")["params"]["n_envs"] == 4
    reused = env.train_policy(small_dom, config, tmp_path)
    assert reused.reused and reused.key == first.key
    other = env.train_policy(small_dom, replace(config, n_envs=8), tmp_path)
    assert not other.reused and other.key != first.key


def test_a_policy_recorded_with_another_n_envs_is_not_used(
    small_dom: DomView, tmp_path: Path
) -> None:
    config = env.TrainingConfig(agent="ppo", steps=256, no_stay=True, n_envs=2)
    trained = env.train_policy(small_dom, config, tmp_path)
    assert trained.path is not None
    document = documents.read_document(trained.path, expected="policy")
    document["params"]["n_envs"] = 16  # a document whose key says n_envs 2 but params say 16
    documents.write_document(document, trained.path)
    again = env.train_policy(small_dom, config, tmp_path)
    assert not again.reused
    assert any("trained with n_envs 16, not 2" in note for note in again.notes), again.notes


@pytest.mark.parametrize("n_envs", [0, 3, 100])
def test_an_n_envs_that_does_not_divide_the_rollout_is_refused(
    small_dom: DomView, n_envs: int
) -> None:
    config = env.TrainingConfig(agent="ppo", steps=256, n_envs=n_envs)
    with pytest.raises(InputError, match=r"--envs .*: use one of 1, 2, 4, 8, 16, 32, 64"):
        env.train_policy(small_dom, config)


def test_the_lean_update_computes_what_sb3_contribs_does(small_dom: DomView) -> None:
    """Values, log-probabilities and entropies of the one-normalisation pass against
    sb3-contrib's own ``evaluate_actions`` on the same weights, masks and moves."""
    import torch
    from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy

    from real2sim.evaluate.lean_policy import LeanMaskablePolicy

    venv = vec_env.vec_environment(small_dom, rewards.REWARDS["tap-ppo"], 4, no_stay=True)
    spaces = (venv.observation_space, venv.action_space)
    torch.manual_seed(0)
    lean = LeanMaskablePolicy(*spaces, lr_schedule=lambda _: 3e-4)
    theirs = MaskableActorCriticPolicy(*spaces, lr_schedule=lambda _: 3e-4)
    theirs.load_state_dict(lean.state_dict())
    rng = np.random.default_rng(0)
    nodes = len(small_dom.node_ids)
    observations = torch.as_tensor(
        rng.random((64, venv.observation_space.shape[0])), dtype=torch.float32
    )
    masks = rng.random((64, nodes)) < 0.3
    masks[np.arange(64), rng.integers(0, nodes, 64)] = True  # every row allows a move
    actions = torch.as_tensor([rng.choice(np.flatnonzero(row)) for row in masks])
    ours = lean.evaluate_actions(observations, actions, masks)
    expected = theirs.evaluate_actions(observations, actions, masks)
    for mine, reference in zip(ours, expected, strict=True):
        assert reference is not None
        assert torch.allclose(mine, reference, atol=1e-5), (mine, reference)
    values, log_prob, entropy = lean.evaluate_for_update(observations, actions, masks, False)
    assert entropy is None and torch.equal(log_prob, ours[1]) and torch.equal(values, ours[0])


def test_training_leaves_torch_as_it_found_it(small_dom: DomView) -> None:
    """The argument checks are turned off only while training (and restored after)."""
    import torch

    assert torch.distributions.Distribution._validate_args
    env.train_policy(small_dom, env.TrainingConfig(agent="ppo", steps=256, n_envs=4))
    assert torch.distributions.Distribution._validate_args


def _mean_return(dom: DomView, n_envs: int, seed: int) -> float:
    """The mean return over every (episode, start) of a tap-ppo policy after 6,144 env steps."""
    config = env.TrainingConfig("tap-ppo", steps=6144, seed=seed, no_stay=True, n_envs=n_envs)
    policy = env.train_policy(dom, config)
    cases = [(e, node) for e in range(dom.num_episodes) for node in dom.node_ids]
    return env.mean_episode_reward(policy.model, dom, rewards.REWARDS["tap-ppo"], cases, True)


def test_four_envs_learn_as_well_as_one_at_the_same_env_steps(small_dom: DomView) -> None:
    """The noise is the gap between two single-env seeds; four envs must land within it of
    their mean (measured with the lean update: one env 23.47 and 20.79 on seeds 0 and 1, four
    envs 23.20 and 23.19, eight 23.14 and 23.11; an untrained-for-long policy, one rollout,
    scores 18.6 to 22.9)."""
    single = [_mean_return(small_dom, 1, seed) for seed in (0, 1)]
    four = _mean_return(small_dom, 4, 0)
    noise = abs(single[0] - single[1])
    assert abs(four - sum(single) / 2) <= noise, (single, four)
