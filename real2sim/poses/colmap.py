"""Driving pycolmap: staging the photos, features, matches, mapping, its log, reading models."""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import uuid
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, cast

from real2sim import documents
from real2sim.errors import PoseError
from real2sim.imaging import write_text
from real2sim.pipeline import Progress
from real2sim.poses.cameras import CAMERA_MODEL, _CameraGroup, _Photo
from real2sim.poses.geometry import camera_centre
from real2sim.poses.report import LIKELY_CAUSES, WHAT_TO_TRY, other_mapper_advice

if TYPE_CHECKING:
    import numpy as np

    from real2sim.poses.stage import PosesConfig

Phase = Callable[[str], None]


# The files a run keeps in its work folder.
DATABASE_NAME = "database.db"
DATABASE_KEY_NAME = "database.key"  # what database.db's features and matches were made from
CALIBRATED_DATABASE_NAME = "database-calibrated.db"  # global mapping's copy, see _map_global
SPARSE_DIRNAME = "sparse"
MODEL_DIRNAME = "model"
"""Where models were kept before each had its own folder (documents may still name it)."""


def model_folder(key: str) -> str:
    """The folder (in the work directory) of the model made with reconstruction ``key``: one
    per key, so that a poses document reused after another mapper or other options ran still
    names the model it was made from (one folder for all let a switch back read another
    mapper's points)."""
    return f"{MODEL_DIRNAME}-{key[:16]}"


STAGING_DIRNAME = "images"
LOG_NAME = "colmap.log"
STATE_NAME = "reconstruction.json"  # see real2sim.poses.state

# Feature extraction runs in chunks so that a progress bar moves; a chunk is never smaller than
# this, because each call to pycolmap has a start-up and a drain cost.
_MIN_EXTRACTION_CHUNK = 16
_EXTRACTION_CHUNKS = 10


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
    return _verified_pairs(database)


def _verified_pairs(database: Path) -> int:
    import pycolmap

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
) -> tuple[dict[int, Any], list[str]]:
    """The models ``config.mapper`` finds, and what to warn about; ``progress(registered,
    count)`` as photos are registered (only at the end for the mappers without callbacks)."""
    import pycolmap

    registered = 0

    def report(step: int) -> None:
        nonlocal registered
        registered += step
        if progress:
            progress(min(registered, count), count)

    if progress:
        progress(0, count)
    warnings: list[str] = []
    if config.mapper == "global":
        models = _map_global(config, database, staging, sparse, count, warnings)
    elif config.mapper == "hierarchical":
        models = _map_hierarchical(config, database, staging, sparse, count)
    else:
        found = pycolmap.incremental_mapping(
            database,
            staging,
            sparse,
            options=_incremental_options(config, count),
            # A new model starts from a pair of photos; then one photo is registered at a time.
            initial_image_pair_callback=lambda: report(2),
            next_image_callback=lambda: report(1),
        )
        return dict(found), warnings
    report(max((model.num_reg_images() for model in models.values()), default=0))
    return models, warnings


def _pipeline_options(options: Any, config: PosesConfig, count: int) -> Any:
    """``options`` (a pycolmap pipeline's) with real2sim's threads, seed and model rules."""
    options.num_threads = config.threads
    options.random_seed = config.seed
    options.mapper.random_seed = config.seed
    options.multiple_models = True
    options.min_model_size = min_model_size(count)
    return options


def _incremental_options(config: PosesConfig, count: int) -> Any:
    import pycolmap

    options = _pipeline_options(pycolmap.IncrementalPipelineOptions(), config, count)
    options.triangulation.random_seed = config.seed
    options.extract_colors = True
    return options


def _map_hierarchical(
    config: PosesConfig, database: Path, staging: Path, sparse: Path, count: int
) -> dict[int, Any]:
    """Incremental mapping on overlapping clusters of the view graph (COLMAP's default of at
    most 500 photos each), merged; ``num_threads`` is shared out between the clusters."""
    import pycolmap

    options = pycolmap.HierarchicalPipelineOptions()
    options.num_threads = config.threads
    options.incremental_options = _incremental_options(config, count)
    return dict(pycolmap.hierarchical_mapping(database, staging, sparse, options=options))


