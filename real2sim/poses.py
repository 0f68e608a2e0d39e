"""Pose recovery: a capture's photos -> camera poses (pycolmap), node positions, covisibility edges.

:func:`run` reconstructs the working copies of a capture with pycolmap (SIFT features, exhaustive
or sequential matching, incremental mapping), keeps the largest model, and turns it into a new
scene graph: each node placed at the mean of its registered camera centres, nodes linked where
their photos see enough of the same 3D points, the graph made connected by the shortest bridging
links. It reports, per node, how many photos were registered, and says what to try when few were.

Conventions (written into every document this module makes, see docs/poses.md):

- COLMAP's ``cam_from_world`` (R, t) maps model coordinates into the camera:
  ``x_cam = R @ x_model + t``; the camera centre is ``C = -R^T t``.
- Camera axes are OpenCV's (x right, y down, z forward); ``camera_to_world`` is the 4x4 inverse
  of ``cam_from_world``, expressed in the *position frame*.
- The position frame is the model frame rotated so that the estimated up direction is +z, then
  scaled to metres when the capture gives a known distance: ``p = scale * R_up @ x_model``.
  Graph ``position`` values, ``camera_to_world`` and the exports are all in that frame.
- Distances are in ``distance_unit``: ``"m"`` with a known distance, else ``"colmap"``.

COLMAP's own log goes to ``colmap.log`` in the work folder, never to the terminal. pycolmap is
imported inside the functions that need it, so importing this module stays cheap.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import os
import re
import shutil
import statistics
import uuid
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, Literal, cast, get_args

from real2sim import documents
from real2sim.errors import InputError, PoseError, Real2SimError

if TYPE_CHECKING:
    import networkx as nx
    import numpy as np

Matcher = Literal["exhaustive", "sequential"]
MATCHERS: tuple[str, ...] = get_args(Matcher)
CameraMode = Literal["per-folder", "per-camera-model", "single"]
CAMERA_MODES: tuple[str, ...] = get_args(CameraMode)

Progress = Callable[[int, int], None]
Phase = Callable[[str], None]

# A node with fewer of its photos registered than these fractions gets a warning, then a loud one.
WARN_REGISTERED = 0.8
LOUD_REGISTERED = 0.4

NEARBY_FACTOR = 3.0
"""Without ``max_edge_distance``, covisibility edges are at most this many times the median
distance from a node to its nearest placed neighbour."""

CAMERA_MODEL = "SIMPLE_RADIAL"
"""The COLMAP camera model every camera starts from (f, cx, cy, k): what COLMAP uses by default
for photos, and what nerfstudio reads as OPENCV with k1 only."""

# The 35 mm film frame's diagonal: "35 mm equivalent" focal lengths are defined on it (CIPA).
_FILM_DIAGONAL_MM = math.hypot(36.0, 24.0)

# The files a run keeps in its work folder.
DATABASE_NAME = "database.db"
SPARSE_DIRNAME = "sparse"
MODEL_DIRNAME = "model"
STAGING_DIRNAME = "images"
LOG_NAME = "colmap.log"
STATE_NAME = "reconstruction.json"
STATE_FORMAT = "real2sim/poses-state"

# Feature extraction runs in chunks so that a progress bar moves; a chunk is never smaller than
# this, because each call to pycolmap has a start-up and a drain cost.
_MIN_EXTRACTION_CHUNK = 16
_EXTRACTION_CHUNKS = 10

_DECIMALS = 9  # matrices and positions in documents: far below any pose's accuracy

LIKELY_CAUSES = (
    "Likely causes: too little overlap between photos, too little texture (blank walls, glass, "
    "mirrors), blur, or exposure changes."
)
WHAT_TO_TRY = (
    "Try --matcher exhaustive, take more photos with smaller steps between them, or change "
    "--max-image-size (smaller can help blurry or noisy photos, larger helps fine texture)."
)


@dataclass(frozen=True)
class PosesConfig:
    """What ``real2sim poses`` was asked to do."""

    matcher: Matcher = "exhaustive"
    """Which photo pairs are matched: every pair (small captures), or each photo with the next
    ``sequential_overlap`` ones in capture order (walk-throughs, videos; cost linear in photos)."""
    max_image_size: int = 1600
    """Long side, in pixels, at which SIFT features are extracted (larger working copies are
    downscaled for extraction only; camera intrinsics stay in working-copy pixels)."""
    threads: int = -1
    """CPU threads pycolmap may use; -1 uses every core."""
    min_shared_points: int = 15
    """Two nodes are linked when their photos see at least this many of the same 3D points."""
    max_edge_distance: float | None = None
    """Longest covisibility edge, in the graph's distance unit; None: 3 times the median distance
    from a node to its nearest placed neighbour (``NEARBY_FACTOR``)."""
    sequential_overlap: int = 10
    """With the sequential matcher: each photo is matched with this many following photos (and
    with those 2, 4, 8, ... further on, COLMAP's quadratic overlap)."""
    camera_mode: CameraMode = "per-folder"
    """Which photos share one set of intrinsics: those of one folder (one node), those of one
    EXIF camera model and focal length, or all photos of the same size."""
    seed: int = 0
    """Seed of COLMAP's random sampling (RANSAC, the mapper)."""


@dataclass(frozen=True)
class PosesResult:
    """A pose-recovery run: the new scene graph, the poses, and where the model is."""

    graph_data: dict[str, Any]
    """Node-link data (``edges="edges"``) for a new scene-graph revision: node positions,
    covisibility/bridge edges with distances and evidence, flags, distance_unit, up axis."""
    poses: dict[str, Any]
    """The body of a ``real2sim/poses`` document (see :func:`poses_document`): conventions,
    position frame, cameras, every photo's pose, per-node registration, models found."""
    warnings: tuple[str, ...]
    """Per-node registration warnings, models left out, scale problems, unconnected nodes."""
    model_dir: Path
    """The kept COLMAP model (cameras.bin, images.bin, points3D.bin), in the model frame."""
    log_file: Path
    """COLMAP's log of the run that made the model."""
    reused: bool
    """The model of an earlier run with the same photos and parameters was used (no COLMAP)."""
    timings: dict[str, float]
    """Wall seconds per phase of this run ("features", "matching", "mapping", "graph"; only
    "graph" when the model was reused) and process CPU seconds of every thread ("<phase>_cpu").
    Not part of any document: they vary."""


@dataclass(frozen=True)
class _Photo:
    path: str
    """The photo's path in the capture."""
    node: str
    record: Mapping[str, Any]
    """Its capture record (sha256, sizes, exif, working_copy)."""
    colmap_name: str
    """Its name in the COLMAP database and model (a link in the staging folder)."""
    group: str
    """The camera group it belongs to (photos of a group share intrinsics)."""


@dataclass(frozen=True)
class _CameraGroup:
    label: str
    width: int
    height: int
    focal_prior: dict[str, Any] | None
    """{"focal_px", "focal_length_35mm", "source"} from EXIF, or None (COLMAP's default)."""


# --------------------------------------------------------------------------- conventions


def camera_centre(rotation: Any, translation: Any) -> np.ndarray:
    """The centre of a camera whose ``cam_from_world`` is (R, t): ``C = -R^T t``."""
    import numpy as np

    rotation = np.asarray(rotation, dtype=float)
    return cast("np.ndarray", -rotation.T @ np.asarray(translation, dtype=float))


def camera_to_world(rotation: Any, translation: Any) -> np.ndarray:
    """The 4x4 camera-to-world matrix (the inverse of ``cam_from_world`` (R, t)), same axes."""
    import numpy as np

    rotation = np.asarray(rotation, dtype=float)
    matrix = np.eye(4)
    matrix[:3, :3] = rotation.T
    matrix[:3, 3] = camera_centre(rotation, translation)
    return matrix


def opencv_to_opengl(camera_to_world_matrix: Any) -> np.ndarray:
    """A camera-to-world matrix with OpenCV camera axes (x right, y down, z forward) turned into
    OpenGL's (x right, y up, z backward), as nerfstudio and instant-ngp read them."""
    import numpy as np

    return cast("np.ndarray", np.asarray(camera_to_world_matrix, float) @ np.diag([1, -1, -1, 1]))


def rotation_between(source: Any, target: Any) -> np.ndarray:
    """The smallest rotation that turns direction ``source`` into direction ``target``."""
    import numpy as np

    a = np.asarray(source, float) / np.linalg.norm(source)
    b = np.asarray(target, float) / np.linalg.norm(target)
    axis = np.cross(a, b)
    sine, cosine = float(np.linalg.norm(axis)), float(a @ b)
    if sine < 1e-12:
        if cosine > 0:
            return np.eye(3)
        # Opposite directions: half a turn about any axis perpendicular to them.
        helper = np.eye(3)[int(np.argmin(np.abs(a)))]
        axis = np.cross(a, helper)
        axis /= np.linalg.norm(axis)
        return cast("np.ndarray", 2.0 * np.outer(axis, axis) - np.eye(3))
    axis /= sine
    skew = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    angle = math.atan2(sine, cosine)
    return cast(
        "np.ndarray", np.eye(3) + math.sin(angle) * skew + (1 - math.cos(angle)) * skew @ skew
    )


def estimate_up(rotations: Sequence[Any], centres: Sequence[Any]) -> tuple[np.ndarray, str]:
    """The up direction of the model frame, and how it was found.

    People hold cameras roughly upright, so the mean of the cameras' up vectors (``-y`` of each
    camera, ``-R^T e_y`` in the model) is a good estimate when the cameras agree ("camera up").
    When they do not (the mean is shorter than 0.5), the normal of the plane that best fits the
    camera centres is used, turned to agree with the cameras ("centre plane"); failing that,
    the model's -y axis, which is the first camera's up ("model -y").
    """
    import numpy as np

    ups = np.array([-np.asarray(r, float)[1, :] for r in rotations]).reshape(-1, 3)
    mean_up = ups.mean(axis=0) if len(ups) else np.zeros(3)
    if float(np.linalg.norm(mean_up)) >= 0.5:
        return mean_up / np.linalg.norm(mean_up), "camera up"
    points = np.asarray(centres, float).reshape(-1, 3)
    if len(points) >= 3:
        _, singular, vt = np.linalg.svd(points - points.mean(axis=0))
        if singular[1] > 1e-9 and singular[2] < 0.5 * singular[1]:
            normal = vt[2]
            if float(normal @ mean_up) < 0:
                normal = -normal
            return normal / np.linalg.norm(normal), "centre plane"
    return np.array([0.0, -1.0, 0.0]), "model -y"


def _rounded(values: Any, decimals: int = _DECIMALS) -> Any:
    """Nested lists of Python floats, rounded, without negative zeros (tidy, stable JSON)."""
    if isinstance(values, (list, tuple)) or hasattr(values, "tolist"):
        items = values.tolist() if hasattr(values, "tolist") else values
        if not isinstance(items, list):
            return _rounded(items, decimals)
        return [_rounded(item, decimals) for item in items]
    return round(float(values), decimals) + 0.0


# --------------------------------------------------------------------------- the photos


def _check_config(config: PosesConfig) -> None:
    if config.matcher not in MATCHERS:
        raise InputError(
            f"--matcher: {config.matcher!r} is not a matcher; use one of {', '.join(MATCHERS)}."
        )
    if config.camera_mode not in CAMERA_MODES:
        raise InputError(
            f"camera mode {config.camera_mode!r} is not one of {', '.join(CAMERA_MODES)}."
        )
    if config.max_image_size < 16:
        raise InputError(
            f"--max-image-size must be at least 16 pixels, got {config.max_image_size}."
        )
    if config.threads == 0 or config.threads < -1:
        raise InputError(f"--threads must be -1 (all cores) or at least 1, got {config.threads}.")
    if config.min_shared_points < 1:
        raise InputError(f"--min-shared-points must be at least 1, got {config.min_shared_points}.")
    if config.max_edge_distance is not None and not config.max_edge_distance > 0:
        raise InputError(
            f"max_edge_distance must be positive (or None), got {config.max_edge_distance}."
        )
    if config.sequential_overlap < 1:
        raise InputError(f"sequential_overlap must be at least 1, got {config.sequential_overlap}.")


def _image_entry_path(entry: Any) -> str:
    return str(entry["path"]) if isinstance(entry, Mapping) else str(entry)


def _safe_name(path: str, limit: int = 60) -> str:
    stem = re.sub(r"[^A-Za-z0-9._-]+", "-", Path(path).with_suffix("").as_posix().replace("/", "_"))
    return stem.strip("-.")[:limit] or "photo"


def _group_label(record: Mapping[str, Any], mode: str) -> str:
    size = f"{record['working_width']}x{record['working_height']}"
    if mode == "single":
        return f"all {size}"
    if mode == "per-folder":
        folder = Path(record["path"]).parent.as_posix()
        return f"{folder if folder != '.' else '(top)'} {size}"
    exif = record.get("exif") or {}
    name = " ".join(str(exif[key]) for key in ("make", "model") if exif.get(key)) or "unknown"
    # The focal length tells zoom settings (and a phone's several cameras) apart.
    focal = exif.get("focal_length_35mm") or exif.get("focal_length_mm")
    lens = f" {float(focal):g} mm" if focal else ""
    return f"{name}{lens} {size}"


def _photos(capture: Mapping[str, Any], graph: nx.Graph, mode: str, order: str) -> list[_Photo]:
    """The capture photos of the graph's nodes, in the order COLMAP should see them."""
    records = {record["path"]: record for record in capture["images"]}
    node_of: dict[str, str] = {}
    for node, attributes in graph.nodes(data=True):
        entries = attributes.get("images")
        if entries is None:
            paths = [path for path, record in records.items() if record["node"] == node]
        else:
            paths = [_image_entry_path(entry) for entry in entries]
        for path in paths:
            if path in records:  # composited views are not photos of the place
                node_of.setdefault(path, str(node))
    chosen = [record for record in capture["images"] if record["path"] in node_of]
    dated = [(record.get("exif") or {}).get("datetime_original") for record in chosen]
    if order == "time" and chosen and all(dated):
        # A walk-through is a sequence in time; file names need not follow it.
        chosen = sorted(chosen, key=lambda r: (r["exif"]["datetime_original"], r["path"]))
    width = max(5, len(str(len(chosen))))
    photos: list[_Photo] = []
    for index, record in enumerate(chosen, start=1):
        suffix = Path(str(record["working_copy"])).suffix.lower() or ".jpg"
        photos.append(
            _Photo(
                path=record["path"],
                node=node_of[record["path"]],
                record=record,
                colmap_name=f"{index:0{width}d}-{_safe_name(record['path'])}{suffix}",
                group=_group_label(record, mode),
            )
        )
    return photos


def _camera_groups(photos: Sequence[_Photo]) -> tuple[dict[str, _CameraGroup], list[str]]:
    """One camera per group, with the EXIF focal length as its prior where the photos give one."""
    members: dict[str, list[_Photo]] = {}
    for photo in photos:
        members.setdefault(photo.group, []).append(photo)
    groups: dict[str, _CameraGroup] = {}
    warn: list[str] = []
    for label, group in members.items():
        width = int(group[0].record["working_width"])
        height = int(group[0].record["working_height"])
        focals: Counter[float] = Counter(
            float(value)
            for photo in group
            if (value := (photo.record.get("exif") or {}).get("focal_length_35mm")) is not None
        )
        prior: dict[str, Any] | None = None
        if focals:
            focal_35mm, _ = max(focals.items(), key=lambda item: (item[1], -item[0]))
            # A 35 mm equivalent focal length is defined on the film diagonal.
            focal_px = focal_35mm * math.hypot(width, height) / _FILM_DIAGONAL_MM
            prior = {
                "focal_px": round(focal_px, 3),
                "focal_length_35mm": round(focal_35mm, 3),
                "source": "EXIF FocalLengthIn35mmFilm",
            }
            if len(focals) > 1:
                warn.append(
                    f"camera {label!r}: its photos have different focal lengths "
                    f"({', '.join(f'{f:g} mm' for f in sorted(focals))}) but share one camera; "
                    f"{focal_35mm:g} mm is the prior. Use camera mode per-camera-model for zoomed "
                    "photos."
                )
        groups[label] = _CameraGroup(label, width, height, prior)
    return groups, warn


def _reconstruction_key(
    config: PosesConfig, photos: Sequence[_Photo], groups: Mapping[str, _CameraGroup]
) -> str:
    import pycolmap

    return documents.sha256_json(
        {
            "pycolmap": pycolmap.__version__,
            "matcher": config.matcher,
            "max_image_size": config.max_image_size,
            "sequential_overlap": config.sequential_overlap
            if config.matcher == "sequential"
            else 0,
            "camera_mode": config.camera_mode,
            "seed": config.seed,
            "camera_model": CAMERA_MODEL,
            "photos": [
                [p.colmap_name, p.record["sha256"], p.record["working_copy"], p.group]
                for p in photos
            ],
            "groups": {label: dataclasses.asdict(group) for label, group in groups.items()},
        }
    )


# --------------------------------------------------------------------------- COLMAP


@contextlib.contextmanager
def _colmap_log(log_file: Path) -> Iterator[None]:
    """Send COLMAP's glog output to ``log_file`` (nothing to the terminal) for the duration.

    glog names its files itself (base name + time + pid), so the pieces written under a unique
    prefix are gathered into ``log_file`` afterwards. Setting an empty destination closes (and
    flushes) glog's file, and leaves pycolmap logging to no file once this returns.
    """
    import pycolmap

    glog = pycolmap.logging
    flags = ("logtostderr", "alsologtostderr", "logtostdout", "stderrthreshold", "minloglevel")
    saved = {name: getattr(glog, name) for name in flags}
    prefix = log_file.parent / f".{log_file.name}.{uuid.uuid4().hex[:12]}."
    glog.logtostderr = False
    glog.logtostdout = False
    glog.alsologtostderr = False
    glog.stderrthreshold = 3  # only FATAL, which aborts the process anyway, reaches stderr
    glog.minloglevel = 0
    for level in (glog.WARNING, glog.ERROR, glog.FATAL):
        glog.set_log_destination(level, "")  # everything goes into the one INFO file
    glog.set_log_destination(glog.INFO, str(prefix))
    try:
        yield
    finally:
        glog.set_log_destination(glog.INFO, "")
        for name, value in saved.items():
            setattr(glog, name, value)
        pieces = sorted(log_file.parent.glob(prefix.name + "*"))
        with documents.atomic_writer(log_file, "wb") as raw:
            handle = cast(BinaryIO, raw)
            for piece in pieces:
                handle.write(piece.read_bytes())
        for piece in pieces:
            with contextlib.suppress(OSError):
                piece.unlink()


def _stage_images(photos: Sequence[_Photo], images_dir: Path, staging: Path) -> None:
    """Links to the working copies under their COLMAP names, which sort in capture order (the
    order sequential matching follows); copies where links cannot be made."""
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    for photo in photos:
        source = images_dir / str(photo.record["working_copy"])
        if not source.is_file():
            raise PoseError(
                f"{source}: the working copy of {photo.path} is missing. Run 'real2sim ingest' "
                "again to remake it."
            )
        target = staging / photo.colmap_name
        try:
            target.symlink_to(os.path.relpath(source.resolve(), staging.resolve()))
        except OSError:
            try:
                os.link(source, target)
            except OSError:
                shutil.copyfile(source, target)


def _extract(
    config: PosesConfig,
    photos: Sequence[_Photo],
    groups: Mapping[str, _CameraGroup],
    database: Path,
    staging: Path,
    progress: Progress | None,
) -> None:
    """SIFT features, one camera per group, in chunks so that ``progress`` moves."""
    import pycolmap

    extraction = pycolmap.FeatureExtractionOptions()
    extraction.max_image_size = config.max_image_size
    extraction.num_threads = config.threads
    total = len(photos)
    chunk_size = max(_MIN_EXTRACTION_CHUNK, math.ceil(total / _EXTRACTION_CHUNKS))
    done = 0
    if progress:
        progress(0, total)
    for label, group in groups.items():
        names = [photo.colmap_name for photo in photos if photo.group == label]
        camera_id: int | None = None
        for start in range(0, len(names), chunk_size):
            chunk = names[start : start + chunk_size]
            reader = pycolmap.ImageReaderOptions()
            reader.camera_model = CAMERA_MODEL
            if camera_id is not None:
                reader.existing_camera_id = camera_id
            elif group.focal_prior is not None:
                # SIMPLE_RADIAL: f, cx, cy, k; COLMAP marks given parameters as a focal prior.
                focal = group.focal_prior["focal_px"]
                reader.camera_params = f"{focal},{group.width / 2},{group.height / 2},0"
            pycolmap.extract_features(
                database,
                staging,
                image_names=chunk,
                camera_mode=pycolmap.CameraMode.SINGLE,
                reader_options=reader,
                extraction_options=extraction,
                device=pycolmap.Device.auto,
            )
            if camera_id is None:
                with pycolmap.Database.open(str(database)) as db:
                    for name in chunk:
                        image = _database_image(db, name)
                        if image is not None:
                            camera_id = int(image.camera_id)
                            break
            done += len(chunk)
            if progress:
                progress(done, total)


def _database_image(db: Any, name: str) -> Any:
    try:
        return db.read_image_with_name(name)
    except Exception:  # pycolmap raises or returns None for an unknown name, by version
        return None


def _feature_counts(database: Path) -> dict[str, int]:
    import pycolmap

    with pycolmap.Database.open(str(database)) as db:
        return {
            image.name: int(db.num_keypoints_for_image(image.image_id))
            if db.exists_keypoints(image.image_id)
            else 0
            for image in db.read_all_images()
        }


def _match(config: PosesConfig, database: Path) -> int:
    """Match and geometrically verify image pairs; the number of verified pairs."""
    import pycolmap

    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = config.threads
    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = config.seed
    if config.matcher == "sequential":
        pairing = pycolmap.SequentialPairingOptions()
        pairing.overlap = config.sequential_overlap
        pairing.quadratic_overlap = True
        pairing.loop_detection = False  # needs a vocabulary tree, which is not at hand offline
        pycolmap.match_sequential(
            database,
            matching_options=matching,
            pairing_options=pairing,
            verification_options=verification,
            device=pycolmap.Device.auto,
        )
    else:
        pycolmap.match_exhaustive(
            database,
            matching_options=matching,
            verification_options=verification,
            device=pycolmap.Device.auto,
        )
    with pycolmap.Database.open(str(database)) as db:
        # num_verified_image_pairs() also counts the pairs that failed verification.
        _, inliers = db.read_two_view_geometry_num_inliers()
    return sum(1 for count in inliers if count > 0)


def min_model_size(count: int) -> int:
    """The fewest registered photos a model needs to be kept: 3 for small captures, growing to
    COLMAP's default of 10 from 100 photos on."""
    return min(10, max(3, count // 10))


def _map(
    config: PosesConfig,
    database: Path,
    staging: Path,
    sparse: Path,
    count: int,
    progress: Progress | None,
) -> dict[int, Any]:
    """Incremental mapping; ``progress(registered, count)`` as photos are registered."""
    import pycolmap

    options = pycolmap.IncrementalPipelineOptions()
    options.num_threads = config.threads
    options.random_seed = config.seed
    options.mapper.random_seed = config.seed
    options.triangulation.random_seed = config.seed
    options.multiple_models = True
    options.min_model_size = min_model_size(count)
    options.extract_colors = True
    registered = 0

    def report(step: int) -> None:
        nonlocal registered
        registered += step
        if progress:
            progress(min(registered, count), count)

    if progress:
        progress(0, count)
    models = pycolmap.incremental_mapping(
        database,
        staging,
        sparse,
        options=options,
        # A new model starts from a pair of photos; then one photo is registered at a time.
        initial_image_pair_callback=lambda: report(2),
        next_image_callback=lambda: report(1),
    )
    return dict(models)


@contextlib.contextmanager
def _timed(timings: dict[str, float], name: str) -> Iterator[None]:
    """Wall seconds of the block as ``timings[name]``, process CPU seconds (every thread) as
    ``timings[name + "_cpu"]``."""
    import time

    wall, cpu = time.perf_counter(), time.process_time()
    try:
        yield
    finally:
        timings[name] = round(time.perf_counter() - wall, 3)
        timings[name + "_cpu"] = round(time.process_time() - cpu, 3)


def _no_model_message(
    photos: Sequence[_Photo], features: Mapping[str, int], pairs: int, log_file: Path
) -> str:
    with_features = sum(1 for photo in photos if features.get(photo.colmap_name, 0) > 0)
    counts = sorted(features.get(photo.colmap_name, 0) for photo in photos)
    median = counts[len(counts) // 2] if counts else 0
    return (
        f"pose recovery found no model: of {len(photos)} photos, {with_features} gave features "
        f"(median {median} per photo) and {pairs} photo pairs matched geometrically, too few to "
        f"start a reconstruction. {LIKELY_CAUSES} {WHAT_TO_TRY} COLMAP's log: {log_file}."
    )


def _reconstruct(
    config: PosesConfig,
    photos: Sequence[_Photo],
    groups: Mapping[str, _CameraGroup],
    images_dir: Path,
    work_dir: Path,
    progress: Progress | None,
    phase: Phase | None,
    timings: dict[str, float],
) -> tuple[list[dict[str, Any]], dict[str, int]]:
    """Run COLMAP; write the largest model to ``work_dir/model``. The models found (largest
    first, the kept one marked) and the feature count of every photo."""
    database = work_dir / DATABASE_NAME
    sparse = work_dir / SPARSE_DIRNAME
    model_dir = work_dir / MODEL_DIRNAME
    staging = work_dir / STAGING_DIRNAME
    log_file = work_dir / LOG_NAME
    for stale in (work_dir / STATE_NAME, database):
        stale.unlink(missing_ok=True)
    for folder in (sparse, model_dir):
        shutil.rmtree(folder, ignore_errors=True)
    sparse.mkdir(parents=True)
    _stage_images(photos, images_dir, staging)
    try:
        models, features, pairs = _run_colmap(
            config, photos, groups, work_dir, progress, phase, timings
        )
    except (RuntimeError, ValueError, OSError) as error:
        raise PoseError(
            f"pycolmap failed: {type(error).__name__}: {error}. COLMAP's log: {log_file}. If the "
            "disk is full or the workspace is not writable, fix that; otherwise run again with "
            "--force, and report the log if it fails again."
        ) from error
    if not models:
        raise PoseError(_no_model_message(photos, features, pairs, log_file))
    node_of = {photo.colmap_name: photo.node for photo in photos}
    found: list[dict[str, Any]] = []
    for index, model in models.items():
        names = [model.images[image_id].name for image_id in model.reg_image_ids()]
        found.append(
            {
                "index": int(index),
                "images": len(names),
                "points": int(model.num_points3D()),
                "nodes": sorted({node_of[name] for name in names if name in node_of}),
            }
        )
    found.sort(key=lambda entry: (-entry["images"], -entry["points"], entry["index"]))
    for rank, entry in enumerate(found):
        entry["kept"] = rank == 0
    model_dir.mkdir(parents=True)
    models[found[0]["index"]].write(model_dir)
    return found, features


def _run_colmap(
    config: PosesConfig,
    photos: Sequence[_Photo],
    groups: Mapping[str, _CameraGroup],
    work_dir: Path,
    progress: Progress | None,
    phase: Phase | None,
    timings: dict[str, float],
) -> tuple[dict[int, Any], dict[str, int], int]:
    """Features, matches, models, with COLMAP's log in its file: the models found, the feature
    count of every photo, the number of verified pairs."""
    import pycolmap

    database = work_dir / DATABASE_NAME
    staging = work_dir / STAGING_DIRNAME
    log_file = work_dir / LOG_NAME
    with _colmap_log(log_file):
        pycolmap.set_random_seed(config.seed)
        if phase:
            phase("extracting features")
        with _timed(timings, "features"):
            _extract(config, photos, groups, database, staging, progress)
            features = _feature_counts(database)
        usable = sum(1 for photo in photos if features.get(photo.colmap_name, 0) > 0)
        if usable < 2:
            raise PoseError(_no_model_message(photos, features, 0, log_file))
        if phase:
            phase(f"matching ({config.matcher})")
        with _timed(timings, "matching"):
            if progress:
                progress(0, 1)
            pairs = _match(config, database)
            if progress:
                progress(1, 1)
        if phase:
            phase("mapping")
        with _timed(timings, "mapping"):
            sparse = work_dir / SPARSE_DIRNAME
            models = _map(config, database, staging, sparse, usable, progress) if pairs else {}
    return models, features, pairs


# --------------------------------------------------------------------------- the graph


def _node_report(registered: int, total: int) -> str:
    if registered == 0:
        return "unplaced"
    fraction = registered / total
    if fraction >= WARN_REGISTERED:
        return "ok"
    return "partial" if fraction >= LOUD_REGISTERED else "poor"


def _registration_warning(node: str, registered: int, total: int, edges: Sequence[str]) -> str:
    percent = f"{100 * registered / total:.0f}%"
    if registered == 0:
        kept = (
            f"it keeps its earlier edges ({', '.join(edges)})"
            if edges
            else "it has no edge to keep, so it stays unconnected"
        )
        return (
            f"node {node!r}: none of its {total} photos was registered, so it has no position; "
            f"{kept} and is flagged pose_status 'unplaced'. {LIKELY_CAUSES} {WHAT_TO_TRY}"
        )
    if registered / total < LOUD_REGISTERED:
        return (
            f"node {node!r}: only {registered} of its {total} photos ({percent}) were registered; "
            f"its position rests on those few. {LIKELY_CAUSES} {WHAT_TO_TRY}"
        )
    return (
        f"node {node!r}: {registered} of its {total} photos ({percent}) were registered; its "
        "position is the mean of those."
    )


def nearby_limit(positions: Mapping[str, Sequence[float]], factor: float = NEARBY_FACTOR) -> float:
    """``factor`` times the median distance from a node to its nearest other node (inf for
    fewer than two nodes)."""
    import numpy as np

    if len(positions) < 2:
        return math.inf
    points = np.array(list(positions.values()), float)
    distances = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
    np.fill_diagonal(distances, np.inf)
    nearest = distances.min(axis=1)
    return factor * float(np.median(nearest))


def _distance(a: Sequence[float], b: Sequence[float]) -> float:
    return math.dist(a, b)


def _shared(shared_points: Mapping[tuple[str, str], int], a: str, b: str) -> int:
    return int(shared_points.get((a, b), 0) or shared_points.get((b, a), 0))


def build_pose_graph(
    graph: nx.Graph,
    positions: Mapping[str, Sequence[float]],
    shared_points: Mapping[tuple[str, str], int],
    edge_origins: Mapping[frozenset[str], str],
    min_shared_points: int,
    max_edge_distance: float | None,
    distance_unit: str,
) -> tuple[nx.Graph, list[str], float]:
    """The input ``graph`` with pose-derived edges; the warnings and the distance limit used.

    - placed nodes (those in ``positions``) get ``position``; the others lose any old one;
    - placed pairs whose photos share at least ``min_shared_points`` 3D points, no further apart
      than the limit, are linked: ``origin: "covisibility"``, ``shared_points``, ``distance``;
    - earlier edges: "chain" edges (ingest's guess) between placed nodes are dropped, other
      edges between placed nodes are kept with their distance measured (or the manifest's in
      metres), edges to unplaced nodes are kept as they were and flagged ``unplaced_endpoint``;
    - components of placed nodes are joined by the shortest links between them (``bridged``).
    """
    import networkx as nx

    result = nx.Graph()
    result.graph.update(graph.graph)
    for node, data in graph.nodes(data=True):
        attributes = {key: value for key, value in data.items() if key != "position"}
        if node in positions:
            attributes["position"] = _rounded(list(positions[node]), 6)
        result.add_node(node, **attributes)
    limit = max_edge_distance if max_edge_distance is not None else nearby_limit(positions)
    placed = sorted(positions)
    for a, b in itertools.combinations(placed, 2):
        count = _shared(shared_points, a, b)
        distance = _distance(positions[a], positions[b])
        if count >= min_shared_points and distance <= limit:
            result.add_edge(
                a, b, distance=round(distance, 6), origin="covisibility", shared_points=count
            )
    lengths = [data["distance"] for _, _, data in result.edges(data=True)]
    placeholder = round(statistics.median(lengths), 6) if lengths else 1.0
    for a, b, data in graph.edges(data=True):
        _add_earlier_edge(
            result, a, b, data, positions, shared_points, edge_origins, distance_unit, placeholder
        )
    bridges = _bridge_components(result, positions, shared_points)
    warn: list[str] = []
    if bridges:
        warn.append(
            f"{bridges} bridging edge(s) (bridged: true) join parts of the graph whose photos "
            f"share fewer than {min_shared_points} points or lie further apart than "
            f"{limit:.3g} {distance_unit}; check them, or add photos between those places."
        )
    components = nx.number_connected_components(result) if len(result) else 0
    if components > 1:
        lonely = sorted(str(node) for node in result if result.degree(node) == 0)
        warn.append(
            f"the graph has {components} separate parts: a node without a registered photo and "
            f"without an edge cannot be linked ({', '.join(lonely) or 'no node is isolated'}). "
            "Give its edges in the manifest (capture.yaml), or add photos that overlap with its "
            "neighbours."
        )
    return result, warn, limit


def _add_earlier_edge(
    result: nx.Graph,
    a: str,
    b: str,
    data: Mapping[str, Any],
    positions: Mapping[str, Sequence[float]],
    shared_points: Mapping[tuple[str, str], int],
    edge_origins: Mapping[frozenset[str], str],
    distance_unit: str,
    placeholder: float,
) -> None:
    """Carry an edge of the input graph over (see :func:`build_pose_graph`)."""
    origin = str(data.get("origin") or edge_origins.get(frozenset((a, b)), "input"))
    estimated = bool(data.get("estimated"))
    attributes = {key: value for key, value in data.items() if key not in ("distance", "estimated")}
    attributes["origin"] = origin
    if a in positions and b in positions:
        if origin == "chain":
            return  # ingest's guess; the poses say which nodes are linked
        if not estimated and distance_unit == "m":
            distance, attributes["distance_source"] = float(data["distance"]), origin
        else:
            distance = _distance(positions[a], positions[b])
            attributes["distance_source"] = "positions"
        attributes["shared_points"] = _shared(shared_points, a, b)
        result.add_edge(a, b, distance=round(distance, 6), **attributes)
        return
    attributes["unplaced_endpoint"] = True
    if estimated:
        # A placeholder in the graph's unit: the median length of the placed edges.
        attributes.update(distance=placeholder, estimated=True)
    else:
        attributes["distance"] = float(data["distance"])
        if distance_unit != "m":
            attributes["distance_unit"] = "m"  # the manifest's metres in a COLMAP-unit graph
    result.add_edge(a, b, **attributes)


def _bridge_components(
    result: nx.Graph,
    positions: Mapping[str, Sequence[float]],
    shared_points: Mapping[tuple[str, str], int],
) -> int:
    """Join the components of placed nodes by the shortest links between them (Kruskal over
    the placed pairs); the number of links added."""
    import networkx as nx

    placed = sorted(positions)
    component_of = {
        node: index
        for index, members in enumerate(nx.connected_components(result.subgraph(placed)))
        for node in members
    }
    parent = {index: index for index in set(component_of.values())}

    def root(index: int) -> int:
        while parent[index] != index:
            parent[index] = parent[parent[index]]
            index = parent[index]
        return index

    if len(parent) < 2:
        return 0
    bridges = 0
    pairs = sorted(
        itertools.combinations(placed, 2),
        key=lambda pair: (_distance(positions[pair[0]], positions[pair[1]]), pair),
    )
    for a, b in pairs:
        root_a, root_b = root(component_of[a]), root(component_of[b])
        if root_a == root_b:
            continue
        parent[root_a] = root_b
        result.add_edge(
            a,
            b,
            distance=round(_distance(positions[a], positions[b]), 6),
            origin="bridge",
            bridged=True,
            shared_points=_shared(shared_points, a, b),
        )
        bridges += 1
        if bridges == len(parent) - 1:
            break
    return bridges


def _edge_origins(capture: Mapping[str, Any]) -> dict[frozenset[str], str]:
    return {
        frozenset((str(edge["source"]), str(edge["target"]))): str(edge.get("origin") or "input")
        for edge in capture.get("edges") or ()
    }


def _scale(
    capture: Mapping[str, Any],
    node_centres: Mapping[str, Any],
    photo_centres: Mapping[str, Any],
) -> tuple[float, dict[str, Any] | None, list[str]]:
    """The factor from model units to metres (1.0 without a usable known distance)."""
    known = capture.get("scale")
    if not known:
        return 1.0, None, []
    ends = []
    for name in known["between"]:
        centre = node_centres.get(name)
        if centre is None:
            centre = photo_centres.get(name)
        if centre is None:
            return (
                1.0,
                None,
                [
                    f"the capture's known distance between {known['between'][0]!r} and "
                    f"{known['between'][1]!r} cannot be used: {name!r} has no registered photo. "
                    "Distances stay in COLMAP units (distance_unit 'colmap')."
                ],
            )
        ends.append(centre)
    model_distance = _distance(ends[0], ends[1])
    if model_distance < 1e-9:
        return (
            1.0,
            None,
            [
                f"the capture's known distance between {known['between'][0]!r} and "
                f"{known['between'][1]!r} cannot be used: they are at the same place in the model. "
                "Distances stay in COLMAP units (distance_unit 'colmap')."
            ],
        )
    factor = float(known["distance"]) / model_distance
    return (
        factor,
        {
            "between": list(known["between"]),
            "distance": float(known["distance"]),
            "unit": str(known.get("unit", "m")),
            "model_distance": round(model_distance, _DECIMALS),
            "factor": round(factor, _DECIMALS),
        },
        [],
    )


def _covisibility(model: Any, node_of_image: Mapping[int, str]) -> dict[tuple[str, str], int]:
    """For each pair of nodes, how many 3D points photos of both observe."""
    counts: Counter[tuple[str, str]] = Counter()
    for point in model.points3D.values():
        nodes = sorted(
            {node_of_image[e.image_id] for e in point.track.elements if e.image_id in node_of_image}
        )
        for pair in itertools.combinations(nodes, 2):
            counts[pair] += 1
    return dict(counts)


CONVENTIONS: dict[str, str] = {
    "pose": "camera-to-world",
    "axes": "opencv",
    "camera_axes": "x right, y down, z forward (OpenCV, as COLMAP)",
    "cam_from_world": "COLMAP's: x_cam = R @ x_model + t, in the model frame and model units",
    "camera_centre": "C = -R^T t, then into the position frame: scale * rotation @ C",
    "camera_to_world": "4x4 inverse of cam_from_world, in the position frame and distance_unit",
    "position_frame": "the model frame rotated so the estimated up is +z, times scale",
    "node_position": "mean of the node's registered camera centres, in the position frame",
}


def _load_state(work_dir: Path, key: str) -> dict[str, Any] | None:
    path = work_dir / STATE_NAME
    if not path.is_file() or not (work_dir / MODEL_DIRNAME / "images.bin").is_file():
        return None
    try:
        state = documents.read_json(path)
    except Real2SimError:
        return None
    if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
        return None
    return state if state.get("key") == key else None


def _write_state(work_dir: Path, state: Mapping[str, Any]) -> None:
    import json

    with documents.atomic_writer(work_dir / STATE_NAME) as handle:
        handle.write(json.dumps(dict(state), indent=1, sort_keys=True) + "\n")


@dataclass(frozen=True)
class _Frame:
    """The position frame: ``p = scale * rotation @ x_model`` (see the module docstring)."""

    rotation: np.ndarray
    scale: float
    up_model: np.ndarray
    up_method: str

    def point(self, x_model: Any) -> np.ndarray:
        import numpy as np

        return cast("np.ndarray", self.scale * (self.rotation @ np.asarray(x_model, float)))

    def camera_to_world(self, rotation: Any, translation: Any) -> np.ndarray:
        pose = camera_to_world(rotation, translation)
        pose[:3, :3] = self.rotation @ pose[:3, :3]
        pose[:3, 3] = self.point(pose[:3, 3])
        return pose

    def describe(self) -> dict[str, Any]:
        return {
            "name": "up-z",
            "description": CONVENTIONS["position_frame"],
            "rotation": _rounded(self.rotation),
            "scale": round(self.scale, _DECIMALS),
            "translation": [0.0, 0.0, 0.0],
            "up_vector_model": _rounded(self.up_model),
            "up_method": self.up_method,
        }


@dataclass(frozen=True)
class _CameraPoses:
    """The registered photos of the kept model, by COLMAP name, in the model frame."""

    images: dict[str, Any]
    rotations: dict[str, np.ndarray]
    translations: dict[str, np.ndarray]
    centres: dict[str, np.ndarray]

    @classmethod
    def of(cls, model: Any, photos: Sequence[_Photo]) -> _CameraPoses:
        import numpy as np

        images = {}
        for photo in photos:
            image = model.find_image_with_name(photo.colmap_name)
            if image is not None and image.has_pose:
                images[photo.colmap_name] = image
        poses = {name: image.cam_from_world() for name, image in images.items()}
        rotations = {name: np.asarray(p.rotation.matrix(), float) for name, p in poses.items()}
        translations = {name: np.asarray(p.translation, float) for name, p in poses.items()}
        centres = {name: camera_centre(rotations[name], translations[name]) for name in poses}
        return cls(images, rotations, translations, centres)


def _recover_model(
    config: PosesConfig,
    photos: Sequence[_Photo],
    groups: Mapping[str, _CameraGroup],
    images_dir: Path,
    work_dir: Path,
    progress: Progress | None,
    phase: Phase | None,
    force: bool,
    timings: dict[str, float],
) -> tuple[dict[str, Any], bool]:
    """The state of the model in ``work_dir``: reused when its key matches, else made now."""
    key = _reconstruction_key(config, photos, groups)
    state = None if force else _load_state(work_dir, key)
    if state is not None:
        return state, True
    models, features = _reconstruct(
        config, photos, groups, images_dir, work_dir, progress, phase, timings
    )
    state = {"format": STATE_FORMAT, "key": key, "models": models, "features": features}
    _write_state(work_dir, state)
    return state, False


def _node_registration(
    graph: nx.Graph, photos: Sequence[_Photo], registered: Mapping[str, Any]
) -> list[dict[str, Any]]:
    """Registered / total photos of every node, in graph order, with its status."""
    reports = []
    for node in graph.nodes:
        members = [photo for photo in photos if photo.node == node]
        count = sum(1 for photo in members if photo.colmap_name in registered)
        status = _node_report(count, len(members)) if members else "unplaced"
        reports.append(
            {"id": str(node), "registered": count, "total": len(members), "status": status}
        )
    return reports


def _report_warnings(
    reports: Sequence[Mapping[str, Any]],
    graph: nx.Graph,
    models: Sequence[Mapping[str, Any]],
    registered: int,
    total: int,
) -> list[str]:
    """What a colleague would say about the registration: per node, models, overall."""
    warn: list[str] = []
    for report in reports:
        node, count, size = report["id"], report["registered"], report["total"]
        if not size:
            warn.append(
                f"node {node!r}: it has no photo in the capture, so it has no position "
                "(pose_status 'unplaced')."
            )
        elif count / size < WARN_REGISTERED:
            edges = [f"{node}-{other}" for other in sorted(map(str, graph.neighbors(node)))]
            warn.append(_registration_warning(node, count, size, edges))
    others = [entry for entry in models if not entry["kept"]]
    if others:
        sizes = ", ".join(str(entry["images"]) for entry in others)
        warn.append(
            f"pycolmap found {len(models)} separate models; the largest ({models[0]['images']} "
            f"photos) is kept and the other {len(others)} ({sizes} photos) are left out, their "
            "photos counted as not registered. The capture has parts with too little overlap "
            "between them: add photos that join them, or try --matcher exhaustive."
        )
    if registered < LOUD_REGISTERED * total:
        warn.append(
            f"only {registered} of {total} photos were registered in all. {LIKELY_CAUSES} "
            f"{WHAT_TO_TRY}"
        )
    return warn


def _camera_entries(
    model: Any, photos: Sequence[_Photo], cameras: _CameraPoses, groups: Mapping[str, _CameraGroup]
) -> dict[str, Any]:
    import numpy as np

    group_of_camera: dict[int, str] = {}
    for photo in photos:
        if photo.colmap_name in cameras.images:
            group_of_camera.setdefault(
                int(cameras.images[photo.colmap_name].camera_id), photo.group
            )
    entries: dict[str, Any] = {}
    for camera_id, camera in sorted(model.cameras.items()):
        label = group_of_camera.get(int(camera_id))
        entries[str(camera_id)] = {
            "model": camera.model.name,
            "width": int(camera.width),
            "height": int(camera.height),
            "params": _rounded(np.asarray(camera.params)),
            "params_info": str(camera.params_info),
            "group": label,
            "focal_prior": groups[label].focal_prior if label is not None else None,
        }
    return entries


def _image_entries(
    photos: Sequence[_Photo], cameras: _CameraPoses, frame: _Frame, features: Mapping[str, int]
) -> list[dict[str, Any]]:
    entries = []
    for photo in photos:
        name = photo.colmap_name
        entry: dict[str, Any] = {
            "path": photo.path,
            "node": photo.node,
            "colmap_name": name,
            "working_copy": photo.record["working_copy"],
            "width": photo.record["width"],
            "height": photo.record["height"],
            "scale": photo.record["scale"],
            "exif_orientation": (photo.record.get("exif") or {}).get("orientation"),
            "features": int(features.get(name, 0)),
            "registered": name in cameras.images,
        }
        if name in cameras.images:
            rotation, translation = cameras.rotations[name], cameras.translations[name]
            pose = frame.camera_to_world(rotation, translation)
            entry.update(
                {
                    "camera_id": int(cameras.images[name].camera_id),
                    "observations": int(cameras.images[name].num_points3D),
                    "cam_from_world": {
                        "rotation": _rounded(rotation),
                        "translation": _rounded(translation),
                    },
                    "centre": _rounded(pose[:3, 3]),
                    "camera_to_world": _rounded(pose),
                }
            )
        entries.append(entry)
    return entries


def run(
    config: PosesConfig,
    capture: Mapping[str, Any],
    graph_document: Mapping[str, Any],
    images_dir: Path,
    work_dir: Path,
    progress: Progress | None = None,
    phase: Phase | None = None,
    force: bool = False,
) -> PosesResult:
    """Recover the poses of ``capture``'s photos and place ``graph_document``'s nodes.

    ``images_dir`` holds the working copies (a workspace's ``images/``); ``work_dir`` receives
    database.db, sparse/ (every model COLMAP found), model/ (the kept one), colmap.log and
    reconstruction.json. When the photos and the parameters that shape the reconstruction are
    those of the last run in ``work_dir``, its model is used again without running COLMAP
    (unless ``force``), so changing ``min_shared_points`` costs nothing.

    ``phase(description)`` is called as each phase starts; ``progress(done, total)`` counts
    photos within it (features extracted, then photos registered by the mapper).

    Raises PoseError when no model can be made (with the likely causes and what to try),
    InputError for invalid options.
    """
    _check_config(config)
    graph = documents.graph_from_data(graph_document["graph"])
    order = "time" if config.matcher == "sequential" else "capture"
    photos = _photos(capture, graph, config.camera_mode, order)
    if len(photos) < 2:
        raise PoseError(
            f"pose recovery needs at least 2 photos of the graph's nodes, found {len(photos)}. "
            "Add photos of the place (several per location, overlapping), then ingest again."
        )
    groups, warn = _camera_groups(photos)
    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    state, reused = _recover_model(
        config, photos, groups, Path(images_dir), work_dir, progress, phase, force, timings
    )
    if phase:
        phase("building the graph")
    with _timed(timings, "graph"):
        result = _graph_result(
            config, capture, graph, photos, groups, state, reused, warn, work_dir
        )
    return dataclasses.replace(result, timings=dict(timings))


def _graph_result(
    config: PosesConfig,
    capture: Mapping[str, Any],
    graph: nx.Graph,
    photos: Sequence[_Photo],
    groups: Mapping[str, _CameraGroup],
    state: Mapping[str, Any],
    reused: bool,
    warn: list[str],
    work_dir: Path,
) -> PosesResult:
    """The graph, the poses and the warnings made from the kept model (see :func:`run`)."""
    import numpy as np
    import pycolmap

    model_dir = work_dir / MODEL_DIRNAME
    model = pycolmap.Reconstruction(str(model_dir))
    cameras = _CameraPoses.of(model, photos)

    # Node positions: the mean camera centre of each node's registered photos.
    node_centres: dict[str, np.ndarray] = {}
    for node in graph.nodes:
        members = [p.colmap_name for p in photos if p.node == node]
        members = [name for name in members if name in cameras.centres]
        if members:
            node_centres[str(node)] = np.mean([cameras.centres[name] for name in members], axis=0)
    photo_centres = {p.path: cameras.centres.get(p.colmap_name) for p in photos}
    factor, scale_info, scale_warnings = _scale(capture, node_centres, photo_centres)
    warn.extend(scale_warnings)
    up, up_method = estimate_up(list(cameras.rotations.values()), list(cameras.centres.values()))
    frame = _Frame(rotation_between(up, [0.0, 0.0, 1.0]), factor, up, up_method)
    unit = "m" if scale_info is not None else "colmap"

    positions = {node: frame.point(centre).tolist() for node, centre in node_centres.items()}
    node_of_image = {
        int(image.image_id): photo.node
        for photo in photos
        if (image := cameras.images.get(photo.colmap_name)) is not None
    }
    new_graph, graph_warnings, limit = build_pose_graph(
        graph,
        positions,
        _covisibility(model, node_of_image),
        _edge_origins(capture),
        config.min_shared_points,
        config.max_edge_distance,
        unit,
    )
    reports = _node_registration(graph, photos, cameras.images)
    for report in reports:
        new_graph.nodes[report["id"]].update(
            pose_status=report["status"],
            registered_images=report["registered"],
            total_images=report["total"],
        )
    models = state["models"]
    registered = len(cameras.images)
    warn += _report_warnings(reports, new_graph, models, registered, len(photos))
    featureless = [p.path for p in photos if not state["features"].get(p.colmap_name)]
    if featureless:
        warn.append(
            f"{len(featureless)} photo(s) gave no SIFT features (e.g. {featureless[0]}): blank, "
            "very dark or tiny pictures, or files COLMAP cannot read; see colmap.log."
        )
    warn += graph_warnings
    new_graph.graph.update(
        {
            "distance_unit": unit,
            "up_axis": "z",
            "up_vector": [0.0, 0.0, 1.0],
            "position_frame": frame.describe(),
            "conventions": {
                key: CONVENTIONS[key] for key in ("pose", "node_position", "camera_centre")
            },
            "pose_recovery": {
                "registered": registered,
                "total": len(photos),
                "models": len(models),
                "min_shared_points": config.min_shared_points,
                "max_edge_distance": None if math.isinf(limit) else round(limit, 6),
            },
        }
    )
    poses = {
        "conventions": dict(CONVENTIONS),
        "distance_unit": unit,
        "position_frame": frame.describe(),
        "scale": scale_info,
        "model": {
            "path": MODEL_DIRNAME,
            "images": registered,
            "points": int(model.num_points3D()),
            "mean_reprojection_error": round(float(model.compute_mean_reprojection_error()), 4),
        },
        "models": models,
        "totals": {"registered": registered, "total": len(photos)},
        "nodes": reports,
        "cameras": _camera_entries(model, photos, cameras, groups),
        "images": _image_entries(photos, cameras, frame, state["features"]),
        "warnings": list(warn),
    }
    return PosesResult(
        graph_data=documents.graph_to_data(new_graph),
        poses=poses,
        warnings=tuple(warn),
        model_dir=model_dir,
        log_file=work_dir / LOG_NAME,
        reused=reused,
        timings={},
    )


def config_params(config: PosesConfig) -> dict[str, Any]:
    """The ``params`` of documents made with ``config``."""
    return dataclasses.asdict(config)


def poses_document(
    result: PosesResult, config: PosesConfig, inputs: Iterable[Mapping[str, Any]] = ()
) -> dict[str, Any]:
    """A ``real2sim/poses`` document of ``result`` (the kind must be registered in
    ``documents.CURRENT_VERSIONS``; its schema is ``schemas/poses.v1.schema.json``)."""
    import pycolmap

    return documents.new_document(
        "poses",
        params=config_params(config),
        inputs=inputs,
        producer_info=documents.producer(
            pycolmap=pycolmap.__version__, colmap=str(pycolmap.COLMAP_version)
        ),
        **result.poses,
    )


# --------------------------------------------------------------------------- exports


def _frame_transform(frame: Mapping[str, Any] | None) -> tuple[np.ndarray, float, np.ndarray]:
    import numpy as np

    if frame is None:
        return np.eye(3), 1.0, np.zeros(3)
    return (
        np.asarray(frame["rotation"], float),
        float(frame["scale"]),
        np.asarray(frame.get("translation") or [0.0, 0.0, 0.0], float),
    )


def _read_model(model_dir: Path) -> Any:
    import pycolmap

    if (
        not (Path(model_dir) / "points3D.bin").is_file()
        and not (Path(model_dir) / "points3D.txt").is_file()
    ):
        raise PoseError(
            f"{model_dir}: no COLMAP model there. Run 'real2sim poses' first (or give the "
            "folder that holds cameras.bin, images.bin and points3D.bin)."
        )
    return pycolmap.Reconstruction(str(model_dir))


def model_points(
    model_dir: Path, frame: Mapping[str, Any] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The model's 3D points (N x 3, in ``frame`` when given, else the model frame) and their
    colours (N x 3, uint8), in point-id order."""
    import numpy as np

    model = _read_model(model_dir)
    rotation, scale, translation = _frame_transform(frame)
    ids = sorted(model.points3D)
    xyz = np.array([model.points3D[i].xyz for i in ids], float).reshape(-1, 3)
    rgb = np.array([model.points3D[i].color for i in ids], np.uint8).reshape(-1, 3)
    return scale * xyz @ rotation.T + translation, rgb


def write_ply(model_dir: Path, output: Path, frame: Mapping[str, Any] | None = None) -> Path:
    """The model's points as a binary PLY (x, y, z float32; red, green, blue uchar), in the
    position ``frame`` (``graph["position_frame"]`` or ``poses["position_frame"]``) when given,
    which is what transforms.json and the graph use. Written atomically; returns ``output``."""
    import numpy as np

    xyz, rgb = model_points(model_dir, frame)
    vertices = np.empty(
        len(xyz),
        dtype=[
            ("x", "<f4"),
            ("y", "<f4"),
            ("z", "<f4"),
            ("red", "u1"),
            ("green", "u1"),
            ("blue", "u1"),
        ],
    )
    vertices["x"], vertices["y"], vertices["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    vertices["red"], vertices["green"], vertices["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    where = "position frame (z up)" if frame is not None else "COLMAP model frame"
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"comment real2sim: COLMAP points in the {where}\n"
        f"element vertex {len(vertices)}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    with documents.atomic_writer(output, "wb") as raw:
        handle = cast(BinaryIO, raw)
        handle.write(header.encode("ascii"))
        handle.write(vertices.tobytes())
    return Path(output)


def _nerfstudio_intrinsics(camera: Mapping[str, Any], factor: float) -> dict[str, Any]:
    """nerfstudio/instant-ngp intrinsics (OPENCV model) of a COLMAP camera, for an image
    ``factor`` times the camera's size."""
    model, params = camera["model"], [float(value) for value in camera["params"]]
    if model == "SIMPLE_PINHOLE":
        fx = fy = params[0]
        cx, cy, distortion = params[1], params[2], [0.0, 0.0, 0.0, 0.0]
    elif model == "PINHOLE":
        fx, fy, cx, cy = params[:4]
        distortion = [0.0, 0.0, 0.0, 0.0]
    elif model == "SIMPLE_RADIAL":
        fx = fy = params[0]
        cx, cy, distortion = params[1], params[2], [params[3], 0.0, 0.0, 0.0]
    elif model == "RADIAL":
        fx = fy = params[0]
        cx, cy, distortion = params[1], params[2], [params[3], params[4], 0.0, 0.0]
    elif model == "OPENCV":
        fx, fy, cx, cy = params[:4]
        distortion = params[4:8]
    else:
        raise PoseError(
            f"camera model {model} cannot be written to transforms.json (nerfstudio's OPENCV "
            "model takes SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL and OPENCV cameras)."
        )
    width, height = camera["width"] * factor, camera["height"] * factor
    fx, fy = fx * factor, fy * factor
    # Pixel centres: COLMAP's image corner is (0, 0), as nerfstudio's, so cx scales directly.
    cx, cy = cx * factor, cy * factor
    return {
        "fl_x": round(fx, 6),
        "fl_y": round(fy, 6),
        "cx": round(cx, 6),
        "cy": round(cy, 6),
        "w": round(width),
        "h": round(height),
        "k1": round(distortion[0], 9),
        "k2": round(distortion[1], 9),
        "p1": round(distortion[2], 9),
        "p2": round(distortion[3], 9),
    }


def write_transforms(
    poses: Mapping[str, Any],
    output: Path,
    images_dir: Path,
    *,
    photos_dir: Path | None = None,
    ply: Path | None = None,
) -> Path:
    """A nerfstudio / instant-ngp ``transforms.json`` of the registered photos.

    ``poses`` is :attr:`PosesResult.poses` or a ``real2sim/poses`` document. Each frame's
    ``transform_matrix`` is camera-to-world with OpenGL camera axes (x right, y up, z back), in
    the position frame (z up, ``distance_unit``). File paths are relative to ``output``'s folder:
    the working copies under ``images_dir`` (upright, intrinsics as recovered), or with
    ``photos_dir`` the original photos (intrinsics scaled to their size; refused for photos
    stored rotated, whose EXIF orientation nerfstudio does not apply). ``ply`` (written by
    :func:`write_ply` with the same frame) becomes ``ply_file_path``. Returns ``output``.
    """
    import json

    output = Path(output)
    base = output.parent.resolve()
    frames: list[dict[str, Any]] = []
    intrinsics: list[dict[str, Any]] = []
    rotated = []
    for entry in poses["images"]:
        if not entry.get("registered"):
            continue
        camera = poses["cameras"][str(entry["camera_id"])]
        if photos_dir is None:
            target = Path(images_dir) / str(entry["working_copy"])
            factor = 1.0
        else:
            if entry.get("exif_orientation") not in (None, 1):
                rotated.append(entry["path"])
            target = Path(photos_dir) / str(entry["path"])
            factor = 1.0 / float(entry["scale"])
        camera_intrinsics = _nerfstudio_intrinsics(camera, factor)
        pose = opencv_to_opengl(entry["camera_to_world"])
        frames.append(
            {
                "file_path": Path(os.path.relpath(target.resolve(), base)).as_posix(),
                "transform_matrix": _rounded(pose),
                **camera_intrinsics,
            }
        )
        intrinsics.append(camera_intrinsics)
    if rotated:
        raise InputError(
            f"{len(rotated)} original photos (e.g. {rotated[0]}) are stored rotated (EXIF "
            "orientation), which nerfstudio does not undo; export the working copies instead "
            "(they are upright), i.e. without photos_dir."
        )
    if not frames:
        raise PoseError("no registered photo to write into transforms.json; run poses first.")
    data: dict[str, Any] = {"camera_model": "OPENCV"}
    if all(item == intrinsics[0] for item in intrinsics):
        # One camera: nerfstudio and instant-ngp read the intrinsics once, at the top.
        data.update(intrinsics[0])
        data["camera_angle_x"] = round(2 * math.atan(data["w"] / (2 * data["fl_x"])), 9)
        data["camera_angle_y"] = round(2 * math.atan(data["h"] / (2 * data["fl_y"])), 9)
        for frame in frames:
            for name in intrinsics[0]:
                del frame[name]
    if ply is not None:
        data["ply_file_path"] = Path(os.path.relpath(Path(ply).resolve(), base)).as_posix()
    data["frames"] = frames
    # Keys nerfstudio ignores: what the numbers mean, for the next person who reads the file.
    data["real2sim"] = {
        "pose": "camera-to-world",
        "axes": "opengl",
        "camera_axes": "x right, y up, z backward (OpenGL, as nerfstudio and instant-ngp)",
        "distance_unit": poses["distance_unit"],
        "up_axis": "z",
        "position_frame": poses["position_frame"],
        "images": "working copies" if photos_dir is None else "original photos",
    }
    with documents.atomic_writer(output) as handle:
        handle.write(json.dumps(data, indent=2) + "\n")
    return output


def draw_top_down(
    graph_data: Mapping[str, Any],
    model_dir: Path,
    output: Path,
    *,
    max_points: int = 40000,
) -> Path:
    """The graph seen from above (z up) over the model's point cloud: points in their colours,
    camera centres, edges by origin (covisibility solid, manifest dashed, bridge dotted
    orange), nodes by room, and the unplaced nodes named in a corner. ``graph_data`` is
    :attr:`PosesResult.graph_data` or a scene graph's ``graph`` made by :func:`run`. Writes
    ``output`` (.png, .svg, .pdf) atomically and returns it."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from real2sim import show

    output = Path(output)
    image_format = show.IMAGE_FORMATS.get(output.suffix.lower())
    if image_format is None:
        raise InputError(
            f"{output}: cannot write a {output.suffix or 'suffix-less'!r} image; "
            f"name the output with one of {', '.join(show.IMAGE_FORMATS)}."
        )
    graph = documents.graph_from_data(graph_data)
    frame = graph.graph.get("position_frame")
    if frame is None:
        raise InputError(
            "this graph has no position_frame: it was not made by pose recovery. Run "
            "'real2sim poses' first, or draw it with 'real2sim show'."
        )
    points, colours = model_points(model_dir, frame)
    if len(points) > max_points:
        step = math.ceil(len(points) / max_points)  # every step-th point: deterministic
        points, colours = points[::step], colours[::step]
    model = _read_model(model_dir)
    rotation, scale, translation = _frame_transform(frame)
    cameras = np.array(
        [image.projection_center() for image in model.images.values() if image.has_pose], float
    ).reshape(-1, 3)
    cameras = scale * cameras @ rotation.T + translation
    positions = {
        str(node): attributes["position"]
        for node, attributes in graph.nodes(data=True)
        if attributes.get("position") is not None
    }
    unit = graph.graph.get("distance_unit") or ""

    figure = Figure(figsize=show.FIGURE_SIZE, dpi=show.DPI)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    anchors = np.array(list(positions.values()) + cameras.tolist(), float).reshape(-1, 3)
    if len(points):
        # Stray points far out would shrink the picture; frame the bulk and the cameras.
        low = np.percentile(points[:, :2], 2, axis=0)
        high = np.percentile(points[:, :2], 98, axis=0)
        if len(anchors):
            low = np.minimum(low, anchors[:, :2].min(axis=0))
            high = np.maximum(high, anchors[:, :2].max(axis=0))
        axes.scatter(
            points[:, 0],
            points[:, 1],
            s=1.5,
            c=colours / 255.0,
            alpha=0.5,
            linewidths=0,
            zorder=0,
            rasterized=True,
        )
        margin = 0.05 * float(max(high - low)) or 1.0
        axes.set_xlim(low[0] - margin, high[0] + margin)
        axes.set_ylim(low[1] - margin, high[1] + margin)
    if len(cameras):
        axes.scatter(cameras[:, 0], cameras[:, 1], s=3, c="#333333", zorder=1)
    styles: dict[str, tuple[str, Literal["-", ":", "--"], str]] = {
        "covisibility": ("#4a4a4a", "-", "covisibility edge"),
        "bridge": ("#f28e2b", ":", "bridging edge"),
    }
    other_style: tuple[str, Literal["-", ":", "--"], str] = (
        "#4e79a7",
        "--",
        "manifest / earlier edge",
    )
    shown_styles = set()
    for a, b, data in graph.edges(data=True):
        if a in positions and b in positions:
            colour, line, label = styles.get(str(data.get("origin")), other_style)
            shown_styles.add(label)
            axes.plot(
                [positions[a][0], positions[b][0]],
                [positions[a][1], positions[b][1]],
                color=colour,
                linestyle=line,
                linewidth=1.2,
                zorder=2,
            )
    nodes = sorted(positions)
    if nodes:
        axes.scatter(
            [positions[n][0] for n in nodes],
            [positions[n][1] for n in nodes],
            s=70,
            c=[
                show.ROOM_COLOURS.get(graph.nodes[n].get("room"), show.NO_ROOM_COLOUR)
                for n in nodes
            ],
            edgecolors="black",
            linewidths=0.8,
            zorder=3,
        )
        if len(nodes) <= show.NODE_ID_MAX_NODES:
            for node in nodes:
                axes.annotate(
                    node,
                    positions[node][:2],
                    xytext=(0, -9),
                    textcoords="offset points",
                    ha="center",
                    va="top",
                    fontsize=7,
                    color="#222222",
                    zorder=4,
                )
    unplaced = sorted(str(node) for node in graph if str(node) not in positions)
    if unplaced:
        shown = ", ".join(unplaced[:8]) + (f" +{len(unplaced) - 8}" if len(unplaced) > 8 else "")
        axes.text(
            0.01,
            0.99,
            f"not placed (no registered photo): {shown}",
            transform=axes.transAxes,
            ha="left",
            va="top",
            fontsize=8,
            color="#b00020",
            bbox={"fc": "white", "ec": "#b00020", "lw": 0.5, "alpha": 0.9},
        )
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], ls="", marker="o", ms=3, color="#333333", label="camera centres")] + [
        Line2D([], [], color=colour, linestyle=line, label=label)
        for colour, line, label in (*styles.values(), other_style)
        if label in shown_styles
    ]
    axes.legend(handles=handles, loc="lower right", fontsize=8, framealpha=0.9)
    axes.set_aspect("equal", adjustable="box")
    axes.set_xlabel(f"x ({unit})")
    axes.set_ylabel(f"y ({unit})")
    axes.tick_params(labelsize=8)
    recovery = graph.graph.get("pose_recovery") or {}
    axes.set_title(
        f"{graph.graph.get('name') or 'scene'}: top-down (z up), "
        f"{recovery.get('registered', '?')} of {recovery.get('total', '?')} photos registered, "
        f"{len(nodes)} of {len(graph)} nodes placed",
        fontsize=10,
        loc="left",
    )
    metadata = {"png": {}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}[image_format]
    import matplotlib

    with (
        matplotlib.rc_context({"svg.hashsalt": "real2sim"}),
        documents.atomic_writer(output, "wb") as handle,
    ):
        figure.savefig(
            cast("BinaryIO", handle),
            format=image_format,
            dpi=show.DPI,
            bbox_inches="tight",
            metadata=metadata,
        )
    return output
