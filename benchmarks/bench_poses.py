"""Benchmark: the pose stage (pycolmap) on real photos, against the same pycolmap calls made
directly, and sequential matching from 50 to 200 photos.

1. The 50 fox photos of ../shared/data/fox, ingested at 960 px long side (540x960) into one
   node, go through ``real2sim.poses.run`` and through the bare pycolmap calls it makes
   (extract_features, match_exhaustive / match_sequential, incremental_mapping, write the
   largest model), each in a fresh process so that its peak memory (ru_maxrss) is its own.
   Both send COLMAP's log to a file. real2sim's overhead (staging links, chunked extraction
   for the progress bar, reading the model back, covisibility, the graph and the documents)
   should stay under 10%.
2. Sequential matching on 200 photos: the 50 fox photos, then the same mirrored left-right,
   flipped upside down and turned half a turn (4 x 50 distinct images, in that order), at
   480 px, as captures of the first 50, 100 and 200. The time per photo of each phase should
   stay flat for feature extraction and matching (linear cost); mapping is reported too.
3. The mappers: incremental, global and hierarchical on the 50 fox photos at 800 px (exhaustive,
   ten nodes of five photos) and on the 200 photos of part 2 (sequential, twenty nodes of ten),
   one after the other in one work folder, so that the features and matches of the first run
   are shared and each mapper's own cost is its mapping step. Per mapper: the mapping step
   (wall / CPU), the whole run (shared features and matches + mapping + graph), the registered
   share, and the camera-centre RMSE and worst node-centre error after a similarity (Umeyama)
   alignment to the known fox poses, as a share of the scene extent. The mirrored and flipped
   copies of part 2 are compared with the mirrored known poses (x negated).

Run: python benchmarks/bench_poses.py [--shared ../shared] [--repeats 2] [--skip-scaling]
     [--skip-mappers]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
DEFAULT_SHARED = Path(os.environ.get("REAL2SIM_SHARED", REPO.parent / "shared"))


# --------------------------------------------------------------------------- preparation


def ingest_capture(photos: Path, workspace: Path, max_size: int) -> None:
    """Ingest ``photos`` for real; write capture.json and graph.json into ``workspace``."""
    from real2sim import documents, ingest

    result = ingest.run(
        ingest.IngestConfig(photos=photos, working_dir=workspace / "images", max_size=max_size)
    )
    capture = result.document
    graph = documents.new_document("scene-graph", params={}, graph=ingest.scene_graph_data(capture))
    (workspace / "capture.json").write_text(json.dumps(capture))
    (workspace / "graph.json").write_text(json.dumps(graph))


def fox_photos(shared: Path, target: Path) -> int:
    names = sorted((shared / "data" / "fox" / "images").glob("*.jpg"))
    if len(names) != 50:
        sys.exit(f"expected the 50 fox photos in {shared / 'data' / 'fox' / 'images'}")
    (target / "fox").mkdir(parents=True)
    for path in names:
        shutil.copy2(path, target / "fox" / path.name)
    return len(names)


def flipped_sequence(shared: Path, target: Path, count: int) -> None:
    """``count`` distinct frames: the fox photos, mirrored, flipped, turned; in that order."""
    from PIL import Image

    names = sorted((shared / "data" / "fox" / "images").glob("*.jpg"))
    variants = (
        ("a", None),
        ("b", Image.Transpose.FLIP_LEFT_RIGHT),
        ("c", Image.Transpose.FLIP_TOP_BOTTOM),
        ("d", Image.Transpose.ROTATE_180),
    )
    (target / "walk").mkdir(parents=True)
    index = 0
    for label, transpose in variants:
        for path in names:
            if index == count:
                return
            with Image.open(path) as image:
                image.thumbnail((480, 480))  # the working size of this part; ingest keeps it
                frame = image if transpose is None else image.transpose(transpose)
                frame.save(target / "walk" / f"{index:04d}-{label}-{path.stem}.jpg", quality=95)
            index += 1


# --------------------------------------------------------------------------- children


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def child_real2sim(workspace: Path, matcher: str, size: int, threads: int) -> dict[str, Any]:
    from real2sim import poses

    capture = json.loads((workspace / "capture.json").read_text())
    graph = json.loads((workspace / "graph.json").read_text())
    config = poses.PosesConfig(matcher=matcher, max_image_size=size, threads=threads)  # type: ignore[arg-type]
    started, cpu = time.perf_counter(), time.process_time()
    result = poses.run(
        config, capture, graph, workspace / "images", workspace / f"poses-{matcher}", force=True
    )
    seconds = time.perf_counter() - started
    return {
        "seconds": seconds,
        "cpu": time.process_time() - cpu,
        "peak_mb": _peak_rss_mb(),
        "registered": result.poses["totals"]["registered"],
        "total": result.poses["totals"]["total"],
        "points": result.poses["model"]["points"],
        "timings": result.timings,
    }


def child_direct(workspace: Path, matcher: str, size: int, threads: int) -> dict[str, Any]:
    """The pycolmap calls real2sim makes, made directly on the same files in the same order."""
    import pycolmap

    from real2sim import poses

    capture = json.loads((workspace / "capture.json").read_text())
    work = workspace / f"direct-{matcher}"
    shutil.rmtree(work, ignore_errors=True)
    (work / "images").mkdir(parents=True)
    started, cpu = time.perf_counter(), time.process_time()
    names = []
    for index, record in enumerate(capture["images"], start=1):
        name = f"{index:05d}.jpg"
        source = (workspace / "images" / record["working_copy"]).resolve()
        (work / "images" / name).symlink_to(source)
        names.append(name)
    glog = pycolmap.logging
    glog.alsologtostderr = False
    glog.stderrthreshold = 3
    for level in (glog.WARNING, glog.ERROR, glog.FATAL):
        glog.set_log_destination(level, "")
    glog.set_log_destination(glog.INFO, str(work / "colmap.log."))
    pycolmap.set_random_seed(0)
    database = work / "database.db"
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.max_image_size = size
    extraction.num_threads = threads
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = "SIMPLE_RADIAL"
    pycolmap.extract_features(
        database,
        work / "images",
        image_names=names,
        camera_mode=pycolmap.CameraMode.SINGLE,
        reader_options=reader,
        extraction_options=extraction,
    )
    features, features_cpu = time.perf_counter(), time.process_time()
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = threads
    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = 0
    if matcher == "sequential":
        pairing = pycolmap.SequentialPairingOptions()
        pairing.overlap = 10
        pairing.quadratic_overlap = True
        pycolmap.match_sequential(
            database,
            matching_options=matching,
            pairing_options=pairing,
            verification_options=verification,
        )
    else:
        pycolmap.match_exhaustive(
            database, matching_options=matching, verification_options=verification
        )
    matched, matched_cpu = time.perf_counter(), time.process_time()
    options = pycolmap.IncrementalPipelineOptions()
    options.num_threads = threads
    options.random_seed = 0
    options.min_model_size = poses.min_model_size(len(names))
    (work / "sparse").mkdir()
    models = pycolmap.incremental_mapping(database, work / "images", work / "sparse", options)
    best = max(models.values(), key=lambda model: model.num_reg_images())
    (work / "model").mkdir()
    best.write(work / "model")
    glog.set_log_destination(glog.INFO, "")
    done, done_cpu = time.perf_counter(), time.process_time()
    return {
        "seconds": done - started,
        "cpu": done_cpu - cpu,
        "peak_mb": _peak_rss_mb(),
        "registered": best.num_reg_images(),
        "total": len(names),
        "points": best.num_points3D(),
        "timings": {
            "features": features - started,
            "matching": matched - features,
            "mapping": done - matched,
            "features_cpu": features_cpu - cpu,
            "matching_cpu": matched_cpu - features_cpu,
            "mapping_cpu": done_cpu - matched_cpu,
        },
    }


def child_mapper(
    workspace: Path,
    matcher: str,
    size: int,
    threads: int,
    mapper: str,
    shared: Path,
    camera_mode: str = "per-folder",
) -> dict[str, Any]:
    """poses.run with ``mapper`` in the work folder the other mappers of ``camera_mode`` use
    (features and matches of the first run reused), and its errors against the known poses."""
    from real2sim import poses

    capture = json.loads((workspace / "capture.json").read_text())
    graph = json.loads((workspace / "graph.json").read_text())
    config = poses.PosesConfig(
        matcher=matcher,  # type: ignore[arg-type]
        mapper=mapper,  # type: ignore[arg-type]
        camera_mode=camera_mode,  # type: ignore[arg-type]
        max_image_size=size,
        threads=threads,
    )
    work = workspace / ("poses-mappers" if camera_mode == "per-folder" else f"poses-{camera_mode}")
    started = time.perf_counter()
    result = poses.run(config, capture, graph, workspace / "images", work)
    return {
        "seconds": time.perf_counter() - started,
        "registered": result.poses["totals"]["registered"],
        "in_any_model": sum(entry["images"] for entry in result.poses["models"]),
        "total": result.poses["totals"]["total"],
        "timings": result.timings,
        **pose_errors(result, shared),
    }


def pose_errors(result: Any, shared: Path) -> dict[str, float]:
    """Camera-centre RMSE and worst node-centre error after aligning the registered camera
    centres to the known ones (Umeyama), as fractions of the known centres' extent."""
    import numpy as np

    frames = json.loads((shared / "data" / "fox" / "transforms.json").read_text())["frames"]
    known = {Path(f["file_path"]).stem: np.asarray(f["transform_matrix"])[:3, 3] for f in frames}
    registered = [entry for entry in result.poses["images"] if entry["registered"]]
    truth = {entry["path"]: known_centre(known, entry["path"]) for entry in registered}
    recovered = np.array([entry["centre"] for entry in registered])
    target = np.array([truth[entry["path"]] for entry in registered])
    scale, rotation, translation = umeyama(recovered, target)
    aligned = scale * recovered @ rotation.T + translation
    extent = max(math.dist(a, b) for a in target for b in target)
    rmse = float(np.sqrt(((aligned - target) ** 2).sum(axis=1).mean()))
    node_errors = []
    for node in result.graph_data["nodes"]:
        members = [truth[e["path"]] for e in registered if e["node"] == node["id"]]
        if "position" in node and members:
            placed = scale * rotation @ np.asarray(node["position"]) + translation
            node_errors.append(float(np.linalg.norm(placed - np.mean(members, axis=0))))
    return {"centre_rmse": rmse / extent, "node_error": max(node_errors) / extent}