def _map_global(
    config: PosesConfig,
    database: Path,
    staging: Path,
    sparse: Path,
    count: int,
    warnings: list[str],
) -> dict[int, Any]:
    """Global SfM (GLOMAP) on a copy of the database whose focal lengths are first calibrated
    from the matches (``calibrate_view_graph``, as COLMAP advises without focal priors). The
    copy leaves database.db as matching made it, for the other mappers. Without focal priors
    the global model can be wrong with every photo registered (see docs/poses.md): the run
    then says so."""
    import pycolmap

    calibrated = database.with_name(CALIBRATED_DATABASE_NAME)
    shutil.copyfile(database, calibrated)
    try:
        with pycolmap.Database.open(str(calibrated)) as db:
            cameras = db.read_all_cameras()
            photos_of = Counter(int(image.camera_id) for image in db.read_all_images())
        without_prior = [
            photos_of[int(camera.camera_id)]
            for camera in cameras
            if not camera.has_prior_focal_length
        ]
        if without_prior:
            warnings.append(_global_without_priors(len(without_prior), min(without_prior)))
        calibration = pycolmap.ViewGraphCalibrationOptions()
        calibration.random_seed = config.seed
        if not pycolmap.calibrate_view_graph(calibrated, calibration):
            warnings.append(
                "global mapper: the focal lengths could not be calibrated from the matches, so "
                "the model rests on COLMAP's guess. Check it (real2sim show --points), or use "
                "--mapper incremental."
            )
        options = _pipeline_options(pycolmap.GlobalPipelineOptions(), config, count)
        options.mapper.num_threads = config.threads
        return dict(pycolmap.global_mapping(calibrated, staging, sparse, options=options))
    finally:
        calibrated.unlink(missing_ok=True)


GLOBAL_CALIBRATION_PHOTOS = 10
"""A camera without a focal-length prior shared by fewer photos than this leaves the global
mapper's focal calibration to too few pairs (fox: 37% of the extent off with a camera per node
of about 5 photos; 0.14% with one camera for all 50 at 800 px)."""


