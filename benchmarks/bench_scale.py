"""Benchmark: training throughput with n_envs and exact TA time, each against today's path.

1. Env steps per second of training one tap-ppo policy on Z6MFQCViBuw (paper rules: no stay)
   as before this issue (one env, SB3's own loop, torch.distributions' checks on), then with
   n_envs 1 (checks off) and 4 / 8 / 16 (the numpy environments, fused Adam), in one run.
2. Exact TA per (start, episode) under random transit, paper object set, a random walk's
   trajectory: ta_time, and ta_set now (search, then the integer program) against the former
   search alone, same values checked. With --ta-baseline DIR, ta_time alone is also timed
   with the code of an earlier checkout on the same cases (same values checked), scan by scan.

    python benchmarks/bench_scale.py                       # 8192 steps; 3 scans x 3 x 5
    python benchmarks/bench_scale.py --steps 50000 --scans all --episodes 5 --starts 10
    git worktree add /tmp/issue17 33bcd22   # the code when issue 17 was filed
    python benchmarks/bench_scale.py --skip-training --skip-ta-set --scans all --episodes 2 \
        --starts 3 --ta-baseline /tmp/issue17
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from real2sim import domify, mp3d
from real2sim.evaluate import env, optimum, protocol, rules
from real2sim.evaluate.paper import PAPER_SCANS
from real2sim.evaluate.set_alignment import BUDGET, set_alignment
from real2sim.evaluate.task import DomView

SCENARIOS = ("static", "random", "semi-routine", "routine")


def training_throughput(document: dict, steps: int, counts: list[int]) -> None:
    dom = DomView(domify.run(domify.DomifyConfig(steps=30, episodes=20, seed=0), document).document)
    print(f"== training one tap-ppo policy, {steps} env steps, {len(dom.node_ids)} nodes")
    env.train_policy(dom, env.TrainingConfig(steps=256, no_stay=True, n_envs=1))  # imports
    base = _former_one_env_rate(dom, steps)
    print(f"former 1 env: {base:>6.0f} env steps/s  (before this issue: checks on)", flush=True)
    for n_envs in counts:
        config = env.TrainingConfig(steps=steps, no_stay=True, n_envs=n_envs)
        began = time.perf_counter()
        env.train_policy(dom, config)
        rate = steps / (time.perf_counter() - began)
        print(f"n_envs {n_envs:>2}:   {rate:>6.0f} env steps/s  ({rate / base:.2f}x)", flush=True)


def _former_one_env_rate(dom: DomView, steps: int) -> float:
    """Env steps/s of one env as trained before this issue: torch.distributions' argument
    checks on (the weights are the same bit for bit; only the time differs)."""
    import torch

    class ChecksOn(env._TorchThreads):
        def __enter__(self) -> None:
            super().__enter__()
            torch.distributions.Distribution.set_default_validate_args(True)

    current = env._TorchThreads
    env._TorchThreads = ChecksOn  # type: ignore[misc]
    try:
        began = time.perf_counter()
        env.train_policy(dom, env.TrainingConfig(steps=steps, no_stay=True, n_envs=1))
        return steps / (time.perf_counter() - began)
    finally:
        env._TorchThreads = current  # type: ignore[misc]


def paper_random_dom(document: dict, episodes: int) -> DomView:
    """The random-transit DOM restricted to the paper's object set (as the protocol scores)."""
    group = {
        scenario: domify.run(
            domify.DomifyConfig(scenario=scenario, steps=30, episodes=episodes, seed=0), document
        ).document
        for scenario in SCENARIOS
    }
    return DomView(rules.common_objects(group, "bench", [])["random"])


def ta_times(document: dict, episodes: int, starts: int) -> dict[str, list[float]]:
    """Seconds per (start, episode) of exact TA: ``ta_time``, ``ta_set`` now (search, then the
    integer program past its small budget) and ``ta_set`` as it was (the search alone, to
    250,000 expansions); the two ``ta_set`` values are checked equal where both are exact."""
    dom = paper_random_dom(document, episodes)
    rng = random.Random(0)
    times: dict[str, list[float]] = {"ta_time": [], "ta_set": [], "ta_set former": []}
    inexact = {"now": 0, "former": 0}
    for e in range(episodes):
        search = optimum.EpisodeSearch(dom.episode(e), no_stay=True)
        for start in protocol.choose_starts(dom, starts, 0, no_stay=True):
            best = search.optimum(start)
            walk = [start]
            for _ in range(dom.steps - 1):
                moves = dom.moves(walk[-1], no_stay=True)
                walk.append(moves[rng.randrange(len(moves))])
            search.suffix_sets(dom.node_index(start), best.value)  # shared by both, as in runs
            began = time.perf_counter()
            by_time = search.alignment(best, walk)
            times["ta_time"].append(time.perf_counter() - began)
            began = time.perf_counter()
            now = set_alignment(search, best, walk, [by_time.trajectory])
            times["ta_set"].append(time.perf_counter() - began)
            began = time.perf_counter()
            former = set_alignment(
                search,
                best,
                walk,
                [by_time.trajectory],
                budget=BUDGET,
                proof_seconds=0,
                object_reach=False,
            )
            times["ta_set former"].append(time.perf_counter() - began)
            inexact["former"] += not former.exact
            inexact["now"] += not now.exact
            if now.exact and former.exact:
                assert now.shared * former.size == former.shared * now.size, (e, start)
            elif now.exact:  # the former search's value was a lower bound
                assert now.shared * former.size >= former.shared * now.size, (e, start)
        search.clear_cache()
    if any(inexact.values()):
        print(
            f"  ({inexact['now']} solves now and {inexact['former']} former ones ran out of their"
            " budget: their values are lower bounds and their times capped)"
        )
    return times


