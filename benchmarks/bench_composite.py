"""Benchmark: compositing and rendering on real captures with poses.

Prints, for the office example (the TUM frames, 640x480 JPEGs, and the same frames scaled to
1920x1080) and for the fox (50 portrait photos, 1080x1920), each built with pycolmap poses and
the int8 TFLite YOLO model:

- composites per second of ``real2sim.composite.run`` (cutouts, supports and fitted planes,
  sizes, colour/blur/noise matching, blending, writing the dataset), the best of ``--repeat``;
- the share of views that show nothing the object can rest on (skipped);
- how often the same YOLO model finds each pasted object at its recorded box (IoU >= 0.5);
- ``real2sim render`` on the office: seconds per view (cold: composites made; warm: from the
  cache) and per GIF of T=30.

    python benchmarks/bench_composite.py [--shared ../shared] [--per-node 5] [--repeat 2]
                                         [--work DIR]

The three builds (poses and tags) take about 15 minutes on 2 CPUs, most of it COLMAP on the
fox; with ``--work DIR`` they are kept there, and a second run reuses them (builds resume).
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from real2sim.errors import InputError

MODEL = "models/yolov8n_int8.tflite"
FRAMES = "data/tum_fr3_office"
FOX = "data/fox/images"
OFFICE = Path(__file__).resolve().parents[1] / "examples" / "office_photos"
OBJECTS = {"mug": "cup", "bottle": "bottle"}


def built(photos: Path, model: str) -> dict[str, Any]:
    """``photos`` built with poses and tags; the documents composite.run takes."""
    from real2sim import build, documents

    workspace, _ = build.run(
        build.BuildConfig(photos=photos, poses=True, model=model, episodes=1, max_size=1920)
    )
    head = workspace.head()
    assert head is not None
    poses_path = workspace.output_in_chain(head, "poses")
    detections_path = workspace.output_in_chain(head, "detections")
    assert poses_path is not None and detections_path is not None
    poses = documents.read_document(poses_path)
    return {
        "workspace": workspace,
        "graph": documents.read_document(workspace.revision_path(head)),
        "detections": documents.read_document(detections_path),
        "poses": poses,
        "model_dir": workspace.root / "colmap" / poses["model"]["path"],
    }


def scaled_office(root: Path, size: tuple[int, int]) -> Path:
    """The office example with every photo scaled to ``size`` (JPEG, as a camera writes)."""
    import cv2

    target = root / f"office-{size[0]}"
    if target.exists():
        return target
    shutil.copytree(OFFICE, target)
    for photo in target.glob("*/*.jpg"):
        pixels = cv2.resize(cv2.imread(str(photo)), size, interpolation=cv2.INTER_CUBIC)
        cv2.imwrite(str(photo), pixels, [cv2.IMWRITE_JPEG_QUALITY, 95])
    return target


def fox_capture(shared: Path, root: Path) -> Path:
    """The fox photos in five nodes of ten."""
    photos = sorted((shared / FOX).glob("*.jpg"))
    if (root / "fox").exists():
        return root / "fox"
    for index, photo in enumerate(photos):
        folder = root / "fox" / f"part_{index // 10}"
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(photo, folder / photo.name)
    return root / "fox"


def composite_run(capture: dict[str, Any], output: Path, **options: Any) -> tuple[float, Any]:
    from real2sim import composite

    shutil.rmtree(output, ignore_errors=True)
    workspace = capture["workspace"]
    start = time.perf_counter()
    result = composite.run(
        composite.CompositeConfig(**options),
        capture["graph"],
        capture["detections"],
        workspace.images_dir,
        output,
        photos_dir=workspace.photos,
        poses=capture["poses"],
        model_dir=capture["model_dir"],
    )
    return time.perf_counter() - start, result


def detected(model: Any, result: Any, wanted: str) -> tuple[int, int]:
    """How many of the run's composites the model finds the object in, at its box."""
    from real2sim import composite

    hits = 0
    records = result.composites["composites"]
    for record in records:
        found = model.predict(str(result.output_dir / record["image"]), conf=0.25, verbose=False)
        boxes = found[0].boxes
        hits += any(
            found[0].names[int(c)] == wanted and composite.box_iou(b, record["box"]) >= 0.5
            for b, c in zip(boxes.xyxy.tolist(), boxes.cls.tolist(), strict=True)
        )
    return hits, len(records)


def unsupported_share(capture: dict[str, Any], name: str) -> tuple[int, int]:
    """How many of all the capture's views show no support for ``name``, of how many."""
    from real2sim import composite
    from real2sim.composite.planes import load_level_scene
    from real2sim.composite.views import collect_views

    scene = load_level_scene(capture["poses"], capture["model_dir"], capture["detections"])
    views = collect_views(capture["graph"]["graph"], capture["detections"], None, [])
    preferences = {composite.objects.class_name(c) for c in composite.supports_for(name)}
    without = total = 0
    for node_views in views.values():
        for view in node_views:
            total += 1
            detected_support = any(
                composite.objects.class_name(d["class"]) in preferences for d in view.detections
            )
            plane = scene is not None and composite.fit_view_plane(scene, view.path, view.sha256)
            without += not (detected_support or plane)
    return without, total


