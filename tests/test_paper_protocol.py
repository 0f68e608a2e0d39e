"""The paper's baselines and protocol (issue 15): each learned agent's reward equals its formula
and finding never lowers ppo's return; ``--protocol paper`` has no stay anywhere, one object
set per scan and training seeds apart from the tested ones; both TA readings equal brute force;
the bounded SR denominators; and a table a reader understands (saturation, graph names, the
paper's rows only on its scans, true policy counts, progress totals).

The command runs for real in subprocesses (``python -m real2sim``) on real DOM files; the
Matterport3D cases need ../shared and skip without it.
"""

from __future__ import annotations

import importlib
import itertools
import json
import os
import random
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from helpers_build import UNSET_VARIABLES
from helpers_doms import dom_document
from helpers_graphs import build_graph, line_graph, scene_graph_document
from hypothesis import given, settings
from hypothesis import strategies as st

from real2sim import documents, domify, mp3d
from real2sim.evaluate import bounded, optimum, protocol, rewards
from real2sim.evaluate.set_alignment import set_alignment, set_alignment_by_definition
from real2sim.evaluate.task import DomView

PROPERTY = settings(max_examples=60, deadline=None, derandomize=True)
# The module (``real2sim.evaluate.set_alignment`` is also the function's name in the package).
set_alignment_module = importlib.import_module("real2sim.evaluate.set_alignment")
SMALL_SCAN = "8194nk5LbLH"  # 20 nodes
LARGER_SCAN = "Z6MFQCViBuw"  # 58 nodes