def ta_time_only(document: dict, episodes: int, starts: int) -> list[tuple[float, int]]:
    """Seconds and agreement of ``ta_time`` alone on the cases of :func:`ta_times` (the same
    walks), with only what every version of real2sim since issue 15 has: for ``--ta-baseline``,
    which runs this in an older checkout."""
    dom = paper_random_dom(document, episodes)
    rng = random.Random(0)
    measured = []
    for e in range(episodes):
        search = optimum.EpisodeSearch(dom.episode(e), no_stay=True)
        for start in protocol.choose_starts(dom, starts, 0, no_stay=True):
            best = search.optimum(start)
            walk = [start]
            for _ in range(dom.steps - 1):
                moves = dom.moves(walk[-1], no_stay=True)
                walk.append(moves[rng.randrange(len(moves))])
            search.suffix_sets(dom.node_index(start), best.value)
            began = time.perf_counter()
            agreement = search.alignment(best, walk).agreement
            measured.append((time.perf_counter() - began, agreement))
        search.clear_cache()
    return measured


def _ta_time_at(checkout: Path, shared: Path, name: str, episodes: int, starts: int) -> Any:
    """:func:`ta_time_only` on scan ``name`` with the real2sim of ``checkout`` (a subprocess
    whose import path starts there)."""
    completed = subprocess.run(
        [
            sys.executable,
            __file__,
            "--ta-time-only",
            "--shared",
            str(shared),
            "--scans",
            name,
            "--episodes",
            str(episodes),
            "--starts",
            str(starts),
        ],
        env={**os.environ, "PYTHONPATH": str(checkout)},
        capture_output=True,
        text=True,
        check=False,
    )
    if completed.returncode != 0:
        sys.exit(f"--ta-baseline {checkout}: the baseline run failed:\n{completed.stderr}")
    return json.loads(completed.stdout)


def _figures(seconds: list[float]) -> str:
    return f"{statistics.mean(seconds) * 1000:>8.1f} ms mean {max(seconds):>6.2f} s worst"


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
    parser.add_argument(
        "--ta-baseline",
        type=Path,
        help="a checkout of an earlier real2sim (git worktree add DIR COMMIT): ta_time is also "
        "timed with its code on the same cases, scan by scan in the same run",
    )
    parser.add_argument(
        "--skip-ta-set", action="store_true", help="only ta_time (with --ta-baseline: alone)"
    )
    parser.add_argument("--ta-time-only", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    scans = {
        scan.scan: scan.document
        for scan in mp3d.run(mp3d.ImportConfig(connectivity=(args.shared / "data" / "mp3d",)))
    }
    if args.ta_time_only:  # the baseline's side of --ta-baseline: JSON on stdout
        names = list(PAPER_SCANS) if args.scans == "all" else args.scans.split(",")
        print(json.dumps([ta_time_only(scans[n], args.episodes, args.starts) for n in names]))
        return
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
    began = time.perf_counter()
    ta_time_only(scans[names[0]], 1, 1)
    print(
        f"  compiled search ready in {time.perf_counter() - began:.1f} s (numba compiles it on a "
        "machine's first run, then loads it from its cache; not counted below)",
        flush=True,
    )
    every: dict[str, list[float]] = {}
    for name in names:
        times = {} if args.skip_ta_set else ta_times(scans[name], args.episodes, args.starts)
        if args.ta_baseline is not None:
            now = ta_time_only(scans[name], args.episodes, args.starts)
            (then,) = _ta_time_at(args.ta_baseline, args.shared, name, args.episodes, args.starts)
            assert [a for _, a in now] == [a for _, a in then], f"{name}: TA values differ"
            times["ta_time alone"] = [s for s, _ in now]
            times["ta_time baseline"] = [s for s, _ in then]
            print(
                f"{name:<12} ta_time alone {_figures(times['ta_time alone'])} | at the baseline "
                f"{_figures(times['ta_time baseline'])} (same values)",
                flush=True,
            )
        if "ta_time" in times:
            times["both now"] = [
                a + b for a, b in zip(times["ta_time"], times["ta_set"], strict=True)
            ]
            times["both former"] = [
                a + b for a, b in zip(times["ta_time"], times["ta_set former"], strict=True)
            ]
            print(
                f"{name:<12} ta_time {_figures(times['ta_time'])} | ta_set "
                f"{_figures(times['ta_set'])} | ta_set former {_figures(times['ta_set former'])}",
                flush=True,
            )
        for reading, seconds in times.items():
            every.setdefault(reading, []).extend(seconds)
    print("all scans:")
    for reading, seconds in every.items():
        print(f"  {reading:<16} {_figures(seconds)}")
    if args.ta_baseline is not None:
        ratio = statistics.mean(every["ta_time baseline"]) / statistics.mean(every["ta_time alone"])
        print(f"  ta_time against the baseline {args.ta_baseline}: {ratio:.2f}x on the mean")
    if "both now" in every:
        speed_up = statistics.mean(every["both former"]) / statistics.mean(every["both now"])
        print(f"  both readings: {speed_up:.1f}x faster on the mean than the former search")


if __name__ == "__main__":
    sys.exit(main())