def _global_without_priors(cameras: int, fewest: int) -> str:
    """The warning of a global run with cameras that have no focal-length prior: with few
    photos a camera it was wrong every time measured; with one camera for all it was right at
    800 and 480 px and wrong at 1600 px (fox, docs/poses.md), so it is always worth a look."""
    if fewest < GLOBAL_CALIBRATION_PHOTOS:
        return (
            f"global mapper: {cameras} camera(s) have no focal-length prior (EXIF "
            f"FocalLengthIn35mmFilm), some with only {fewest} photos, too few for global "
            "mapping to calibrate their focal lengths: with a camera per node it has registered "
            "every photo yet placed the cameras a third of the scene off. Check the model "
            "(real2sim show --points); if one camera took the photos, use --camera-mode auto "
            "or single; or use --mapper incremental, which does not need one."
        )
    return (
        f"global mapper: {cameras} camera(s) have no focal-length prior (EXIF "
        "FocalLengthIn35mmFilm). Without one, global mapping has been right on some captures "
        "and, on the same photos at another size, has registered every photo yet placed the "
        "cameras a quarter of the scene off, which nothing in the model shows. Check it "
        "(real2sim show --points), or use --mapper incremental, which does not need one."
    )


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
    photos: Sequence[_Photo],
    features: Mapping[str, int],
    pairs: int,
    log_file: Path,
    mapper: str,
) -> str:
    with_features = sum(1 for photo in photos if features.get(photo.colmap_name, 0) > 0)
    counts = sorted(features.get(photo.colmap_name, 0) for photo in photos)
    median = counts[len(counts) // 2] if counts else 0
    # With no pair matched no mapper can start: naming one would send the user the wrong way.
    mapper_advice = f" {other_mapper_advice(mapper)}" if pairs else ""
    return (
        f"pose recovery found no model: of {len(photos)} photos, {with_features} gave features "
        f"(median {median} per photo) and {pairs} photo pairs matched geometrically, too few to "
        f"start a reconstruction. {LIKELY_CAUSES} {WHAT_TO_TRY}{mapper_advice} COLMAP's log: "
        f"{log_file}."
    )


@dataclass(frozen=True)
class _ColmapJob:
    """One reconstruction: what to reconstruct, from where, into which folder, whom to tell."""

    config: PosesConfig
    photos: Sequence[_Photo]
    groups: Mapping[str, _CameraGroup]
    images_dir: Path
    """The working copies (a workspace's ``images/``)."""
    work_dir: Path
    """Receives the database, the models, the staging folder, the log and the state."""
    progress: Progress | None
    phase: Phase | None
    timings: dict[str, float]
    """Filled with the wall and CPU seconds of each phase (see :func:`_timed`)."""


@dataclass(frozen=True)
class _Mapped:
    """What COLMAP made of the photos: its models, by index, and what the run found on the way."""

    models: dict[int, Any]
    features: dict[str, int]
    """SIFT features per photo, by COLMAP name."""
    pairs: int
    """Photo pairs that passed geometric verification."""
    warnings: list[str]
    """What the mapper wants said (e.g. global mapping without calibrated focal lengths)."""


def _reconstruct(
    job: _ColmapJob, database_key: str, force: bool, key: str
) -> tuple[list[dict[str, Any]], dict[str, int], list[str]]:
    """Run COLMAP; write the largest model to ``work_dir/model-<key>`` (:func:`model_folder`).
    The models found (largest first, the kept one marked), the feature count of every photo,
    the mapper's warnings.

    The features and matches in database.db are used again when they were made from
    ``database_key`` (the same photos and options but the mapper), unless ``force``."""
    photos, work_dir = job.photos, job.work_dir
    database = work_dir / DATABASE_NAME
    sparse = work_dir / SPARSE_DIRNAME
    model_dir = work_dir / model_folder(key)
    log_file = work_dir / LOG_NAME
    (work_dir / STATE_NAME).unlink(missing_ok=True)
    reuse = not force and _database_made_from(work_dir, database_key)
    if not reuse:
        (work_dir / DATABASE_KEY_NAME).unlink(missing_ok=True)
        database.unlink(missing_ok=True)
    for folder in (sparse, model_dir):
        shutil.rmtree(folder, ignore_errors=True)
    sparse.mkdir(parents=True)
    _stage_images(photos, job.images_dir, work_dir / STAGING_DIRNAME)
    mapper = job.config.mapper
    try:
        mapped = _run_colmap(job, None if reuse else database_key)
    except (RuntimeError, ValueError, OSError) as error:
        raise PoseError(
            f"pycolmap failed ({mapper} mapper): {type(error).__name__}: {error}. COLMAP's log: "
            f"{log_file}. If the disk is full or the workspace is not writable, fix that; "
            "otherwise run again with --force, and report the log if it fails again. If it "
            f"failed while mapping: {other_mapper_advice(mapper)}"
        ) from error
    if not mapped.models:
        raise PoseError(_no_model_message(photos, mapped.features, mapped.pairs, log_file, mapper))
    found = _models_found(mapped.models, photos)
    model_dir.mkdir(parents=True)
    mapped.models[found[0]["index"]].write(model_dir)
    return found, mapped.features, mapped.warnings


def _models_found(models: Mapping[int, Any], photos: Sequence[_Photo]) -> list[dict[str, Any]]:
    """Every model's photos, points and nodes, largest first, the first marked as kept."""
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
    return found


def _database_made_from(work_dir: Path, database_key: str) -> bool:
    """Whether database.db holds complete features and matches made from ``database_key``: the
    key file is written once matching has finished, and removed before a database is made."""
    key_file = work_dir / DATABASE_KEY_NAME
    if not (work_dir / DATABASE_NAME).is_file() or not key_file.is_file():
        return False
    try:
        return key_file.read_text(encoding="utf-8").strip() == database_key
    except (OSError, UnicodeDecodeError):
        return False


def _run_colmap(job: _ColmapJob, new_database_key: str | None) -> _Mapped:
    """Features and matches (made when ``new_database_key`` is given and recorded under it,
    else read from the database), then the models, with COLMAP's log in its file."""
    import pycolmap

    config, photos, progress, phase = job.config, job.photos, job.progress, job.phase
    database = job.work_dir / DATABASE_NAME
    with _colmap_log(job.work_dir / LOG_NAME):
        pycolmap.set_random_seed(config.seed)
        if new_database_key is None:
            if phase:
                phase("reusing the features and matches of the last run")
            features, pairs = _feature_counts(database), _verified_pairs(database)
        else:
            features, pairs = _features_and_matches(job, database)
            write_text(job.work_dir / DATABASE_KEY_NAME, new_database_key + "\n")
        usable = sum(1 for photo in photos if features.get(photo.colmap_name, 0) > 0)
        if phase:
            phase(f"mapping ({config.mapper})")
        with _timed(job.timings, "mapping"):
            sparse = job.work_dir / SPARSE_DIRNAME
            staging = job.work_dir / STAGING_DIRNAME
            models, warnings = (
                _map(config, database, staging, sparse, usable, progress) if pairs else ({}, [])
            )
    return _Mapped(models, features, pairs, warnings)


def _features_and_matches(job: _ColmapJob, database: Path) -> tuple[dict[str, int], int]:
    """Extract and match into ``database``: the feature count of every photo, the verified
    pairs. Raises PoseError when fewer than two photos gave features."""
    config, photos, progress, phase = job.config, job.photos, job.progress, job.phase
    log_file = job.work_dir / LOG_NAME
    if phase:
        phase("extracting features")
    with _timed(job.timings, "features"):
        _extract(config, photos, job.groups, database, job.work_dir / STAGING_DIRNAME, progress)
        features = _feature_counts(database)
    usable = sum(1 for photo in photos if features.get(photo.colmap_name, 0) > 0)
    if usable < 2:
        raise PoseError(_no_model_message(photos, features, 0, log_file, config.mapper))
    if phase:
        phase(f"matching ({config.matcher})")
    with _timed(job.timings, "matching"):
        if progress:
            progress(0, 1)
        pairs = _match(config, database)
        if progress:
            progress(1, 1)
    return features, pairs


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


def read_model(model_dir: Path) -> Any:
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
