"""Benchmark: training throughput with n_envs and exact TA time, each against today's path.

1. Env steps per second of training one tap-ppo policy on Z6MFQCViBuw (paper rules: no stay)
   with n_envs 1 (SB3's own loop over one gymnasium env: today's path) and 4 / 8 / 16 (the
   numpy environments), in one run.
2. Exact TA per (start, episode) under random transit, paper object set, a random walk's
   trajectory: ta_time and ta_set, the current search against the former one
   (``set_alignment(..., reference=True)``), same values checked.

    python benchmarks/bench_scale.py                       # 8192 steps; 3 scans x 3 x 5
    python benchmarks/bench_scale.py --steps 50000 --scans all --episodes 5 --starts 10
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import time
from pathlib import Path

from real2sim import domify, mp3d
from real2sim.evaluate import env, optimum, protocol, rules
from real2sim.evaluate.paper import PAPER_SCANS
from real2sim.evaluate.set_alignment import set_alignment
from real2sim.evaluate.task import DomView

SCENARIOS = ("static", "random", "semi-routine", "routine")


def training_throughput(document: dict, steps: int, counts: list[int]) -> None:
    dom = DomView(domify.run(domify.DomifyConfig(steps=30, episodes=20, seed=0), document).document)
    print(f"== training one tap-ppo policy, {steps} env steps, {len(dom.node_ids)} nodes")
    env.train_policy(dom, env.TrainingConfig(steps=256, no_stay=True, n_envs=1))  # imports
    base = None
    for n_envs in counts:
        config = env.TrainingConfig(steps=steps, no_stay=True, n_envs=n_envs)
        began = time.perf_counter()
        env.train_policy(dom, config)
        rate = steps / (time.perf_counter() - began)
        base = base or rate
        label = "today's path" if n_envs == 1 else f"{rate / base:.2f}x"
        print(f"n_envs {n_envs:>2}: {rate:>6.0f} env steps/s  ({label})", flush=True)


def paper_random_dom(document: dict, episodes: int) -> DomView:
    """The random-transit DOM restricted to the paper's object set (as the protocol scores)."""
    group = {
        scenario: domify.run(
            domify.DomifyConfig(scenario=scenario, steps=30, episodes=episodes, seed=0), document
        ).document
        for scenario in SCENARIOS
    }
    return DomView(rules.common_objects(group, "bench", [])["random"])


def ta_times(document: dict, episodes: int, starts: int) -> tuple[list[float], list[float]]:
    """Seconds of exact TA (both readings) per (start, episode): now, and the former search."""
    dom = paper_random_dom(document, episodes)
    rng = random.Random(0)
    now, former = [], []
    for e in range(episodes):
        search = optimum.EpisodeSearch(dom.episode(e), no_stay=True)
        for start in protocol.choose_starts(dom, starts, 0, no_stay=True):
            best = search.optimum(start)
            walk = [start]
            for _ in range(dom.steps - 1):
                moves = dom.moves(walk[-1], no_stay=True)
                walk.append(moves[rng.randrange(len(moves))])
            search.suffix_sets(dom.node_index(start), best.value)  # shared by both, as in runs
            results = []
            for reference, times in ((False, now), (True, former)):
                began = time.perf_counter()
                by_time = search.alignment(best, walk)
                results.append(
                    set_alignment(search, best, walk, [by_time.trajectory], reference=reference)
                )
                times.append(time.perf_counter() - began)
            assert results[0] == results[1], (e, start)
        search.clear_cache()
    return now, former


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--shared", type=Path, default=Path(__file__).resolve().parents[2] / "shared"
    )
    parser.add_argument("--steps", type=int, default=8192)
    parser.add_argument("--envs", default="1,4,8,16")
    parser.add_argument("--scans", default="8194nk5LbLH,Z6MFQCViBuw,x8F5xyUWy9e", help="or all")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--starts", type=int, default=5)
    parser.add_argument("--skip-training", action="store_true")
    parser.add_argument("--skip-ta", action="store_true")
    args = parser.parse_args()
    scans = {
        scan.scan: scan.document
        for scan in mp3d.run(mp3d.ImportConfig(connectivity=(args.shared / "data" / "mp3d",)))
    }
    if not args.skip_training:
        training_throughput(
            scans["Z6MFQCViBuw"], args.steps, [int(n) for n in args.envs.split(",")]
        )
        print()
    if args.skip_ta:
        return
    names = list(PAPER_SCANS) if args.scans == "all" else args.scans.split(",")
    print(
        f"== exact TA (ta_time + ta_set) per (start, episode): {args.starts} starts x "
        f"{args.episodes} episodes, random transit, paper objects, a random walk"
    )
    every_now, every_former = [], []
    for name in names:
        now, former = ta_times(scans[name], args.episodes, args.starts)
        every_now += now
        every_former += former
        print(
            f"{name:<12} now {statistics.mean(now) * 1000:>8.1f} ms mean {max(now):>7.2f} s "
            f"worst | former {statistics.mean(former) * 1000:>8.1f} ms mean "
            f"{max(former):>7.2f} s worst",
            flush=True,
        )
    mean_now, mean_former = statistics.mean(every_now), statistics.mean(every_former)
    print(f"all: now {mean_now * 1000:.1f} ms mean, {max(every_now):.2f} s worst; former "
          f"{mean_former * 1000:.1f} ms mean, {max(every_former):.2f} s worst; "
          f"{mean_former / mean_now:.2f}x on the mean")  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
