"""Benchmark: the exact optimum and the paper's navigation table on its ten Matterport3D scans.

1. The optimum's time per (start, episode) at T=30 on every paper scan and scenario (default
   objects), and the time of exact TA for a random agent's trajectory.
2. Against the paper's brute force (full enumeration) on the small scan 8194nk5LbLH for
   T = 4.. (values must agree; the ratio grows as (degree + 1)^(T-1)).
3. The paper's Table of navigation results for random, oracle, tap, ppo and tap-ppo, ours beside
   the paper's, with training steps and times, and the paper's four inferences checked; the
   same table with TA read as node sets, the learned agents' SR per scan, and the Random and
   Oracle SR against the bounded searches the paper could have run (``--denominators``).
4. Limits and stored policies: the time to refuse ``--episodes 5000000`` (checked before the
   static DOM is derived), and a policy saved as tensors and rebuilt from its document (time
   to save and load; the rebuilt model's moves against the trained one's).

    python benchmarks/bench_evaluate.py --quick          # CI size: minutes
    python benchmarks/bench_evaluate.py                  # the paper's protocol: hours
    python benchmarks/bench_evaluate.py --train-steps 50000 --out results/
    python benchmarks/bench_evaluate.py --skip-optimum --skip-limits --protocol free \
        --agents ppo-dist,tap-ppo --scans 8194nk5LbLH,Z6MFQCViBuw,X7HyMhZNoso   # the former

With ``--out`` every scan's results are saved as it finishes and reused by the next run with
the same parameters, so an interrupted full run resumes where it stopped. Scans run from the
cheapest to the dearest to score (exact TA on small graphs with random transit is the slowest).
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import sys
import time
from pathlib import Path

from real2sim import domify, mp3d
from real2sim.evaluate import aggregate, bounded, optimum, protocol, report
from real2sim.evaluate.paper import PAPER_SCANS, paper_table
from real2sim.evaluate.task import DomView

SCENARIOS = ("static", "random", "semi-routine", "routine")
SMALL_SCAN = "8194nk5LbLH"
DENOMINATORS = ("walks:100", "walks:1000", "horizon:4", "horizon:8")


def optimum_times(scans: dict[str, dict], starts: int, episodes: int) -> None:
    print(f"== optimum at T=30, default objects: {starts} starts x {episodes} episodes each")
    print(
        f"{'scan':<12} {'nodes':>5} {'scenario':<13} {'|O*| mean':>9} "
        f"{'opt ms mean':>11} {'max':>8} {'TA ms mean':>10} {'max':>8}"
    )
    all_opt: list[float] = []
    all_ta: list[float] = []
    for name in PAPER_SCANS:
        document = scans[name]
        for scenario in SCENARIOS:
            dom = DomView(
                domify.run(
                    domify.DomifyConfig(scenario=scenario, steps=30, episodes=episodes, seed=0),
                    document,
                ).document
            )
            rng = random.Random(0)
            chosen = protocol.choose_starts(dom, starts, 0)
            opt_ms, ta_ms, values = [], [], []
            for e in range(episodes):
                search = optimum.EpisodeSearch(dom.episode(e))
                for start in chosen:
                    began = time.perf_counter()
                    best = search.optimum(start)
                    opt_ms.append((time.perf_counter() - began) * 1000)
                    values.append(best.value)
                    walk = [start]
                    for _ in range(dom.steps - 1):
                        moves = dom.moves(walk[-1])
                        walk.append(moves[rng.randrange(len(moves))])
                    began = time.perf_counter()
                    search.alignment(best, walk)
                    ta_ms.append((time.perf_counter() - began) * 1000)
                search.clear_cache()
            all_opt += opt_ms
            all_ta += ta_ms
            print(
                f"{name:<12} {len(dom.node_ids):>5} {scenario:<13} "
                f"{statistics.mean(values):>9.1f} {statistics.mean(opt_ms):>11.1f} "
                f"{max(opt_ms):>8.1f} {statistics.mean(ta_ms):>10.1f} {max(ta_ms):>8.1f}",
                flush=True,
            )
    print(
        f"all scans: optimum {statistics.mean(all_opt):.1f} ms mean, {max(all_opt):.0f} ms max "
        f"per (start, episode); TA of a random walk {statistics.mean(all_ta):.1f} ms mean "
        f"(suffix sets included), {max(all_ta):.0f} ms max"
    )


def enumeration_ratio(document: dict, steps: range, starts: int) -> None:
    print(f"== against full enumeration on {SMALL_SCAN} (semi-routine, episode 1, {starts} starts)")
    print(f"{'T':>3} {'trajectories':>13} {'enumeration s':>13} {'optimum ms':>10} {'ratio':>9}")
    for t in steps:
        dom = DomView(
            domify.run(
                domify.DomifyConfig(scenario="semi-routine", steps=t, episodes=1, seed=0), document
            ).document
        )
        episode = dom.episode(0)
        chosen = protocol.choose_starts(dom, starts, 0)
        count = sum(
            sum(1 for _ in optimum.enumerate_trajectories(episode, start)) for start in chosen
        )
        began = time.perf_counter()
        expected = [optimum.brute_force(episode, start)[0] for start in chosen]
        enumeration = (time.perf_counter() - began) / len(chosen)
        began = time.perf_counter()
        got = [optimum.solve(episode, start).value for start in chosen]
        ours = (time.perf_counter() - began) / len(chosen)
        assert got == expected, (t, got, expected)
        print(
            f"{t:>3} {count // len(chosen):>13} {enumeration:>13.3f} {ours * 1000:>10.2f} "
            f"{enumeration / ours:>9.0f}",
            flush=True,
        )


def navigation_table(scans: dict[str, dict], names: list[str], args: argparse.Namespace) -> dict:
    print(
        f"== navigation table: {len(names)} scans, agents {args.agents}, starts {args.starts}, "
        f"episodes {args.episodes}, T=30, PPO steps {args.train_steps}"
        + (f" on {args.envs} envs each" if args.envs != 1 else "")
        + (", PPO moves sampled" if args.sample_policies else "")
    )
    results = []
    began = time.perf_counter()
    params = {
        "agents": args.agents.split(","),
        "starts": args.starts,
        "episodes": args.episodes,
        "seed": 0,
        "protocol": args.protocol,
    }
    if args.protocol == "auto":
        params["protocol"] = "paper"  # the paper's scans are Matterport3D scans
    if args.static_seed:
        params["static_seed"] = args.static_seed
    if args.sample_policies:
        params["sample_policies"] = True
    if args.envs != 1:
        params["n_envs"] = args.envs
    if args.one_plan:
        # Every scan in one work plan: the workers take units of any scan, so no core waits
        # at the end of each scan's training or scoring (the per-scan lines are not printed).
        groups = [
            {
                scenario: domify.run(
                    domify.DomifyConfig(
                        scenario=scenario, steps=30, episodes=args.episodes, seed=0
                    ),
                    scans[name],
                ).document
                for scenario in SCENARIOS
            }
            for name in names
        ]
        results.append(
            protocol.evaluate(groups, args.agents.split(","), names=names, **_options(args))
        )
        names = []
    for name in names:
        saved = args.out / f"scan-{name}.results.json" if args.out is not None else None
        if saved is not None and saved.is_file():
            previous = json.loads(saved.read_text(encoding="utf-8"))
            same = all(previous["params"].get(k) == v for k, v in params.items())
            if same and previous["params"].get("train_steps") in (None, args.train_steps):
                print(f"{name}: reusing {saved}", flush=True)
                results.append(previous)
                continue
        doms = {
            scenario: domify.run(
                domify.DomifyConfig(scenario=scenario, steps=30, episodes=args.episodes, seed=0),
                scans[name],
            ).document
            for scenario in SCENARIOS
        }
        scan_began = time.perf_counter()
        result = protocol.evaluate(doms, args.agents.split(","), **_options(args))
        timing = result["timing"]
        trained = [t for t in result["training"] if not t["reused"]]
        print(
            f"{name}: {time.perf_counter() - scan_began:.0f} s (optimum "
            f"{timing['optimum_seconds']:.0f} s / {timing['optimum_solves']}, TA "
            f"{timing['alignment_seconds']:.0f} s / {timing['alignment_solves']}, training "
            f"{sum(t['seconds'] for t in trained):.0f} s for {len(trained)} policies)",
            flush=True,
        )
        if saved is not None:
            from real2sim import documents

            saved.parent.mkdir(parents=True, exist_ok=True)
            with documents.atomic_writer(saved) as handle:
                handle.write(documents.dumps(result))
        results.append(result)
    merged = protocol.merge_results(results)
    timing = merged["timing"]
    print(
        f"total {time.perf_counter() - began:.0f} s (CPU: optimum "
        f"{timing['optimum_seconds']:.0f} s / {timing['optimum_solves']}, TA "
        f"{timing['alignment_seconds']:.0f} s / {timing['alignment_solves']}, training "
        f"{sum(t['seconds'] for t in merged['training'] if not t['reused']):.0f} s)"
    )
    print()
    print(report.markdown_table(merged, compare_paper=True))
    training = merged["training"]
    if training:
        for agent in sorted({t["agent"] for t in training}):
            rows = [t for t in training if t["agent"] == agent]
            reused = sum(1 for t in rows if t["reused"])
            print(
                f"training {agent}: {len(rows)} policies x {rows[0]['steps']} steps, "
                f"{sum(t['seconds'] for t in rows):.0f} s in total "
                f"({statistics.mean(t['seconds'] for t in rows):.1f} s each; "
                f"{reused} loaded from the policy cache, their original training time counted)"
            )
    print()
    print("The paper's inferences on our runs:")
    print(report.inferences_markdown(report.paper_inferences(merged)))
    if merged["params"].get("ta_set", True):
        print("The same table with TA read as node sets (ta_set):")
        by_set = {**merged, "table": aggregate.navigation_table(
            merged["records"], merged["params"]["agents"], merged["params"]["scenarios"], "ta_set"
        )}  # fmt: skip
        print(report.markdown_table(by_set, compare_paper=True))
    ta_readings(merged)
    per_scan_sr(merged)
    return merged


def _options(args: argparse.Namespace) -> dict:
    return {
        "starts": args.starts,
        "episodes": args.episodes,
        "seed": 0,
        "train_steps": args.train_steps,
        "policy_dir": args.policies,
        "sample_policies": args.sample_policies,
        "protocol": args.protocol,
        "static_seed": args.static_seed,
        "workers": args.workers,
        "ta_set": not args.skip_ta_set,
        "executor": args.executor,
        "n_envs": args.envs,
    }


def ta_readings(merged: dict) -> None:
    """Which TA reading brings the Random (and Oracle) rows nearer the paper's printed TA."""
    paper = paper_table()
    print("== TA readings against the paper's (Static, then DOM per scenario, mean |difference|)")
    for agent, policy in (("random", "Random"), ("oracle", "Oracle")):
        if agent not in merged["params"]["agents"]:
            continue
        readings = ("ta_time", "ta_set") if merged["params"].get("ta_set", True) else ("ta_time",)
        for field in readings:
            scenarios = merged["params"]["scenarios"]
            table = aggregate.navigation_table(merged["records"], [agent], scenarios, field)
            ours, theirs = [], []
            for row in table:
                if row["metric"] != "TA" or row["scenario"] == "average":
                    continue
                printed = paper[(policy, "TA", row["scenario"])]
                ours += [row["static"], row["dom"]]
                theirs += [float(printed[0]), float(printed[1])]
            gap = statistics.mean(abs(a - b) for a, b in zip(ours, theirs, strict=True))
            shown = " ".join(f"{value:.1f}" for value in ours)
            print(f"{agent:<7} {field:<8} {shown}   mean |ours - paper| {gap:.1f}")


