"""The poses stage: its configuration, its result, :func:`run` and the poses document."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, get_args

from real2sim import documents
from real2sim.errors import InputError, PoseError, StageNotRun
from real2sim.pipeline import Inputs, Output
from real2sim.poses.cameras import (
    _camera_groups,
    _CameraGroup,
    _Photo,
    _photos,
    resolved_camera_mode,
)
from real2sim.poses.colmap import (
    LOG_NAME,
    Phase,
    Progress,
    _CameraPoses,
    _ColmapJob,
    _timed,
    model_folder,
)
from real2sim.poses.geometry import CONVENTIONS, _Frame, estimate_up, rotation_between
from real2sim.poses.graph import (
    _covisibility,
    _edge_origins,
    _scale,
    build_pose_graph,
    node_centres_from_cameras,
)
from real2sim.poses.report import (
    _camera_entries,
    _featureless_warnings,
    _image_entries,
    _node_registration,
    _report_warnings,
)
from real2sim.poses.state import _recover_model

if TYPE_CHECKING:
    import networkx as nx

Matcher = Literal["exhaustive", "sequential"]
MATCHERS: tuple[str, ...] = get_args(Matcher)
CameraMode = Literal["auto", "per-folder", "per-camera-model", "single"]
CAMERA_MODES: tuple[str, ...] = get_args(CameraMode)
Mapper = Literal["incremental", "global", "hierarchical"]
MAPPERS: tuple[str, ...] = get_args(Mapper)


@dataclass(frozen=True)
class PosesConfig:
    """What ``real2sim poses`` was asked to do."""

    matcher: Matcher = "exhaustive"
    """Which photo pairs are matched: every pair (small captures), or each photo with the next
    ``sequential_overlap`` ones in capture order (walk-throughs, videos; cost linear in photos)."""
    mapper: Mapper = "incremental"
    """How the poses are solved from the matches: incremental (one photo at a time from a
    starting pair: the most robust), global (GLOMAP: all rotations, then all positions at once),
    or hierarchical (incremental on clusters of up to 500 photos, then merged: for thousands of
    photos). Changing it reuses the features and matches of the last run when the cameras stay
    the same (under camera mode auto, global has its own cameras)."""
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
    camera_mode: CameraMode = "auto"
    """Which photos share one set of intrinsics: those of one folder (one node), those of one
    EXIF camera model and focal length, or all photos of the same size. auto: per-folder for the
    incremental and hierarchical mappers, per-camera-model for global (which estimates each
    camera's focal length from its photos' matches: a camera per node leaves too few)."""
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
    """Wall seconds per phase of this run ("features", "matching", "mapping", "graph"; no
    "features" and "matching" when those of the last run were reused, only "graph" when the
    model was) and process CPU seconds of every thread ("<phase>_cpu"). Not part of any
    document: they vary."""


def _check_config(config: PosesConfig) -> None:
    if config.matcher not in MATCHERS:
        raise InputError(
            f"--matcher: {config.matcher!r} is not a matcher; use one of {', '.join(MATCHERS)}."
        )
    if config.mapper not in MAPPERS:
        raise InputError(
            f"--mapper: {str(config.mapper)[:200]!r} is not a mapper; use one of "
            f"{', '.join(MAPPERS)}."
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
    photos = _photos(capture, graph, resolved_camera_mode(config.camera_mode, config.mapper), order)
    if len(photos) < 2:
        raise PoseError(
            f"pose recovery needs at least 2 photos of the graph's nodes, found {len(photos)}. "
            "Add photos of the place (several per location, overlapping), then ingest again."
        )
    groups, warn = _camera_groups(photos)
    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    job = _ColmapJob(config, photos, groups, Path(images_dir), work_dir, progress, phase, timings)
    state, reused = _recover_model(job, force)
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
    import pycolmap

    model_dir = work_dir / model_folder(state["key"])
    model = pycolmap.Reconstruction(str(model_dir))
    cameras = _CameraPoses.of(model, photos)
    node_centres = node_centres_from_cameras(graph, photos, cameras.centres)
    frame, scale_info = _position_frame(capture, photos, cameras, node_centres, warn)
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
    warn += _report_warnings(reports, new_graph, models, registered, len(photos), config.mapper)
    warn += state.get("mapping_warnings", [])
    warn += _featureless_warnings(photos, state["features"])
    warn += graph_warnings
    recovery = {
        "mapper": config.mapper,
        "registered": registered,
        "total": len(photos),
        "models": len(models),
        "min_shared_points": config.min_shared_points,
        "max_edge_distance": None if math.isinf(limit) else round(limit, 6),
    }
    new_graph.graph.update(_graph_attributes(frame, unit, recovery))
    poses = {
        "conventions": dict(CONVENTIONS),
        "distance_unit": unit,
        "position_frame": frame.describe(),
        "scale": scale_info,
        "model": {
            "path": model_folder(state["key"]),
            "mapper": config.mapper,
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


def _position_frame(
    capture: Mapping[str, Any],
    photos: Sequence[_Photo],
    cameras: _CameraPoses,
    node_centres: Mapping[str, Any],
    warn: list[str],
) -> tuple[_Frame, dict[str, Any] | None]:
    """The position frame (up is +z, metres when the capture gives a known distance) and the
    scale found; a known distance that cannot be used is added to ``warn``."""
    photo_centres = {p.path: cameras.centres.get(p.colmap_name) for p in photos}
    factor, scale_info, scale_warnings = _scale(capture, node_centres, photo_centres)
    warn.extend(scale_warnings)
    up, up_method = estimate_up(list(cameras.rotations.values()), list(cameras.centres.values()))
    return _Frame(rotation_between(up, [0.0, 0.0, 1.0]), factor, up, up_method), scale_info


def _graph_attributes(frame: _Frame, unit: str, recovery: dict[str, Any]) -> dict[str, Any]:
    """The graph-level attributes pose recovery gives the new scene graph."""
    return {
        "distance_unit": unit,
        "up_axis": "z",
        "up_vector": [0.0, 0.0, 1.0],
        "position_frame": frame.describe(),
        "conventions": {
            key: CONVENTIONS[key] for key in ("pose", "node_position", "camera_centre")
        },
        "pose_recovery": recovery,
    }


def config_params(config: PosesConfig) -> dict[str, Any]:
    """The ``params`` of documents made with ``config``: the camera mode as the mode auto
    stood for (what was used; a default run keeps the keys and documents it had before auto)."""
    params = dataclasses.asdict(config)
    params["camera_mode"] = resolved_camera_mode(config.camera_mode, config.mapper)
    return params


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


# --------------------------------------------------------------------------- the stage interface


@dataclass(frozen=True)
class PosesStage:
    """The scene graph + capture -> node positions and covisibility edges (pipeline.Stage).

    Inputs: "graph" (the parent revision), "capture" (which photo is where). Writes the COLMAP
    database and model below ``out_dir`` (``colmap/``); returns the poses document and the
    new revision. ``reuse_reconstruction=False`` (``--force``) reconstructs again even when
    the saved reconstruction matches. Without a model it raises PoseError when ``required``,
    else StageNotRun("failed"): the graph goes on with its manifest or chain edges.
    """

    name: str = "poses"
    folder: str = "colmap"
    required: bool = True
    reuse_reconstruction: bool = True

    def params(self, config: PosesConfig, inputs: Inputs, out_dir: Path) -> dict[str, Any]:
        return config_params(config)

    def run(
        self, config: PosesConfig, inputs: Inputs, out_dir: Path, progress: Progress | None
    ) -> Output:
        graph, capture = inputs["graph"], inputs["capture"]
        describe = getattr(progress, "describe", None)
        try:
            result = run(
                config,
                capture.read(),
                graph.read(),
                images_dir=out_dir.parent / "images",
                work_dir=out_dir,
                progress=progress,
                phase=(lambda name: describe(f"poses: {name}")) if describe else None,
                force=not self.reuse_reconstruction,
            )
        except PoseError as problem:
            if self.required:
                raise
            raise StageNotRun(
                f"pose recovery failed: {problem}",
                "failed",
                "no pose model (see the warning above); edges stay as they were",
            ) from None
        totals = result.poses.get("totals", {})
        figures = {
            "mapper": config.mapper,
            "registered": f"{totals.get('registered', '?')}/{totals.get('total', '?')}",
            "edges": len(result.graph_data["edges"]),
        }
        graph_document = documents.new_document(
            "scene-graph",
            params=config_params(config),
            inputs=[graph.entry()],
            graph=result.graph_data,
        )
        poses = poses_document(result, config, [graph.entry(), capture.entry()])
        return Output(
            {"poses": poses, "scene-graph": graph_document},
            figures=figures,
            warnings=list(result.warnings),
        )
