"""Benchmark: domify on generated 1k / 10k / 100k-node grids (T=30, E=20), and the 306-byte
alias-bomb manifest; time and peak memory, before and after shortest paths were made on demand.

"Before" is real2sim/domify.py (and ingest/manifest.py) as of ``--before`` (a git commit, by
default the last one with the single-file domify), loaded from a temporary copy. Every case runs
in its own process, so its peak RSS (ru_maxrss) is its own, under an address-space cap and a
time limit (the old code grew about 50 MB/s on the 100k grid until killed). A second run of the
same case under tracemalloc gives the peak of Python's allocations.

    python benchmarks/bench_domify_scale.py [--sides 32,100,316] [--skip-before]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
BEFORE_COMMIT = "928724f"
MEMORY_CAP = 4 * 2**30  # bytes of address space a case may use
TIME_LIMIT = 240  # seconds a case may run
TRACED_TIME_LIMIT = 900  # seconds for its tracemalloc run (which is 3 to 5 times slower)
TRACED_ONLY_UNDER = 60  # seconds: slower cases skip the tracemalloc run

ALIAS_BOMB = """\
nodes:
 desk:
  images: [&a [photo.jpg,a,a,a,a,a,a,a,a],
   &b [*a,*a,*a,*a,*a,*a,*a,*a,*a],
   &c [*b,*b,*b,*b,*b,*b,*b,*b,*b],
   &d [*c,*c,*c,*c,*c,*c,*c,*c,*c],
   &e [*d,*d,*d,*d,*d,*d,*d,*d,*d],
   &f [*e,*e,*e,*e,*e,*e,*e,*e,*e],
   &g [*f,*f,*f,*f,*f,*f,*f,*f,*f],
   [*g,*g,*g,*g,*g,*g,*g,*g,*g]]
"""


def grid_document(side: int) -> dict[str, Any]:
    """A side x side grid, 1 m between neighbours, rooms in blocks of 10 x 10 nodes."""
    import networkx as nx

    from real2sim import documents
    from real2sim.rooms import ROOMS

    graph = nx.Graph(name=f"grid{side}", distance_unit="m")
    for row in range(side):
        for column in range(side):
            room = ROOMS[((row // 10) * 7 + column // 10) % len(ROOMS)]
            graph.add_node(f"{row}-{column}", room=room)
    for row in range(side):
        for column in range(side):
            if column + 1 < side:
                graph.add_edge(f"{row}-{column}", f"{row}-{column + 1}", distance=1.0)
            if row + 1 < side:
                graph.add_edge(f"{row}-{column}", f"{row + 1}-{column}", distance=1.0)
    return documents.new_document(
        "scene-graph", params={"source": "bench"}, graph=documents.graph_to_data(graph)
    )


def load_module(name: str, path: Path) -> Any:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def worker(case: str, source: str, traced: bool) -> None:
    """Run one case in this process and print its figures as one JSON line."""
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))
    if case == "alias-bomb":
        module = load_module("manifest_under_test", Path(source)) if source else None
        if module is None:
            from real2sim.ingest import manifest as module
        path = Path(tempfile.mkdtemp()) / "capture.yaml"
        path.write_text(ALIAS_BOMB, encoding="utf-8")
        work = lambda: module.read_manifest(path)  # noqa: E731
    else:
        if source:
            module = load_module("domify_under_test", Path(source))
        else:
            from real2sim import domify as module
        document = grid_document(int(case))
        config = module.DomifyConfig(scenario="semi-routine", steps=30, episodes=20, seed=0)
        work = lambda: module.run(config, document)  # noqa: E731
    if traced:
        tracemalloc.start()
    start = time.perf_counter()
    try:
        work()
        outcome = "ok"
    except MemoryError:
        outcome = "MemoryError"
    except Exception as error:  # the new code refuses the bomb: that is its result
        outcome = f"{type(error).__name__}: {str(error)[:70]}"
    elapsed = time.perf_counter() - start
    peak = tracemalloc.get_traced_memory()[1] if traced else 0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({"seconds": elapsed, "traced": peak, "rss": rss, "outcome": outcome}))


def measure(case: str, source: str, traced: bool) -> dict[str, Any]:
    command = [sys.executable, __file__, "--worker", case, source, "traced" if traced else "-"]
    limit = TRACED_TIME_LIMIT if traced else TIME_LIMIT
    start = time.perf_counter()
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=limit)
    except subprocess.TimeoutExpired:
        return {"outcome": f"killed after {limit} s", "seconds": time.perf_counter() - start}
    lines = result.stdout.strip().splitlines()
    if result.returncode != 0 or not lines:
        return {"outcome": f"died ({result.stderr.strip().splitlines()[-1:]})", "seconds": 0}
    return json.loads(lines[-1])


def report(label: str, case: str, source: str) -> None:
    timed = measure(case, source, traced=False)
    line = f"  {label:<7} {timed['seconds']:7.2f} s"
    if "rss" in timed:
        line += f"  peak RSS {timed['rss'] / 2**20:7.0f} MB"
    finished = timed["outcome"] == "ok" or timed["outcome"].startswith("InputError")
    if finished and timed["seconds"] < TRACED_ONLY_UNDER:
        traced = measure(case, source, traced=True)
        if "traced" in traced:
            line += f"  tracemalloc peak {traced['traced'] / 2**20:7.1f} MB"
        else:
            line += f"  tracemalloc run {traced['outcome']}"
    print(f"{line}  ({timed['outcome']})", flush=True)


def old_file(commit: str, path: str, folder: Path) -> str:
    """The file ``path`` as of ``commit``, written into ``folder``; "" when git cannot say."""
    try:
        text = subprocess.run(
            ["git", "-C", str(REPO), "show", f"{commit}:{path}"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return ""
    target = folder / Path(path).name
    target.write_text(text, encoding="utf-8")
    return str(target)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sides", default="32,100,316", help="grid sides (nodes = side^2)")
    parser.add_argument("--before", default=BEFORE_COMMIT, help="git commit of 'before'")
    parser.add_argument("--skip-before", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        before = {"domify": "", "manifest": ""}
        if not args.skip_before:
            before = {
                "domify": old_file(args.before, "real2sim/domify.py", Path(folder)),
                "manifest": old_file(args.before, "real2sim/ingest/manifest.py", Path(folder)),
            }
        for side in map(int, args.sides.split(",")):
            print(f"{side * side:,}-node grid ({side} x {side}), semi-routine, T=30, E=20:")
            if before["domify"]:
                report("before", str(side), before["domify"])
            report("after", str(side), "")
        print(f"the {len(ALIAS_BOMB.encode())}-byte alias-bomb manifest (read_manifest):")
        if before["manifest"]:
            report("before", "alias-bomb", before["manifest"])
        report("after", "alias-bomb", "")


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--worker":
        worker(sys.argv[2], sys.argv[3], sys.argv[4] == "traced")
    else:
        main()