def real2sim(*args: Any, cwd: Path, timeout: float = 300) -> Any:
    """``python -m real2sim ARGS`` in a subprocess."""
    env = {key: value for key, value in os.environ.items() if key not in UNSET_VARIABLES}
    return subprocess.run(
        [sys.executable, "-m", "real2sim", *(str(arg) for arg in args)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def flat(text: str) -> str:
    return " ".join(text.split())


def make_dom(nodes: int, edges: list[tuple[int, int]], paths: dict[str, list[int]]) -> DomView:
    """A one-episode DOM on nodes "0".."n-1"."""
    return DomView(dom_document(nodes, edges, [paths], first_seed=1))


def line(n: int) -> list[tuple[int, int]]:
    return [(i, i + 1) for i in range(n - 1)]


# --------------------------------------------------------------------------- rewards


def test_each_learned_agents_reward_equals_its_formula_on_hand_built_trajectories() -> None:
    # 0 - 1 - 2 - 3 (diameter 3), T = 4. The mug stays at 3; the phone is at 1 at t = 1, 2.
    episode = make_dom(4, line(4), {"mug": [3, 3, 3, 3], "phone": [1, 1, 0, 0]}).episode(0)
    walk = [0, 1, 2, 3]  # finds the phone at t = 2 and the mug at t = 4
    # ppo: R_f = 1 per object; R_dist = -0.5 * hops / (diameter 3 * (T - 1) 3) per step.
    ppo = 1 - 0.5 * 2 / 9 - 0.5 * 1 / 9 + 1
    assert rewards.episode_return(rewards.REWARDS["ppo"], episode, walk) == pytest.approx(ppo)
    # tap-ppo: R_I = 0.1 per unfound object at the node in the last 5 timesteps, R_f = 1.
    tap = (0.1 + 1) + 0 + (0.1 + 1)
    assert rewards.episode_return(rewards.REWARDS["tap-ppo"], episode, walk) == pytest.approx(tap)
    # ppo-dist, the former ppo: R_dist alone, 0.1 per hop to the nearest unfound object.
    former = -0.1 * 2 - 0.1 * 1 - 0
    assert rewards.episode_return(rewards.REWARDS["ppo-dist"], episode, walk) == pytest.approx(
        former
    )
    # The environment pays the same, step by step.
    from real2sim.evaluate import env

    for name in ("ppo", "tap-ppo", "ppo-dist"):
        simulator = env.FindingSimulator(episode.dom, rewards.REWARDS[name])
        simulator.begin(0, walk[0])
        paid = sum(simulator.step(v)[1] for v in walk[1:])
        assert paid == pytest.approx(rewards.episode_return(rewards.REWARDS[name], episode, walk))


def test_under_the_former_reward_not_finding_paid_more_and_under_ppos_it_does_not() -> None:
    # 0 - 1 - 2 - 3 - 4: the mug at 1, the phone far away at 4. Stepping onto the mug finds it
    # and leaves the phone, 3 hops away, as the nearest unfound object.
    episode = make_dom(5, line(5), {"mug": [1] * 4, "phone": [4] * 4}).episode(0)
    finds, hovers = [0, 1, 0, 1], [0, 0, 0, 0]
    former = rewards.REWARDS["ppo-dist"]
    assert rewards.episode_return(former, episode, finds) < rewards.episode_return(
        former, episode, hovers
    )
    paper = rewards.REWARDS["ppo"]
    assert rewards.episode_return(paper, episode, finds) > rewards.episode_return(
        paper, episode, hovers
    )


def _walk(rng: random.Random, dom: DomView, steps: int, start: int) -> list[int]:
    walk = [start]
    while len(walk) < steps:
        moves = dom.successors()[walk[-1]]
        walk.append(moves[rng.randrange(len(moves))])
    return walk


@PROPERTY
@given(
    seed=st.integers(0, 10**6),
    nodes=st.integers(1, 7),
    steps=st.integers(2, 8),
    objects=st.integers(1, 5),
)
def test_finding_more_objects_always_pays_more_under_ppos_reward(
    seed: int, nodes: int, steps: int, objects: int
) -> None:
    rng = random.Random(seed)
    edges = [(a, b) for a in range(nodes) for b in range(a + 1, nodes) if rng.random() < 0.4]
    paths = {f"o{k}": [rng.randrange(nodes) for _ in range(steps)] for k in range(objects)}
    episode = make_dom(nodes, edges, paths).episode(0)
    config = rewards.REWARDS["ppo"]
    start = rng.randrange(nodes)
    walks = [_walk(rng, episode.dom, steps, start) for _ in range(2)]
    at_start = episode.masks[0][start].bit_count()
    found = [episode.found_bits(walk).bit_count() for walk in walks]
    paid = [rewards.episode_return(config, episode, walk) for walk in walks]
    if found[0] != found[1]:
        assert (paid[0] > paid[1]) == (found[0] > found[1]), (found, paid)
    for got, count in zip(paid, found, strict=True):
        # R_f pays each object found after t = 1; R_dist takes at most alpha (< 1) in all.
        distance = got - config.finding * (count - at_start)
        assert -config.distance - 1e-9 <= distance <= 1e-9


def test_ppo_observes_its_node_and_time_and_tap_ppo_the_objects_too() -> None:
    from real2sim.evaluate import env

    dom = make_dom(3, line(3), {"mug": [2, 2, 2]})
    baseline, tap = env.make_env(dom, "ppo"), env.make_env(dom, "tap-ppo")
    assert baseline.observation_space.shape == (3 + 1,)
    assert tap.observation_space.shape == (2 * 3 + 1,)
    observation, _ = baseline.reset(options={"episode": 0, "start": "0"})
    assert list(observation) == [1.0, 0.0, 0.0, pytest.approx(1 / 3)]
    assert not rewards.LEARNED["ppo"].observe_objects and rewards.LEARNED["tap-ppo"].observe_objects


# --------------------------------------------------------------------------- both TA readings


def _random_dom(rng: random.Random, nodes: int, steps: int, objects: int) -> DomView:
    edges = [(a, b) for a in range(nodes) for b in range(a + 1, nodes) if rng.random() < 0.45]
    for v in range(1, nodes):
        if rng.random() < 0.8 and not any(v in e for e in edges):
            edges.append((rng.randrange(v), v))
    paths = {
        f"o{k}": [rng.randrange(nodes)] * steps
        if rng.random() < 0.3
        else [rng.randrange(nodes) for _ in range(steps)]
        for k in range(objects)
    }
    return make_dom(nodes, edges, paths or {"none": [0] * steps})


@PROPERTY
@given(
    seed=st.integers(0, 10**6),
    nodes=st.integers(1, 6),
    steps=st.integers(1, 6),
    objects=st.integers(1, 8),
)
def test_ta_set_and_ta_time_equal_brute_force(
    seed: int, nodes: int, steps: int, objects: int
) -> None:
    rng = random.Random(seed)
    dom = _random_dom(rng, nodes, steps, objects)
    episode = dom.episode(0)
    for no_stay in (False, True):
        if no_stay and not all(dom.neighbours):
            continue
        search = optimum.EpisodeSearch(episode, no_stay)
        for start in dom.node_ids:
            _, optimal = optimum.brute_force(episode, start, no_stay)
            best = search.optimum(start)
            every = list(optimum.enumerate_trajectories(episode, start, no_stay))
            for agent in rng.sample(every, min(3, len(every))):
                by_time = search.alignment(best, agent)
                assert by_time.agreement == max(
                    sum(a == b for a, b in zip(agent, tau, strict=True)) for tau in optimal
                )
                by_definition = set_alignment_by_definition(agent, optimal)
                by_set = set_alignment(search, best, agent)
                assert by_set.exact and by_set.trajectory in optimal
                assert by_set.ta == pytest.approx(by_definition)
                # No search at all: the integer program alone decides, and must agree.
                by_program = set_alignment(search, best, agent, budget=0)
                assert by_program.exact and by_program.trajectory in optimal
                assert by_program.ta == pytest.approx(by_definition)
                # The search alone, bounded by where the needed objects let it go from its
                # first expansion on (in runs: after its first turn).
                with pytest.MonkeyPatch.context() as patch:
                    patch.setattr(set_alignment_module, "TURNS", ((1, 0.0),))
                    tightened = set_alignment(search, best, agent, proof_seconds=0)
                assert tightened.exact and tightened.trajectory in optimal
                assert tightened.ta == pytest.approx(by_definition)


@PROPERTY
@given(
    seed=st.integers(0, 10**6),
    nodes=st.integers(2, 6),
    steps=st.integers(2, 6),
    objects=st.integers(1, 8),
)
def test_every_optimal_trajectory_stays_where_its_needed_objects_let_it(
    seed: int, nodes: int, steps: int, objects: int
) -> None:
    """The set search's object-aware reach never excludes a node an optimal trajectory
    visits later, and it never visits fewer new nodes outside the agent's than the needed
    objects are said to force: the bound prunes nothing the exact search needs."""
    rng = random.Random(seed)
    dom = _random_dom(rng, nodes, steps, objects)
    episode = dom.episode(0)
    search = optimum.EpisodeSearch(episode)
    for start in dom.node_ids:
        _, optimal = optimum.brute_force(episode, start)
        best = search.optimum(start)
        r = dom.node_index(start)
        suffix = search.suffix_sets(r, best.value)
        plain = set_alignment_module._future_nodes(search, suffix)
        reach = set_alignment_module._ObjectReach.of(search, suffix, r)
        agent_nodes = 0
        for node in rng.choice(list(optimum.enumerate_trajectories(episode, start))):
            agent_nodes |= 1 << dom.node_index(node)
        for tau in optimal:
            path = [dom.node_index(node) for node in tau]
            found = 0
            visited = 0
            for t, v in enumerate(path):
                found |= episode.masks[t][v]
                visited |= 1 << v
                live = found & search.live(t, v)
                dead = found.bit_count() - live.bit_count()
                later = 0
                for u in path[t + 1 :]:
                    later |= 1 << u
                allowed = reach.reach(t, v, live, dead, plain)
                assert later & ~allowed == 0, (tau, t)
                free = visited | agent_nodes
                forced = reach.new_others(t, v, live, dead, free)
                assert (later & ~free).bit_count() >= forced, (tau, t)


def test_a_set_alignment_out_of_budget_is_a_lower_bound_and_says_so() -> None:
    rng = random.Random(11)
    checked = 0
    while checked < 5:
        dom = _random_dom(rng, 6, 7, 5)
        episode = dom.episode(0)
        search = optimum.EpisodeSearch(episode)
        start = dom.node_ids[0]
        best = search.optimum(start)
        agent = next(optimum.enumerate_trajectories(episode, start))
        exact = set_alignment(search, best, agent)
        if exact.expansions == 0:
            continue  # a candidate was already the best: nothing to search
        cut_short = set_alignment(search, best, agent, budget=0, proof_seconds=0)
        assert not cut_short.exact and cut_short.ta <= exact.ta
        checked += 1


# --------------------------------------------------------------------------- SR denominators


def test_the_bounded_searches_are_lower_bounds_and_the_full_horizon_is_exact() -> None:
    rng = random.Random(4)
    for _ in range(20):
        dom = _random_dom(rng, 6, 7, 6)
        episode = dom.episode(0)
        for start in dom.node_ids:
            exact = optimum.solve(episode, start).value
            walks = bounded.best_found(episode, start, "walks:50")
            short = bounded.best_found(episode, start, "horizon:2")
            assert walks <= exact and short <= exact
            assert bounded.best_found(episode, start, "horizon:6") == exact
            assert bounded.best_found(episode, start, "walks:50") == walks  # seeded
    records = [{"graph": 0, "scenario": "static", "start": "0", "episode": 1, "found": 3}]
    assert bounded.sr_against(records, {(0, "static", "0", 1): 2}) == 100.0  # capped at 1
    with pytest.raises(Exception, match="walks:N"):
        bounded.parse("sampled:9")


# --------------------------------------------------------------------------- the paper protocol


@pytest.fixture(scope="module")
def scans(mp3d_dir: Path) -> dict[str, dict[str, Any]]:
    return {s.scan: s.document for s in mp3d.run(mp3d.ImportConfig(connectivity=(mp3d_dir,)))}


@pytest.fixture(scope="module")
def scan_files(scans: dict[str, Any], tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """The small scan's four DOMs as files, T = 10, E = 3."""
    folder = tmp_path_factory.mktemp("paper")
    paths = []
    for scenario in ("static", "random", "semi-routine", "routine"):
        config = domify.DomifyConfig(scenario=scenario, steps=10, episodes=3, seed=0)
        document = domify.run(config, scans[SMALL_SCAN]).document
        paths.append(documents.write_document(document, folder / f"{scenario}.dom.json"))
    return paths


@pytest.fixture(scope="module")
def paper_run(scan_files: list[Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    folder = tmp_path_factory.mktemp("paper-run")
    result = real2sim(
        "evaluate", *scan_files, "-a", "random,oracle,tap,ppo", "-r", "2", "-E", "2",
        "--train-steps", "256", "--trajectories", "-o", folder / "r.results.json", cwd=folder,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return {
        "results": documents.read_document(folder / "r.results.json", expected="results"),
        "stderr": flat(result.stderr),
        "table": (folder / "r.table.md").read_text(encoding="utf-8"),
    }


def test_matterport_doms_get_the_paper_protocol_with_no_stay_anywhere(
    paper_run: dict[str, Any],
) -> None:
    results = paper_run["results"]
    params = results["params"]
    assert (params["protocol"], params["no_stay"], params["static_seed"]) == (
        "paper",
        True,
        "fixed",
    )
    fields = ("trajectory", "optimal", "aligned_optimal", "set_aligned_optimal")
    assert len(results["records"]) == 4 * 4 * 2 * 2
    for record in results["records"]:
        for name in fields:
            walk = record[name]
            assert all(a != b for a, b in itertools.pairwise(walk)), (record["agent"], name)
        assert 0 <= record["ta_set"] <= 1 and record["ta"] == record["ta_time"]
    assert "protocol paper; no staying; static placements fixed" in paper_run["stderr"]


def test_every_scenario_of_a_scan_scores_the_same_object_set(
    paper_run: dict[str, Any], scan_files: list[Path]
) -> None:
    (graph,) = paper_run["results"]["graphs"]
    random_dom = documents.read_document(scan_files[1], expected="dom")
    assert len(random_dom["objects"]) == 21  # every default object, rooms or not
    assert len(graph["object_names"]) == 17  # those with a room in the scan
    assert "the random DOM without 4 of its objects" in paper_run["stderr"]
    loaded = [documents.read_document(path, expected="dom") for path in scan_files]
    config = protocol.EvaluationConfig(agents=("random",), starts=1, episodes=2)
    groups = protocol.group_doms(loaded)
    _, prepared, _ = protocol.prepare(config, groups, [])
    names = {scenario: [o["name"] for o in dom["objects"]] for scenario, dom in prepared[0].items()}
    assert all(objects == graph["object_names"] for objects in names.values())
    for dom in prepared[0].values():
        assert all(
            set(episode["paths"]) == set(graph["object_names"]) for episode in dom["episodes"]
        )
    # The free protocol keeps the DOMs as given.
    free = protocol.EvaluationConfig(agents=("random",), starts=1, episodes=2, protocol="free")
    _, as_given, _ = protocol.prepare(free, groups, [])
    assert len(as_given[0]["random"]["objects"]) == 21


def test_learned_agents_train_on_other_seeds_than_those_tested(paper_run: dict[str, Any]) -> None:
    results = paper_run["results"]
    (graph,) = results["graphs"]
    scenarios = {"static", "random", "semi-routine", "routine"}
    assert {t["scenario"] for t in results["training"]} == scenarios
    for entry in results["training"]:
        tested = set(graph["test_seeds"][entry["scenario"]])
        trained = set(entry["train_seeds"])
        assert entry["train_episodes"] == 2  # E by default
        if entry["scenario"] in ("random", "semi-routine"):
            assert not trained & tested, entry
        else:  # routine, and static placed once: every episode has the one seed
            assert trained == tested == {1}
    # The fixed static placement is the same in every tested episode.
    assert graph["test_seeds"]["static"] == [1, 1]


def test_the_table_reads_without_the_paper(paper_run: dict[str, Any]) -> None:
    table = paper_run["table"]
    assert "- SR = objects the agent found / the most any trajectory finds" in table
    assert "- TA = max over the optimal trajectories tau* of the share of timesteps" in table
    assert "learned agents: 256 MaskablePPO steps on 2 other episodes" in table
    assert "| paper Oracle | SR |" in table  # the paper's own scan
    assert "policies: 4 trained now" in paper_run["stderr"]  # ppo, one per scenario


# --------------------------------------------------------------------------- a reader's table


def _user_dom(
    folder: Path, count: int, steps: int = 8, rooms: list[str] | None = None, named: bool = True
) -> Path:
    graph = line_graph(count, rooms or ["Lounge"] * count)
    if not named:
        del graph.graph["name"]
    config = domify.DomifyConfig(scenario="semi-routine", episodes=2, steps=steps, seed=0)
    document = domify.run(config, scene_graph_document(graph)).document
    return documents.write_document(document, folder / f"user-{count}.dom.json")


def test_saturation_is_said_on_a_tiny_graph_and_not_on_a_larger_scan(
    scans: dict[str, Any], tmp_path: Path
) -> None:
    tiny = _user_dom(tmp_path, 3, steps=6)
    result = real2sim("evaluate", tiny, "-a", "random,oracle", "-r", "3", "-E", "2", "-o",
                      tmp_path / "tiny.results.json", cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    message = flat(result.stderr)
    assert "test: saturated: |O*| is every object" in message
    assert "use a larger graph, more objects or a shorter T" in message
    assert "| paper Oracle" not in (tmp_path / "tiny.table.md").read_text()  # not a paper scan
    assert "paper Oracle" not in message
    config = domify.DomifyConfig(scenario="semi-routine", steps=30, episodes=2, seed=0)
    dom = domify.run(config, scans[LARGER_SCAN]).document
    results = protocol.evaluate({"semi-routine": dom}, ["random", "oracle"], starts=2, episodes=2)
    assert not [w for w in results["warnings"] if "saturated" in w]
    assert results["params"]["protocol"] == "paper"


def test_graphs_are_named_by_their_file_and_the_paper_rows_can_be_forced(tmp_path: Path) -> None:
    dom = _user_dom(tmp_path, 4, named=False)
    out = tmp_path / "r.results.json"
    result = real2sim("evaluate", dom, "-a", "random,oracle", "-r", "9", "-E", "1",
                      "--paper-rows", "-o", out, cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    message = flat(result.stderr)
    assert "user-4.dom.json: 4 start nodes used, not 9 (--starts)" in message
    assert "protocol free; staying allowed" in message
    table = (tmp_path / "r.table.md").read_text()
    assert "| paper Oracle | SR |" in table  # forced
    assert "Average of 1 (semi-routine) Static" in table
    results = documents.read_document(out, expected="results")
    assert results["graphs"][0]["name"] == "user-4.dom.json"


def test_policy_counts_are_true_and_progress_bars_know_their_totals(tmp_path: Path) -> None:
    # On a one-node graph the static and semi-routine DOMs are the same: one policy is trained
    # and used twice, which the summary must not call "reused".
    graph = build_graph({"only": "Lounge"}, [])
    config = domify.DomifyConfig(scenario="semi-routine", episodes=1, steps=3, seed=0)
    dom = documents.write_document(
        domify.run(config, scene_graph_document(graph)).document, tmp_path / "one.dom.json"
    )
    result = real2sim("evaluate", dom, "-a", "ppo", "-r", "1", "-E", "1", "--train-steps", "64",
                      "-o", tmp_path / "one.results.json", cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    message = flat(result.stderr)
    assert "policies: 1 trained now" in message and "0 loaded from earlier runs" in message
    assert "1 shared by DOMs of the same content" in message
    assert "saturated" in message
    seen: list[tuple[int, int]] = []
    steps: list[tuple[int, int]] = []
    document = documents.read_document(dom, expected="dom")
    protocol.run(
        protocol.EvaluationConfig(agents=("ppo",), starts=1, episodes=1, train_steps=64),
        [{"semi-routine": document}],
        progress=lambda done, total: seen.append((done, total)),
        training_progress=lambda _: lambda done, total: steps.append((done, total)),
    )
    assert seen[0] == (0, 2) and seen[-1] == (2, 2)
    assert steps[0] == (0, 64)


@pytest.mark.parametrize(
    ("option", "message"),
    [
        (("--protocol", "weekly"), "--protocol 'weekly': use one of auto, paper, free"),
        (("--static-seed", "often"), "--static-seed 'often': use one of fixed, per-episode"),
        (("--train-episodes", "-1"), "--train-episodes must be 0 (the tested episodes) or more"),
        (("--ta", "both"), "--ta 'both': use one of time, set"),
        (("--ta", "set", "--skip-ta-set"), "--skip-ta-set: the table shows the node-set TA"),
    ],
)
def test_a_wrong_protocol_option_is_one_line(
    option: tuple[str, ...], message: str, tmp_path: Path
) -> None:
    dom = _user_dom(tmp_path, 3)
    out = tmp_path / "r.results.json"
    result = real2sim("evaluate", dom, "-a", "random", *option, "-o", out, cwd=tmp_path)
    assert result.returncode == 1
    assert message in flat(result.stderr), result.stderr
    assert "Traceback" not in result.stderr and not out.exists()


def test_skipping_the_node_set_ta_leaves_it_null_and_the_rest_as_it_was(tmp_path: Path) -> None:
    dom = _user_dom(tmp_path, 5, rooms=["Lounge", "Kitchen"] * 2 + ["Lounge"])
    both, only_time = tmp_path / "both.results.json", tmp_path / "time.results.json"
    for out, extra in ((both, ()), (only_time, ("--skip-ta-set",))):
        result = real2sim("evaluate", dom, "-a", "random,oracle", "-r", "2", "-E", "2",
                          *extra, "-o", out, cwd=tmp_path)  # fmt: skip
        assert result.returncode == 0, result.stderr
    full = documents.read_document(both, expected="results")
    short = documents.read_document(only_time, expected="results")
    assert short["params"]["ta_set"] is False and "ta_set" not in full["params"]
    assert all(record["ta_set"] is None for record in short["records"])
    drop = ("ta_set",)
    assert [{k: v for k, v in r.items() if k not in drop} for r in short["records"]] == [
        {k: v for k, v in r.items() if k not in drop} for r in full["records"]
    ]
    assert short["table"] == full["table"]  # the table shows ta_time either way
    assert all(row["ta_set"] is None for row in short["summary"])


def test_the_protocol_options_reach_the_results(tmp_path: Path) -> None:
    dom = _user_dom(tmp_path, 5, rooms=["Lounge", "Kitchen"] * 2 + ["Lounge"])
    out = tmp_path / "r.results.json"
    result = real2sim("evaluate", dom, "-a", "random", "-r", "2", "-E", "2", "--protocol",
                      "paper", "--static-seed", "per-episode", "--ta", "set", "-o", out,
                      cwd=tmp_path)  # fmt: skip
    assert result.returncode == 0, result.stderr
    results = documents.read_document(out, expected="results")
    params = results["params"]
    assert (params["protocol"], params["static_seed"], params["ta"]) == (
        "paper",
        "per-episode",
        "set",
    )
    assert all(record["ta"] == record["ta_set"] for record in results["records"])
    assert json.loads(json.dumps(results["graphs"][0]["test_seeds"]))["static"] == [1, 2]