def per_scan_sr(merged: dict) -> None:
    """The learned agents' static and DOM SR per scan (before/after comparisons)."""
    learned = [a for a in merged["params"]["agents"] if "ppo" in a]
    if not learned:
        return
    print("== learned agents' SR per scan: static, DOM mean of the scenarios run")
    for index, graph in enumerate(merged["graphs"]):
        for agent in learned:
            rows = [r for r in merged["records"] if r["graph"] == index and r["agent"] == agent]
            static = [r["sr"] for r in rows if r["scenario"] == "static"]
            dynamic = {}
            for scenario in ("random", "semi-routine", "routine"):
                values = [r["sr"] for r in rows if r["scenario"] == scenario]
                if values:
                    dynamic[scenario] = 100 * statistics.mean(values)
            dom = statistics.mean(dynamic.values()) if dynamic else float("nan")
            detail = " / ".join(f"{v:.1f}" for v in dynamic.values())
            name = str(graph.get("name", index))
            static_sr = 100 * statistics.mean(static)
            print(f"{name:<12} {agent:<9} static {static_sr:5.1f}  DOM {dom:5.1f} ({detail})")


def denominators(scans: dict[str, dict], merged: dict, args: argparse.Namespace) -> None:
    """SR of the untrained agents against bounded searches instead of the exact optimum."""
    params = merged["params"]
    agents = [a for a in ("random", "oracle") if a in params["agents"]]
    if not agents:
        return
    print(f"== SR denominators: {', '.join(DENOMINATORS)} against the exact optimum")
    bounds: dict[str, dict[tuple, int]] = {spec: {} for spec in DENOMINATORS}
    config = protocol.EvaluationConfig(
        agents=("random",),
        starts=params["starts"],
        episodes=params["episodes"],
        protocol=params["protocol"],
        static_seed=params.get("static_seed"),
    )
    began = time.perf_counter()
    for index, graph in enumerate(merged["graphs"]):
        doms = {
            s: domify.run(
                domify.DomifyConfig(scenario=s, steps=30, episodes=args.episodes, seed=0),
                scans[graph["name"]],
            ).document
            for s in SCENARIOS
        }
        _, (prepared,), _ = protocol.prepare(config, [doms], [])
        for scenario, document in prepared.items():
            view = DomView(document)
            for e in range(params["episodes"]):
                episode = view.episode(e)
                for start in graph["starts"]:
                    for spec in DENOMINATORS:
                        key = (index, scenario, start, episode.number)
                        bounds[spec][key] = bounded.best_found(
                            episode, start, spec, params["no_stay"]
                        )
    print(f"({time.perf_counter() - began:.0f} s)")
    paper = paper_table()
    for agent in agents:
        policy = {"random": "Random", "oracle": "Oracle"}[agent]
        printed = [
            float(paper[(policy, "SR", s)][i])
            for s in ("random", "semi-routine", "routine")
            for i in (0, 1)
        ]
        for spec in ("exact", *DENOMINATORS):
            cells = []
            for scenario in ("random", "semi-routine", "routine"):
                for which in ("static", scenario):
                    rows = [
                        r
                        for r in merged["records"]
                        if r["agent"] == agent and r["scenario"] == which
                    ]
                    if spec == "exact":
                        cells.append(100 * statistics.mean(r["sr"] for r in rows))
                    else:
                        cells.append(bounded.sr_against(rows, bounds[spec]) or 0.0)
            gap = statistics.mean(abs(a - b) for a, b in zip(cells, printed, strict=True))
            doms = f"{cells[1]:5.1f} / {cells[3]:5.1f} / {cells[5]:5.1f}"
            print(
                f"{agent:<7} {spec:<12} static {cells[0]:5.1f}  DOM {doms}"
                f"   mean |ours - paper| {gap:.1f}"
            )