def bench_compositing(
    captures: dict[str, dict[str, Any]], tmp: Path, args: argparse.Namespace, model: Any,
    cutout: Path,
) -> None:  # fmt: skip
    print("\ncomposites per second, views without support, re-detected at IoU >= 0.5")
    print(
        f"{'capture':>16} {'object':>7} {'made':>5} {'per s':>6} {'no support':>11} {'found':>10}"
    )
    for label, capture in captures.items():
        for name, wanted in OBJECTS.items():
            options: dict[str, Any] = {"object": name, "per_node": args.per_node}
            if label.startswith("fox"):
                options["cutout"] = cutout  # the fox photos show no mug or bottle
            best, result = float("inf"), None
            for attempt in range(args.repeat):
                try:
                    elapsed, result = composite_run(
                        capture, tmp / f"{label}-{name}-{attempt}", **options
                    )
                except InputError as refused:  # nothing to rest on anywhere (the fox's wall)
                    print(f"{label:>16} {name:>7}: {str(refused)[:150]}")
                    break
                best = min(best, elapsed)
            without, total = unsupported_share(capture, name)
            if result is None:
                print(f"{'':>16} {'':>7} {0:>5} {'-':>6} {without:>4}/{total:<3} "
                      f"{without / total:4.0%}")  # fmt: skip
                continue
            made = len(result.composites["composites"])
            hits, count = detected(model, result, wanted) if label != "office 1920x1080" else (0, 0)
            rate = f"{hits}/{count} {hits / count:4.0%}" if count else "-"
            print(f"{label:>16} {name:>7} {made:>5} {made / best:>6.1f} "
                  f"{without:>4}/{total:<3} {without / total:4.0%} {rate:>10}")  # fmt: skip


def bench_render(capture: dict[str, Any], tmp: Path) -> None:
    from real2sim import domify, render

    workspace = capture["workspace"]
    # The bottle only: the office shows no mug (its one "cup" is a bin cut by the frame).
    habits = {name: {"rooms": [], "nodes": ["desk_front", "desk_corner", "desk_side"],
                     "places": [], "label": name} for name in ("bottle",)}  # fmt: skip
    config = domify.DomifyConfig(scenario="random", habits=habits, steps=30, episodes=1)
    from real2sim import build

    head = workspace.head()
    assert head is not None
    dom = build.domify_revision(workspace, head, config, output=tmp / "bench.dom.json").paths["dom"]
    shutil.rmtree(workspace.root / render.LAYERS_DIRNAME, ignore_errors=True)
    timings = {}
    for label in ("cold", "warm"):
        start = time.perf_counter()
        render.render(render.RenderConfig(output=tmp / f"{label}.png", node="desk_front", t=5),
                      dom, workspace)  # fmt: skip
        timings[label] = time.perf_counter() - start
    start = time.perf_counter()
    render.render(render.RenderConfig(output=tmp / "node.gif", node="desk_front", animate=True),
                  dom, workspace)  # fmt: skip
    gif = time.perf_counter() - start
    print("\nrender (office, desk_front, the bottle)")
    print(f"  one view: {timings['cold']:.2f} s cold (composites made), "
          f"{timings['warm']:.2f} s warm (from the cache)")  # fmt: skip
    print(f"  GIF of T=30 (warm): {gif:.2f} s, {(tmp / 'node.gif').stat().st_size // 1024} KiB")


def bottle_cutout(capture: dict[str, Any], folder: Path) -> Path:
    """The office capture's best bottle as an RGBA PNG (the cutout pasted into the fox)."""
    import cv2

    from real2sim import composite
    from real2sim.composite.cutouts import find_cutouts
    from real2sim.composite.views import collect_views

    workspace = capture["workspace"]
    views = collect_views(capture["graph"]["graph"], capture["detections"], None, [])
    config = composite.CompositeConfig(object="bottle")
    cutouts = find_cutouts(config, "bottle", ("bottle",), views, workspace.images_dir,
                           workspace.photos, None, [])  # fmt: skip
    path = folder / "bottle.png"
    cv2.imwrite(str(path), cutouts[0].pixels)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--shared", type=Path, default=Path(__file__).resolve().parents[2] / "shared"
    )
    parser.add_argument("--per-node", type=int, default=5, help="composites per node")
    parser.add_argument("--repeat", type=int, default=2, help="runs per speed; the best is shown")
    parser.add_argument("--work", type=Path, default=None, help="keep the builds here")
    args = parser.parse_args()
    shared = args.shared.resolve()
    model_path = str(shared / MODEL)
    from ultralytics import YOLO

    logging.getLogger("ultralytics").setLevel(logging.WARNING)
    model = YOLO(model_path, task="detect")
    print(f"{os.cpu_count()} CPUs; {args.per_node} composites per node; best of {args.repeat}")
    with tempfile.TemporaryDirectory(prefix="bench-composite-") as folder:
        tmp = Path(folder)
        work = args.work.resolve() if args.work is not None else tmp
        if not (work / "office").exists():
            shutil.copytree(OFFICE, work / "office")
        captures = {
            "office 640x480": built(work / "office", model_path),
            "office 1920x1080": built(scaled_office(work, (1920, 1080)), model_path),
            "fox 1080x1920": built(fox_capture(shared, work), model_path),
        }
        cutout = bottle_cutout(captures["office 640x480"], tmp)
        bench_compositing(captures, tmp, args, model, cutout)
        bench_render(captures["office 640x480"], tmp)


if __name__ == "__main__":
    main()
