"""Benchmark: ``evaluate --perception detector`` on the bundled real example (the office frames).

The example is built with the int8 TFLite YOLO model, a bottle and a mug are composited into its
photos, and a random DOM of both (plus the static one evaluate derives) is evaluated with
random, oracle and tap:

1. The cost of the detector over perfect perception: perfect; detector with nothing cached (the
   per-(node, object, view) layers made and detected); detector with the layers cached but not
   the detections; detector with both cached (should cost what perfect costs); both.
2. The detection rate per object, and SR, TA and found per agent and scenario with each
   perception side by side, and SR's difference.

    python benchmarks/bench_perception.py
    python benchmarks/bench_perception.py --episodes 10 --steps 30 --model path/to/model
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from real2sim.evaluate import protocol, report, stage
from real2sim.render import LAYERS_DIRNAME, PERCEPTION_DIRNAME

REPO = Path(__file__).resolve().parent.parent
EXAMPLE = REPO / "examples" / "office_photos"
MODEL = REPO.parent / "shared" / "models" / "yolov8n_int8.tflite"
OBJECTS = ("bottle", "book", "mug")
NODES = "desk_front, desk_corner, desk_side"
AGENTS = ("random", "oracle", "tap")


def real2sim(*args: object, cwd: Path, check: bool = True) -> bool:
    done = subprocess.run(
        [sys.executable, "-m", "real2sim", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
    )
    if done.returncode != 0 and check:
        raise SystemExit(f"real2sim {' '.join(map(str, args))} failed:\n{done.stderr}")
    if done.returncode != 0:
        print(" ".join(done.stderr.split())[:300])
    return done.returncode == 0


def build(root: Path, model: Path, steps: int, episodes: int) -> tuple[Path, Path]:
    """The office built and tagged, the objects composited, a random DOM of them."""
    photos = Path(shutil.copytree(EXAMPLE, root / "office"))
    began = time.perf_counter()
    real2sim("build", photos, "--model", model, "--episodes", "2", cwd=root)
    # An object composite cannot make (no picture of it) stays in the DOM: it is found nowhere.
    made = [n for n in OBJECTS if real2sim("composite", "--object", n, "-w", photos, cwd=root,
                                           check=False)]  # fmt: skip
    print(f"composited: {', '.join(made) or 'nothing'} of {', '.join(OBJECTS)}")
    habits = root / "habits.yaml"
    habits.write_text("".join(f"{name}:\n  nodes: [{NODES}]\n" for name in OBJECTS), "utf-8")
    dom = root / "random.dom.json"
    real2sim(
        "domify", "-w", photos, "--habits", habits, "--steps", steps, "--episodes", episodes,
        "--scenario", "random", "-o", dom, cwd=root,
    )  # fmt: skip
    print(f"built, composited and domified in {time.perf_counter() - began:.1f} s")
    return photos / ".real2sim", dom


def timed_run(
    workspace: Path, dom: Path, out: Path, perception: str, model: Path, episodes: int
) -> tuple[float, dict]:
    config = protocol.EvaluationConfig(
        agents=AGENTS,
        starts=3,
        episodes=episodes,
        seed=0,
        perception=perception,
        perception_model=str(model),
    )
    sources = stage.load([str(dom)], workspace)
    began = time.perf_counter()
    outcome = stage.run(config, sources, out)
    return time.perf_counter() - began, outcome.results


def costs(workspace: Path, dom: Path, out: Path, model: Path, episodes: int) -> dict:
    print("\n== cost of the detector over perfect perception (seconds, in process)")
    cases = [
        ("perfect", "perfect", ()),
        ("detector, nothing cached", "detector", (LAYERS_DIRNAME, PERCEPTION_DIRNAME)),
        ("detector, layers cached", "detector", (PERCEPTION_DIRNAME,)),
        ("detector, all cached", "detector", ()),
        ("both, all cached", "both", ()),
    ]
    kept: dict = {}
    base = None
    for number, (label, perception, cleared) in enumerate(cases):
        for folder in cleared:
            shutil.rmtree(workspace / folder, ignore_errors=True)
        seconds, results = timed_run(
            workspace, dom, out / f"run{number}.results.json", perception, model, episodes
        )
        base = seconds if base is None else base
        spent = results["timing"].get("perception_seconds")
        shown = f"{spent:.2f} s finding what the detector sees" if spent is not None else ""
        print(f"{label:<26} {seconds:7.2f}  x{seconds / base:5.2f}  {shown}")
        kept[perception] = results
    return kept


def comparison(both: dict) -> None:
    print("\n== detection by the same YOLO (IoU >= 0.5), per object")
    print(" | ".join(report.DETECTION_HEADER))
    for row in report.detection_rows(both):
        print(" | ".join(row))
    print("\n== SR, TA and found per agent, perfect vs detector")
    print("SR det: against the optimum seen through the detector (the table's SR); e2e: found")
    print("through the detector / the optimum of the world as it is; diff: e2e - SR perf")
    print(f"{'agent':<8} {'scenario':<9} {'SR perf':>7} {'SR det':>7} {'e2e':>7} {'diff':>7} "
          f"{'TA perf':>7} {'TA det':>7} {'found':>11} {'|O*|':>11}")  # fmt: skip
    for row in both["perception"]["side_by_side"]:
        end_to_end = row["sr_detector_true_optimum"]
        print(
            f"{row['agent']:<8} {row['scenario']:<9} {row['sr_perfect']:7.1f} "
            f"{row['sr_detector']:7.1f} {end_to_end:7.1f} {end_to_end - row['sr_perfect']:+7.1f} "
            f"{row['ta_perfect']:7.1f} {row['ta_detector']:7.1f} "
            f"{row['found_perfect']:5.2f}/{row['found_detector']:<5.2f} "
            f"{row['optimum_perfect']:5.2f}/{row['optimum_detector']:<5.2f}"
        )
    for warning in both["warnings"]:
        print(f"warning: {warning}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=MODEL)
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--episodes", type=int, default=5)
    options = parser.parse_args()
    if not options.model.is_file():
        raise SystemExit(f"needs the model {options.model} (give --model)")
    with tempfile.TemporaryDirectory(prefix="bench-perception-") as folder:
        root = Path(folder)
        workspace, dom = build(root, options.model, options.steps, options.episodes)
        out = root / "results"
        out.mkdir()
        kept = costs(workspace, dom, out, options.model, options.episodes)
        comparison(kept["both"])


if __name__ == "__main__":
    main()