def limits_and_policies(document: dict, train_steps: int) -> None:
    import tempfile

    from real2sim.errors import InputError
    from real2sim.evaluate import env

    print(f"== limits and stored policies on {SMALL_SCAN}")
    semi = domify.run(
        domify.DomifyConfig(scenario="semi-routine", steps=30, episodes=3, seed=0), document
    ).document
    config = protocol.EvaluationConfig(agents=("random",), episodes=5_000_000)
    began = time.perf_counter()
    try:
        protocol.run(config, [{"semi-routine": semi}])
    except InputError as refused:
        print(f"--episodes 5000000 refused in {(time.perf_counter() - began) * 1000:.1f} ms: "
              f"{str(refused)[:90]}...")  # fmt: skip
    dom = DomView(semi)
    training = env.TrainingConfig(agent="tap-ppo", steps=train_steps, seed=0)
    with tempfile.TemporaryDirectory() as folder:
        began = time.perf_counter()
        trained = env.train_policy(dom, training, directory=Path(folder))
        first = time.perf_counter() - began
        began = time.perf_counter()
        loaded = env.train_policy(dom, training, directory=Path(folder))
        second = time.perf_counter() - began
    assert loaded.reused and not trained.reused
    rng = random.Random(0)
    cases = [(rng.randrange(dom.num_episodes), rng.choice(dom.node_ids)) for _ in range(50)]
    same = sum(
        _greedy_walk(trained.model, dom, case) == _greedy_walk(loaded.model, dom, case)
        for case in cases
    )
    print(
        f"policy of {train_steps} steps: trained and saved in {first:.1f} s, rebuilt and loaded "
        f"in {second * 1000:.0f} ms; the same greedy walk in {same} of {len(cases)} episodes"
    )


