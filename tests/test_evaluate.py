"""The benchmark: task rules, the exact optimum against full enumeration, TA, the metrics on
hand-made cases, the paper's RCS cells, every agent on a real Matterport3D DOM, the RL
environment and a short MaskablePPO run, and the protocol with its writers."""

from __future__ import annotations

import random
from decimal import Decimal
from pathlib import Path
from typing import Any

import pytest
from helpers_doms import dom_document
from hypothesis import given, settings
from hypothesis import strategies as st

from real2sim import documents, domify, mp3d
from real2sim.errors import GraphError, InputError
from real2sim.evaluate import metrics, optimum, report
from real2sim.evaluate.agents import (
    Agent,
    AgentError,
    Observation,
    OracleAgent,
    RandomAgent,
    TransitAwareAgent,
    make_agent,
    run_episode,
)
from real2sim.evaluate.paper import RCS_CELLS_NOT_REPRODUCED, paper_table
from real2sim.evaluate.protocol import evaluate, group_doms
from real2sim.evaluate.task import DomView, check_trajectory

PROPERTY = settings(max_examples=60, deadline=None, derandomize=True)
SMALL_SCAN = "8194nk5LbLH"


def make_dom(
    nodes: int,
    edges: list[tuple[int, int]],
    episodes: list[dict[str, list[int]]],
    scenario: str = "random",
) -> dict[str, Any]:
    """A minimal DOM document: nodes "0".."n-1", one path (node numbers) per object."""
    return dom_document(nodes, edges, episodes, scenario)


def line(n: int) -> list[tuple[int, int]]:
    return [(i, i + 1) for i in range(n - 1)]


# --------------------------------------------------------------------------- the task


def test_trajectory_rules_and_finding_at_the_start() -> None:
    # 0 - 1 - 2; mug sits at 0 (the start), phone walks 2 -> 1 -> 0.
    dom = DomView(make_dom(3, line(3), [{"mug": [0, 0, 0], "phone": [2, 1, 0]}]))
    episode = dom.episode(0)
    assert dom.moves("0") == ("0", "1")
    assert dom.moves("0", no_stay=True) == ("1",)
    assert episode.objects_at(1, "0") == ("mug",)
    # Staying at the start finds the mug at t=1 and the phone when it arrives at t=3.
    assert episode.found_per_step(["0", "0", "0"]) == [("mug",), (), ("phone",)]
    assert episode.score(["0", "0", "0"]) == 2
    # Meeting the phone at node 1 at t=2 also counts; the mug still counts from t=1.
    assert episode.score(["0", "1", "1"]) == 2
    # Passing each other: at t=3 the agent is at 1 while the phone has reached 0.
    assert episode.score(["0", "0", "1"]) == 1
    check_trajectory(dom, ["0", "1", "1"], start="0")
    with pytest.raises(InputError, match="timestep 3: '2' is not a neighbour of '2'"):
        check_trajectory(dom, ["1", "2", "2"], no_stay=True)
    with pytest.raises(InputError, match="timestep 2: '2' is not a neighbour or the same node"):
        check_trajectory(dom, ["0", "2", "2"])
    with pytest.raises(InputError, match="must have T = 3 nodes"):
        check_trajectory(dom, ["0", "1"])
    with pytest.raises(InputError, match="starts at '1', not at '0'"):
        check_trajectory(dom, ["1", "1", "1"], start="0")
    with pytest.raises(GraphError, match="'9' is not a node"):
        dom.moves("9")


def test_the_optimum_of_a_hand_made_case() -> None:
    # A line 0-1-2-3; T=4. The mug stays at 3; the phone is at 0 only at t=1 (then leaves to 1
    # and back to 0 at t=4). From 0: stay finds the phone at t=1; reaching 3 needs 3 moves.
    dom = DomView(make_dom(4, line(4), [{"mug": [3, 3, 3, 3], "phone": [0, 1, 1, 0]}]))
    search = optimum.EpisodeSearch(dom.episode(0))
    best = search.optimum("0")
    assert best.value == 2
    assert best.trajectory == ("0", "1", "2", "3")
    assert set(search.optimal_trajectories(best)) == {("0", "1", "2", "3")}
    assert best.reachable == 2
    # The agent that stays at 0 agrees with the optimal trajectory at t=1 only.
    alignment = search.alignment(best, ["0", "0", "0", "0"])
    assert (alignment.agreement, alignment.ta) == (1, 0.25)
    # With no_stay the same trajectory is still optimal.
    assert optimum.solve(dom.episode(0), "0", no_stay=True).value == 2