def known_centre(known: dict[str, Any], path: str) -> Any:
    """The known centre of a photo of part 1 ("fox/0001.jpg") or part 2 ("walk/0050-b-0001.jpg":
    the b and c copies are mirror images, whose scene is the mirrored one)."""
    parts = Path(path).stem.split("-")
    centre = known[parts[-1]].copy()
    if len(parts) == 3 and parts[1] in ("b", "c"):
        centre[0] = -centre[0]
    return centre


def umeyama(source: Any, target: Any) -> tuple[float, Any, Any]:
    """The similarity (s, R, t) minimising |target - (s R source + t)|^2 (Umeyama 1991)."""
    import numpy as np

    mean_source, mean_target = source.mean(axis=0), target.mean(axis=0)
    centred_source, centred_target = source - mean_source, target - mean_target
    u, singular, vt = np.linalg.svd(centred_target.T @ centred_source / len(source))
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1.0
    rotation = u @ sign @ vt
    scale = float(np.trace(np.diag(singular) @ sign) / ((centred_source**2).sum() / len(source)))
    return scale, rotation, mean_target - scale * rotation @ mean_source


def run_child(
    script: Path,
    variant: str,
    workspace: Path,
    matcher: str,
    size: int,
    threads: int,
    *extra: str,
):
    completed = subprocess.run(
        [
            sys.executable,
            str(script),
            "--child",
            variant,
            "--workspace",
            str(workspace),
            "--matcher",
            matcher,
            "--size",
            str(size),
            "--threads",
            str(threads),
            *extra,
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    if completed.returncode != 0:
        sys.exit(f"{variant} {matcher} failed ({completed.returncode}):\n{completed.stderr}")
    if completed.stderr.strip():
        print(f"  ! {variant} wrote to stderr: {completed.stderr.strip()[:200]}")
    return json.loads(completed.stdout.strip().splitlines()[-1])


# --------------------------------------------------------------------------- main


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.1f} (1 min), {five:.1f} (5 min) on {os.cpu_count()} CPUs"


def compare(args: argparse.Namespace, root: Path) -> None:
    photos, workspace = root / "fox-photos", root / "fox-workspace"
    count = fox_photos(args.shared, photos)
    ingest_capture(photos, workspace, args.size)
    print(
        f"part 1: {count} fox photos at {args.size} px long side, threads {args.threads}, "
        f"{args.repeats} repeat(s) in alternating order, best kept; {_load()}"
    )
    print(
        f"  {'matcher':<11} {'variant':<9} {'wall s':>7} {'cpu s':>7} {'features':>14} "
        f"{'matching':>14} {'mapping':>14} {'peak MB':>8} {'registered':>10} {'points':>7}"
    )
    print(f"  {'':<37}{'(wall / cpu s per phase)':^44}")
    for matcher in ("exhaustive", "sequential"):
        best: dict[str, dict[str, Any]] = {}
        for repeat in range(args.repeats):
            order = ("direct", "real2sim") if repeat % 2 == 0 else ("real2sim", "direct")
            for variant in order:
                figures = run_child(
                    Path(__file__), variant, workspace, matcher, args.size, args.threads
                )
                for measure in ("seconds", "cpu", "peak_mb"):
                    kept = best.setdefault(variant, {}).get(measure)
                    best[variant][measure] = min(kept or figures[measure], figures[measure])
                t = figures["timings"]
                phases = "".join(
                    f" {t[name]:6.1f} /{t[name + '_cpu']:6.1f}"
                    for name in ("features", "matching", "mapping")
                )
                print(
                    f"  {matcher:<11} {variant:<9} {figures['seconds']:7.1f} {figures['cpu']:7.1f}"
                    f"{phases} {figures['peak_mb']:8.0f} "
                    f"{figures['registered']:>5}/{figures['total']:<4} {figures['points']:>7}"
                )
        wall = best["real2sim"]["seconds"] / best["direct"]["seconds"] - 1
        cpu = best["real2sim"]["cpu"] / best["direct"]["cpu"] - 1
        memory = best["real2sim"]["peak_mb"] / best["direct"]["peak_mb"] - 1
        verdict = "ok" if cpu <= 0.10 else "ABOVE THE 10% TARGET"
        print(
            f"  {matcher:<11} real2sim overhead: cpu {100 * cpu:+.1f}% ({verdict}), "
            f"wall {100 * wall:+.1f}%, peak memory {100 * memory:+.1f}% "
            f"({best['real2sim']['peak_mb'] - best['direct']['peak_mb']:+.0f} MB)"
        )
    print(f"  after part 1: {_load()}")


def scaling(args: argparse.Namespace, root: Path) -> None:
    print(
        "part 2: sequential matching (overlap 10, quadratic), fox photos + mirrored/flipped/"
        f"turned copies at 480 px, threads {args.threads}; {_load()}"
    )
    print(
        f"  {'photos':>6} {'wall s':>7} {'pairs':>6}  {'per photo (wall / cpu s)':^50} "
        f"{'matching cpu':>12} {'registered':>10}"
    )
    print(f"  {'':>22} {'features':>16} {'matching':>16} {'mapping':>16} {'ms per pair':>12}")
    per_photo = {}
    for count in (50, 100, 200):
        photos, workspace = root / f"walk-{count}", root / f"walk-{count}-workspace"
        flipped_sequence(args.shared, photos, count)
        ingest_capture(photos, workspace, 480)
        figures = run_child(Path(__file__), "real2sim", workspace, "sequential", 480, args.threads)
        t = figures["timings"]
        per_photo[count] = t["matching_cpu"] / count
        phases = "".join(
            f" {t[name] / count:7.3f} /{t[name + '_cpu'] / count:7.3f}"
            for name in ("features", "matching", "mapping")
        )
        pairs = sequential_pairs(count, 10)
        print(
            f"  {count:>6} {figures['seconds']:7.1f} {pairs:>6} {phases} "
            f"{1000 * t['matching_cpu'] / pairs:12.1f} {figures['registered']:>6}/{count}"
        )
        shutil.rmtree(photos)
    growth = per_photo[200] / per_photo[50]
    verdict = "linear" if growth < 1.5 else "GROWING FASTER THAN LINEAR"
    print(
        f"  matching CPU time per photo, 200 vs 50 photos: x{growth:.2f} ({verdict}; a "
        f"quadratic cost would give x4). Pairs per photo: {sequential_pairs(50, 10) / 50:.1f} "
        f"at 50, {sequential_pairs(200, 10) / 200:.1f} at 200 (the quadratic overlap adds i+2^k "
        "up to 2^9), never more than 20."
    )
    print(f"  after part 2: {_load()}")


def in_nodes(photos: Path, per_node: int) -> Path:
    """The photos of ``photos``'s one folder moved into node folders of ``per_node`` each."""
    target = photos.with_name(photos.name + "-nodes")
    folder = next(path for path in photos.iterdir() if path.is_dir())
    for index, path in enumerate(sorted(folder.glob("*.jpg"))):
        node = target / f"n{1 + index // per_node:02d}"
        node.mkdir(parents=True, exist_ok=True)
        shutil.move(path, node / path.name)
    return target


def mappers(args: argparse.Namespace, root: Path) -> None:
    print(
        "part 3: the mappers, features and matches shared (made by the incremental run), "
        f"threads {args.threads}; {_load()}"
    )
    fox = root / "mappers-fox"
    fox_photos(args.shared, fox)
    walk = root / "mappers-walk"
    flipped_sequence(args.shared, walk, 200)
    sets = (
        ("fox 50, 800 px", in_nodes(fox, 5), "exhaustive", 800),
        ("walk 200, 480 px", in_nodes(walk, 10), "sequential", 480),
    )
    print(
        f"  {'set':<17} {'mapper':<12} {'mapping wall / cpu s':>20} {'run wall s':>10} "
        f"{'registered':>10} {'in any model':>12} {'centre RMSE':>11} {'worst node':>10}"
    )
    chosen = args.mappers.split(",")
    for label, photos, matcher, size in sets:
        workspace = root / f"{photos.name}-workspace"
        ingest_capture(photos, workspace, size)
        # auto (the default): a camera per node, one for all photos with global; per-folder: a
        # camera per node; single: one camera for all the photos
        # (each mode extracts its own features: the cameras are made with them).
        for camera_mode in args.camera_modes.split(","):
            shared_seconds = 0.0
            mapping: dict[str, float] = {}
            for mapper in chosen:
                figures = run_child(
                    Path(__file__), "mapper", workspace, matcher, size, args.threads,
                    "--mapper", mapper, "--camera-mode", camera_mode,
                )  # fmt: skip
                t = figures["timings"]
                name = f"{mapper}, {camera_mode}"
                if "features" in t:
                    shared_seconds = t["features"] + t["matching"]
                    print(
                        f"  {label:<17} {camera_mode}: features + matching (shared): "
                        f"{shared_seconds:.1f} s wall, "
                        f"{t['features_cpu'] + t['matching_cpu']:.1f} s cpu"
                    )
                mapping[mapper] = t["mapping_cpu"]
                run_seconds = shared_seconds + t["mapping"] + t["graph"]
                print(
                    f"  {label:<17} {name:<24} {t['mapping']:9.1f} / {t['mapping_cpu']:6.1f} "
                    f"{run_seconds:10.1f} {figures['registered']:>5}/{figures['total']:<4} "
                    f"{figures['in_any_model']:>7}/{figures['total']:<4} "
                    f"{100 * figures['centre_rmse']:10.2f}% {100 * figures['node_error']:9.2f}%"
                )
            ratios = ", ".join(
                f"incremental / {mapper}: x{mapping['incremental'] / mapping[mapper]:.2f}"
                for mapper in chosen
                if mapper != "incremental" and "incremental" in mapping
            )
            print(f"  {label:<17} {camera_mode}: mapping cpu, {ratios} (above 1: faster)")
    print(f"  after part 3: {_load()}")


def sequential_pairs(count: int, overlap: int) -> int:
    """The pairs COLMAP's sequential matcher forms (with quadratic overlap), as in pairing.cc."""
    pairs = set()
    for first in range(count):
        for step in range(overlap):
            if first + step + 1 >= count:
                break
            pairs.add((first, first + step + 1))
            if first + (1 << step) < count:
                pairs.add((first, first + (1 << step)))
    return len(pairs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=DEFAULT_SHARED, help="the shared/ folder")
    parser.add_argument("--size", type=int, default=960, help="long side of part 1, pixels")
    parser.add_argument("--threads", type=int, default=-1, help="pycolmap threads (-1: all)")
    parser.add_argument("--repeats", type=int, default=1, help="runs of each variant in part 1")
    parser.add_argument("--skip-scaling", action="store_true", help="no part 2")
    parser.add_argument("--skip-compare", action="store_true", help="no part 1")
    parser.add_argument("--skip-mappers", action="store_true", help="no part 3")
    parser.add_argument("--child", choices=("direct", "real2sim", "mapper"), help=argparse.SUPPRESS)
    parser.add_argument("--mapper", default="incremental", help=argparse.SUPPRESS)
    parser.add_argument("--camera-mode", default="per-folder", help=argparse.SUPPRESS)
    parser.add_argument(
        "--mappers", default="incremental,global,hierarchical", help="part 3's mappers"
    )
    parser.add_argument("--camera-modes", default="per-folder,single", help="part 3's camera modes")
    parser.add_argument("--workspace", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--matcher", default="exhaustive", help=argparse.SUPPRESS)
    args = parser.parse_args()

    if args.child == "mapper":
        figures = child_mapper(
            args.workspace,
            args.matcher,
            args.size,
            args.threads,
            args.mapper,
            args.shared,
            args.camera_mode,
        )
        print(json.dumps(figures))
        return
    if args.child:
        run = child_direct if args.child == "direct" else child_real2sim
        print(json.dumps(run(args.workspace, args.matcher, args.size, args.threads)))
        return
    if not (args.shared / "data" / "fox").is_dir():
        sys.exit(f"needs {args.shared / 'data' / 'fox'}; pass --shared PATH/TO/shared")
    with tempfile.TemporaryDirectory(prefix="bench_poses_") as temp:
        if not args.skip_compare:
            compare(args, Path(temp))
        if not args.skip_scaling:
            scaling(args, Path(temp))
        if not args.skip_mappers:
            mappers(args, Path(temp))


if __name__ == "__main__":
    main()