def _greedy_walk(model: object, dom: DomView, case: tuple[int, str]) -> list[int]:
    from real2sim.evaluate import env

    simulator = env.FindingSimulator(dom, env.REWARDS["tap-ppo"])
    observation = simulator.begin(case[0], dom.node_index(case[1]))
    walk, done = [], False
    while not done:
        action, _ = model.predict(  # type: ignore[attr-defined]
            observation, action_masks=simulator.action_mask(), deterministic=True
        )
        walk.append(int(action))
        observation, _, done, _ = simulator.step(int(action))
    return walk


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--shared", type=Path, default=Path(__file__).resolve().parents[2] / "shared"
    )
    parser.add_argument("--quick", action="store_true", help="CI size (a few minutes)")
    parser.add_argument("--agents", default="random,oracle,tap,ppo,tap-ppo")
    parser.add_argument("--starts", type=int, default=None)
    parser.add_argument("--episodes", type=int, default=None)
    parser.add_argument("--train-steps", type=int, default=None)
    parser.add_argument("--scans", default=None, help="comma-separated scans for the table")
    parser.add_argument("--policies", type=Path, default=None, help="cache of trained policies")
    parser.add_argument(
        "--sample-policies", action="store_true", help="PPO agents sample their moves (seeded)"
    )
    parser.add_argument("--out", type=Path, default=None, help="write results JSON and report")
    parser.add_argument("--protocol", default="auto", help="auto (paper on these scans) or free")
    parser.add_argument("--static-seed", default=None, help="fixed or per-episode")
    parser.add_argument(
        "--denominators", action="store_true", help="SR against bounded searches (random, oracle)"
    )
    parser.add_argument("--workers", type=int, default=1, help="processes per scan's work plan")
    parser.add_argument("--envs", type=int, default=1, help="environments per learned policy")
    parser.add_argument(
        "--one-plan", action="store_true", help="every scan in one work plan (no per-scan lines)"
    )
    parser.add_argument("--executor", default="local", help="local or ray")
    parser.add_argument("--skip-optimum", action="store_true")
    parser.add_argument(
        "--skip-ta-set", action="store_true", help="the timestep TA only (the table's reading)"
    )
    parser.add_argument("--skip-table", action="store_true")
    parser.add_argument("--skip-limits", action="store_true")
    args, _ = parser.parse_known_args()
    quick = args.quick
    args.starts = args.starts or (2 if quick else 10)
    args.episodes = args.episodes or (3 if quick else 20)
    args.train_steps = args.train_steps or (2048 if quick else 50_000)
    table_scans = (
        args.scans.split(",")
        if args.scans
        else ([SMALL_SCAN, "Z6MFQCViBuw"] if quick else list(PAPER_SCANS))
    )

    scans = {
        scan.scan: scan.document
        for scan in mp3d.run(mp3d.ImportConfig(connectivity=(args.shared / "data" / "mp3d",)))
    }
    began = time.perf_counter()
    if not args.skip_limits:
        limits_and_policies(scans[SMALL_SCAN], args.train_steps)
        print()
    if not args.skip_optimum:
        optimum_times(scans, starts=2 if quick else 5, episodes=2 if quick else 5)
        print()
        enumeration_ratio(scans[SMALL_SCAN], range(4, 9 if quick else 11), starts=2)
        print()
    if not args.skip_table:
        merged = navigation_table(scans, table_scans, args)
        if args.denominators:
            denominators(scans, merged, args)
        if args.out is not None:
            args.out.mkdir(parents=True, exist_ok=True)
            from real2sim import documents

            (args.out / "results.json").write_text(documents.dumps(merged), encoding="utf-8")
            report.write_report(merged, args.out)
            (args.out / "inferences.json").write_text(
                json.dumps(report.paper_inferences(merged), indent=2) + "\n", encoding="utf-8"
            )
            print(f"wrote {args.out}/results.json and the report beside it")
    print(f"benchmark wall time {time.perf_counter() - began:.0f} s")


if __name__ == "__main__":
    sys.exit(main())