def _random_case(rng: random.Random, nodes: int, steps: int, objects: int) -> dict[str, Any]:
    edges = [(a, b) for a in range(nodes) for b in range(a + 1, nodes) if rng.random() < 0.45]
    for v in range(1, nodes):  # keep it connected often, not always
        if rng.random() < 0.8 and not any(v in e for e in edges):
            edges.append((rng.randrange(v), v))
    paths: dict[str, list[int]] = {}
    for k in range(objects):
        if rng.random() < 0.3:
            paths[f"o{k}"] = [rng.randrange(nodes)] * steps
        else:
            paths[f"o{k}"] = [rng.randrange(nodes) for _ in range(steps)]
    return make_dom(nodes, edges, [paths])


def _assert_matches_enumeration(document: dict[str, Any], rng: random.Random) -> None:
    dom = DomView(document)
    episode = dom.episode(0)
    # Both programs, compiled (the default) and in Python, against enumeration.
    for no_stay, compiled in ((False, True), (True, True), (False, False), (True, False)):
        if no_stay and not all(dom.neighbours):
            continue
        search = optimum.EpisodeSearch(episode, no_stay, compiled=compiled)
        assert search._compiled == compiled
        for start in dom.node_ids:
            value, optimal = optimum.brute_force(episode, start, no_stay)
            best = search.optimum(start)
            assert best.value == value
            assert best.trajectory in optimal
            assert frozenset(search.optimal_trajectories(best)) == optimal
            every = list(optimum.enumerate_trajectories(episode, start, no_stay))
            for _ in range(3):
                agent = rng.choice(every)
                expected = max(metrics.agreement(agent, tau) for tau in optimal)
                alignment = search.alignment(best, agent)
                assert alignment.agreement == expected
                assert alignment.trajectory in optimal
                assert metrics.trajectory_alignment(agent, optimal) == alignment.ta


@PROPERTY
@given(
    seed=st.integers(0, 10**6),
    nodes=st.integers(1, 6),
    steps=st.integers(1, 6),
    objects=st.integers(0, 9),
)
def test_optimum_and_ta_equal_full_enumeration(
    seed: int, nodes: int, steps: int, objects: int
) -> None:
    rng = random.Random(seed)
    _assert_matches_enumeration(_random_case(rng, nodes, steps, objects), rng)


@PROPERTY
@given(
    seed=st.integers(0, 10**6),
    nodes=st.integers(2, 6),
    steps=st.integers(2, 6),
    objects=st.integers(1, 9),
)
def test_the_object_aware_agreement_bound_holds_for_every_optimal_trajectory(
    seed: int, nodes: int, steps: int, objects: int
) -> None:
    """At every timestep of every optimal trajectory, the agreement it still gains with the
    agent's trajectory is at most what :class:`optimum._ObjectFuture` bounds for its state:
    the bound prunes nothing the exact TA program needs."""
    rng = random.Random(seed)
    dom = DomView(_random_case(rng, nodes, steps, objects))
    episode = dom.episode(0)
    search = optimum.EpisodeSearch(episode)
    for start in dom.node_ids:
        value, optimal = optimum.brute_force(episode, start)
        r = dom.node_index(start)
        best = search.optimum(start)
        suffix = search.suffix_sets(r, best.value)
        every = list(optimum.enumerate_trajectories(episode, start))
        agent = [dom.node_index(node) for node in rng.choice(every)]
        bound = optimum._ObjectFuture.of(search, agent, suffix, r)
        for tau in optimal:
            path = [dom.node_index(node) for node in tau]
            found = 0
            for t, v in enumerate(path):
                found |= episode.masks[t][v]
                live = found & search.live(t, v)
                dead = found.bit_count() - live.bit_count()
                gained = sum(a == b for a, b in zip(path[t + 1 :], agent[t + 1 :], strict=True))
                most = bound.bound(t, v, live, dead)
                assert gained <= most, (tau, t)
                assert not bound.prunes(t, v, live, dead, gained), (tau, t)
                if most < -optimum._ObjectFuture.NONE:  # constrained: one more is pruned
                    assert bound.prunes(t, v, live, dead, most + 1)
        assert value == best.value


@pytest.mark.parametrize("seed", range(6))
def test_optimum_equals_enumeration_at_t8_with_the_vectorised_front(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Sparse graphs keep enumeration feasible at T=8; a threshold of 1 sends every front
    # through the numpy path, so both implementations of dominance are checked.
    monkeypatch.setattr(optimum, "_NUMPY_FROM", 1 if seed % 2 else 10**9)
    rng = random.Random(seed)
    nodes = 5
    edges = [*line(nodes), (0, nodes - 1)]
    paths = {f"o{k}": [rng.randrange(nodes) for _ in range(8)] for k in range(10)}
    _assert_matches_enumeration(make_dom(nodes, edges, [paths]), rng)


# --------------------------------------------------------------------------- metrics


def test_metric_definitions_on_hand_made_cases() -> None:
    assert metrics.success_rate(3, 4) == 0.75
    assert metrics.success_rate(0, 0) == 1.0
    with pytest.raises(InputError, match="the optimum is wrong"):
        metrics.success_rate(5, 4)
    assert metrics.agreement(["a", "b", "c"], ["a", "x", "c"]) == 2
    assert (
        metrics.trajectory_alignment(["a", "b", "c", "d"], [["a", "x", "y", "d"], ["z"] * 4]) == 0.5
    )
    assert metrics.trajectory_alignment(["a", "b", "c", "d"], [["a", "b", "y", "d"]]) == 0.75
    # RCS divides by the larger of the two: symmetric in size, signed by direction.
    assert metrics.relative_change(40.0, 50.0) == pytest.approx(20.0)
    assert metrics.relative_change(50.0, 40.0) == pytest.approx(-20.0)
    assert metrics.relative_change(0.0, 0.0) == 0.0
    assert metrics.relative_change(0.0, 10.0) == 100.0
    assert metrics.cumulative_success_rate([1, 2, 0], [2, 2, 4]) == [0.5, 0.75, 0.375]
    assert metrics.cumulative_success_rate([0], [0]) == [1.0]
    found = [(), (), ("mug",), ("phone", "remote"), ()]
    assert metrics.time_to_find(found) == 2
    assert metrics.time_to_find(found, objects=["remote"]) == 3
    assert metrics.time_to_find([("mug",), ()]) == 0
    assert metrics.time_to_find([(), ()]) is None


def _rounds_to(low: float, high: float, printed: Decimal) -> bool:
    """Does some value in [low, high] print as ``printed`` at its precision?"""
    decimals = len(str(printed).partition(".")[2])
    half = 0.5 * 10.0**-decimals
    return low <= float(printed) + half and high >= float(printed) - half


def test_rcs_reproduces_the_paper_table_but_for_two_printed_cells() -> None:
    table = paper_table()
    assert len(table) == 48
    reproduced = set()
    for key, (static, dom, rcs) in table.items():
        # Static and DOM are printed to 0.1: the true values lie within +-0.05.
        s, d = float(static), float(dom)
        low = metrics.relative_change(s + 0.05, max(0.0, d - 0.05))
        high = metrics.relative_change(max(0.0, s - 0.05), d + 0.05)
        if _rounds_to(low, high, rcs):
            reproduced.add(key)
    assert len(reproduced) == 46
    assert set(table) - reproduced == set(RCS_CELLS_NOT_REPRODUCED)
    # The Random agent's TA under random transit was divided by DOM, not by the larger value.
    static, dom, rcs = table[("Random", "TA", "random")]
    assert round((dom - static) / dom * 100, 1) == rcs
    # The average column is the RCS of the mean DOM over the three scenarios.
    for policy in ("Random", "Oracle", "TAP-LLM"):
        static, dom, _ = table[(policy, "SR", "average")]
        mean = sum(table[(policy, "SR", s)][1] for s in ("random", "semi-routine", "routine")) / 3
        assert abs(mean - dom) <= Decimal("0.05")


# --------------------------------------------------------------------------- agents on MP3D


@pytest.fixture(scope="session")
def small_scan(mp3d_dir: Path) -> dict[str, Any]:
    scans = mp3d.run(mp3d.ImportConfig(connectivity=(mp3d_dir,)))
    return next(scan.document for scan in scans if scan.scan == SMALL_SCAN)


@pytest.fixture(scope="session")
def small_doms(small_scan: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {
        scenario: domify.run(
            domify.DomifyConfig(scenario=scenario, steps=30, episodes=4, seed=0), small_scan
        ).document
        for scenario in ("static", "random", "semi-routine", "routine")
    }


def test_every_builtin_agent_runs_on_a_matterport_dom(small_doms: dict[str, Any]) -> None:
    dom = DomView(small_doms["semi-routine"])
    assert len(dom.node_ids) == 20
    episode = dom.episode(0)
    start = dom.node_ids[0]
    search = optimum.EpisodeSearch(episode)
    best = search.optimum(start)
    for name in ("random", "oracle", "tap"):
        agent = make_agent(name, seed=3)
        agent.start_trial(dom, start)
        runs = [run_episode(agent, dom.episode(e), start) for e in range(3)]
        for run in runs:
            check_trajectory(dom, run.trajectory, start=start)
            assert len(run.found_per_step) == 30
        assert runs[0].found == episode.score(runs[0].trajectory) <= best.value
    # The Oracle knows where everything is: on this 20-node scan it finds nearly all.
    oracle = run_episode(OracleAgent(), episode, start)
    assert oracle.found >= best.value - 2
    # The random agent is reproducible from its seed, start and episode.
    first = run_episode(RandomAgent(seed=1), episode, start).trajectory
    assert run_episode(RandomAgent(seed=1), episode, start).trajectory == first
    assert run_episode(RandomAgent(seed=2), episode, start).trajectory != first


def test_tap_learns_routine_paths_across_episodes(small_doms: dict[str, Any]) -> None:
    # In the routine scenario every episode repeats: what tap saw in episode 1 guides episode 4.
    dom = DomView(small_doms["routine"])
    start = dom.node_ids[5]
    agent = TransitAwareAgent(seed=0)
    agent.start_trial(dom, start)
    found = [run_episode(agent, dom.episode(e), start).found for e in range(4)]
    assert found[-1] >= found[0]


def test_a_user_agent_and_a_rule_breaking_one(small_doms: dict[str, Any]) -> None:
    class StayPut(Agent):
        name = "stay"

        def act(self, observation: Observation) -> str:
            assert observation.node in observation.moves
            return observation.node

    class Teleport(Agent):
        name = "teleport"

        def act(self, observation: Observation) -> str:
            return "nowhere"

    dom = DomView(small_doms["static"])
    episode = dom.episode(0)
    start = dom.node_ids[0]
    run = run_episode(StayPut(), episode, start)
    assert set(run.trajectory) == {start}
    assert run.found == len(episode.objects_at(1, start))
    with pytest.raises(AgentError, match=r"moved from .* to 'nowhere' at timestep 1"):
        run_episode(Teleport(), episode, start)
    with pytest.raises(InputError, match="unknown agent 'llm'"):
        make_agent("llm")
    with pytest.raises(InputError, match="learned policy"):
        make_agent("ppo")


# --------------------------------------------------------------------------- the RL environment


def test_environment_observation_mask_and_rewards() -> None:
    from real2sim.evaluate import env

    # 0 - 1 - 2. mug at 2 always; phone at 1 at t=1..2, then at 0.
    dom = DomView(make_dom(3, line(3), [{"mug": [2, 2, 2, 2], "phone": [1, 1, 0, 0]}]))
    gym_env = env.make_env(dom, env.RewardConfig(distance=1.0, interception=0.5, finding=2.0))
    observation, info = gym_env.reset(options={"episode": 0, "start": "0"})
    assert observation.shape == (7,)
    assert list(observation[:3]) == [1.0, 0.0, 0.0]  # at node 0
    assert observation[3] == pytest.approx(0.25)  # t/T
    assert list(observation[4:]) == [0.0, 0.5, 0.5]  # unfound per node / objects
    assert list(gym_env.action_masks()) == [True, True, False]
    # Move to 1 at t=2: the phone is there (found: +2), it was there (R_I: +0.5 for the phone,
    # unfound before the step), the mug is one hop away (R_dist: -1).
    observation, reward, terminated, truncated, info = gym_env.step(1)
    assert reward == pytest.approx(2.0 + 0.5 - 1.0)
    assert info == {"found": 1, "new": 1}
    assert not terminated and not truncated
    assert list(observation[4:]) == [0.0, 0.0, 0.5]
    observation, reward, terminated, _, _ = gym_env.step(2)  # t=3: the mug (+2), no one left
    assert reward == pytest.approx(2.0 + 0.5 * 1 - 0.0)
    _, _, terminated, _, _ = gym_env.step(2)
    assert terminated
    assert env.REWARDS["ppo"].distance > 0 and env.REWARDS["tap-ppo"].interception > 0
    other = env.make_env(dom, "ppo")
    other.reset(options={"episode": 0, "start": "0"})
    with pytest.raises(AgentError, match=r"action 2 .* is not an allowed move from '0'"):
        other.step(2)


def test_short_maskable_ppo_training_improves_the_mean_reward(
    small_doms: dict[str, Any], tmp_path: Path
) -> None:
    from sb3_contrib import MaskablePPO

    from real2sim.evaluate import env

    dom = DomView(small_doms["semi-routine"])
    config = env.TrainingConfig(agent="tap-ppo", steps=4096, seed=0)
    reward = config.resolved_reward()
    rng = random.Random(0)
    cases = [(rng.randrange(dom.num_episodes), rng.choice(dom.node_ids)) for _ in range(24)]
    untrained = MaskablePPO("MlpPolicy", env.make_env(dom, reward), seed=0, device="cpu")
    before = env.mean_episode_reward(untrained, dom, reward, cases)
    policy = env.train_policy(dom, config, directory=tmp_path)
    after = env.mean_episode_reward(policy.model, dom, reward, cases)
    assert after > before, (before, after)
    assert not policy.reused and policy.path is not None and policy.path.is_file()
    # Stored as tensors plus a real2sim/policy document of the training parameters.
    info = documents.read_document(policy.path, expected="policy")
    assert info["params"]["steps"] == 4096 and info["key"] == policy.key
    assert (tmp_path / info["weights"]["file"]).is_file()
    assert not list(tmp_path.glob("*.zip"))
    again = env.train_policy(dom, config, directory=tmp_path)
    assert again.reused and again.key == policy.key
    assert env.mean_episode_reward(again.model, dom, reward, cases) == pytest.approx(after)
    # The policy as an agent plays by the rules, greedy or sampling (reproducibly).
    for deterministic in (True, False):
        agent = env.PolicyAgent(again, deterministic=deterministic, seed=5)
        runs = [run_episode(agent, dom.episode(0), dom.node_ids[0]) for _ in range(2)]
        check_trajectory(dom, runs[0].trajectory, start=dom.node_ids[0])
        assert runs[0].trajectory == runs[1].trajectory


# --------------------------------------------------------------------------- the protocol


def test_evaluate_runs_the_protocol_and_writes_its_outputs(
    small_doms: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    doms = {s: small_doms[s] for s in ("random", "semi-routine", "routine")}  # no static
    seen: list[tuple[int, int]] = []
    results = evaluate(
        doms,
        ["random", "oracle", "tap"],
        starts=2,
        episodes=2,
        seed=0,
        progress=lambda done, total: seen.append((done, total)),
    )
    assert seen[-1] == (48, 48)  # 3 agents x 4 scenarios x 2 starts x 2 episodes
    assert results["format"] == "real2sim/results"
    assert "derived one with domify" in results["warnings"][0]
    assert results["params"]["scenarios"] == ["static", "random", "semi-routine", "routine"]
    assert len(results["records"]) == 48
    assert len(results["graphs"][0]["starts"]) == 2
    for record in results["records"]:
        assert 0 <= record["sr"] <= 1 and 0 <= record["ta"] <= 1
        assert record["found"] <= record["optimum"]
    rows = {(r["agent"], r["metric"], r["scenario"]): r for r in results["table"]}
    assert len(rows) == 3 * 2 * 4
    cell = rows[("oracle", "SR", "semi-routine")]
    assert cell["rcs"] == pytest.approx(metrics.relative_change(cell["static"], cell["dom"]))
    average = rows[("random", "TA", "average")]
    dom_means = [rows[("random", "TA", s)]["dom"] for s in ("random", "semi-routine", "routine")]
    assert average["dom"] == pytest.approx(sum(dom_means) / 3)
    # Same starts and seeds give the same numbers.
    again = evaluate(doms, ["random", "oracle", "tap"], starts=2, episodes=2, seed=0)
    assert again["table"] == results["table"]

    monkeypatch.setitem(documents.CURRENT_VERSIONS, "results", 1)
    path = documents.write_document(results, tmp_path / "results.json")
    assert documents.read_document(path, expected="results")["table"] == results["table"]
    written = report.write_report(results, tmp_path)
    markdown = written["table.md"].read_text()
    assert "| paper Oracle | SR | 90.2 | 78.4 | -13.0 |" in markdown
    assert markdown.count("\n| oracle |") == 2
    assert written["table.csv"].read_text().splitlines()[0].startswith("agent,metric,scenario")
    assert written["rcs.png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    inferences = report.paper_inferences(results)
    assert len(inferences) == 4
    assert all(set(item) == {"claim", "holds", "evidence"} for item in inferences)
    # Camping is checked on the untrained agents (the paper's LLM agents are not in this run).
    assert "zero-shot agents here: random, oracle, tap" in inferences[1]["evidence"]
    assert inferences[1]["holds"] in (True, False)


def test_evaluate_refuses_what_it_cannot_do(small_doms: dict[str, Any]) -> None:
    with pytest.raises(InputError, match="has 4 episodes but 9 were asked for"):
        evaluate({"random": small_doms["random"]}, ["random"], starts=1, episodes=9)
    with pytest.raises(InputError, match="unknown agent 'walker'"):
        evaluate({"random": small_doms["random"]}, ["walker"], starts=1, episodes=1)
    with pytest.raises(InputError, match="no dynamic DOM"):
        evaluate({"static": small_doms["static"]}, ["random"], starts=1, episodes=1)
    groups = group_doms(small_doms.values())
    assert len(groups) == 1 and set(groups[0]) == set(small_doms)
    with pytest.raises(InputError, match="a second random DOM of the same graph"):
        group_doms([small_doms["random"], small_doms["random"]])


def test_no_stay_needs_a_neighbour_to_start_from() -> None:
    from real2sim.evaluate.protocol import choose_starts

    dom = DomView(make_dom(3, [(0, 1)], [{"mug": [1, 0, 2]}]))
    assert optimum.solve(dom.episode(0), "2").value == 1  # staying at 2 meets the mug at t=3
    with pytest.raises(GraphError, match="'2' has no neighbour"):
        optimum.solve(dom.episode(0), "2", no_stay=True)
    assert "2" not in choose_starts(dom, 3, seed=0, no_stay=True)
    # From 0 without staying the agent and the mug swap places (0,1 against 1,0) and never meet;
    # waiting one step at 0 meets it at t=2.
    assert optimum.solve(dom.episode(0), "0", no_stay=True).value == 0
    assert optimum.solve(dom.episode(0), "0").value == 1


def test_results_of_separate_runs_merge_into_one_table(small_doms: dict[str, Any]) -> None:
    from real2sim.evaluate.protocol import merge_results

    doms = {s: small_doms[s] for s in ("static", "routine")}
    first = evaluate(doms, ["oracle", "random"], starts=1, episodes=2, seed=0)
    second = evaluate(doms, ["oracle", "random"], starts=1, episodes=2, seed=1)
    merged = merge_results([first, second])
    assert len(merged["records"]) == len(first["records"]) + len(second["records"])
    assert {r["graph"] for r in merged["records"]} == {0, 1}
    cell = next(
        r
        for r in merged["table"]
        if (r["agent"], r["metric"], r["scenario"]) == ("oracle", "SR", "routine")
    )
    pooled = [
        r["sr"] for r in merged["records"] if r["agent"] == "oracle" and r["scenario"] == "routine"
    ]
    assert cell["dom"] == pytest.approx(100 * sum(pooled) / len(pooled))


def test_the_inferences_count_the_llm_agents_and_their_stand_ins_as_zero_shot() -> None:
    """lgx-embed is untrained: camping is checked on it, and TAP's pair is (tap-lgx-embed,
    lgx-embed). Records made up so that the zero-shot agent camps (SR up, TA down in DOMs)."""
    from real2sim.evaluate import aggregate

    def record(agent: str, scenario: str, sr: float, ta: float) -> dict[str, Any]:
        return {"agent": agent, "scenario": scenario, "sr": sr, "ta": ta}

    scenarios = ["static", "random", "semi-routine", "routine"]
    records = [
        record(agent, scenario, 0.2 if scenario == "static" else 0.5, ta)
        for agent in ("lgx-embed", "tap-lgx-embed")
        for scenario in scenarios
        for ta in ([0.4] if scenario == "static" else [0.3 if agent == "lgx-embed" else 0.35])
    ]
    agents = ["lgx-embed", "tap-lgx-embed"]
    results = {
        "params": {"agents": agents, "scenarios": scenarios},
        "table": aggregate.navigation_table(records, agents, scenarios),
    }
    tap, camping = report.paper_inferences(results)[:2]
    assert "tap-lgx-embed" in tap["evidence"] and tap["holds"] is True
    assert "zero-shot agents here: lgx-embed, tap-lgx-embed" in camping["evidence"]
    assert "stands in for the paper's LLM agents" in camping["evidence"]
    assert camping["holds"] is True
