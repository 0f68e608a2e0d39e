"""Pose recovery with real pycolmap on real photos, and the conventions it writes down.

The reconstructions run pycolmap on photos from ../shared/data, ingested for real:

- fox: all 50 photos, ingested as working copies of 480 px long side (270x480; the originals
  are 1080x1920), exhaustive matching, two threads: about 20 s on two cores. The same photos at
  960 px are timed in benchmarks/bench_poses.py. The known poses in transforms.json are
  camera-to-world (OpenGL axes) from COLMAP.
- TUM fr3/office: the 17 frames at 640x480, split into 4 nodes of 5, 4, 4, 4 frames.
- generated noise: photos that cannot be matched, which must give the clear PoseError.

Everything else (conventions, the graph from covisibility, the warnings) is checked on small
hand-made inputs.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import struct
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
import pycolmap
import pytest
from PIL import Image

from real2sim import documents, ingest, poses
from real2sim.errors import InputError, Real2SimError
from real2sim.poses import PoseError, PosesConfig

FOX_SIZE = 480

# --------------------------------------------------------------------------- helpers


def umeyama(source: np.ndarray, target: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """The similarity (s, R, t) minimising |target - (s R source + t)|^2 (Umeyama 1991)."""
    mean_source, mean_target = source.mean(axis=0), target.mean(axis=0)
    centred_source, centred_target = source - mean_source, target - mean_target
    covariance = centred_target.T @ centred_source / len(source)
    u, singular, vt = np.linalg.svd(covariance)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1.0
    rotation = u @ sign @ vt
    variance = (centred_source**2).sum() / len(source)
    scale = float(np.trace(np.diag(singular) @ sign) / variance)
    translation = mean_target - scale * rotation @ mean_source
    return scale, rotation, translation


@contextlib.contextmanager
def terminal_output() -> Iterator[list[str]]:
    """Everything written to file descriptors 1 and 2 inside the block (C++ included)."""
    captured: list[str] = []
    with tempfile.TemporaryFile() as sink:
        saved = [os.dup(1), os.dup(2)]
        try:
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            yield captured
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            sink.seek(0)
            captured.append(sink.read().decode("utf-8", "replace"))


def ingest_folder(photos: Path, workspace: Path, max_size: int) -> tuple[dict, dict]:
    """A real capture document of ``photos`` and the scene-graph document made from it."""
    result = ingest.run(
        ingest.IngestConfig(photos=photos, working_dir=workspace / "images", max_size=max_size)
    )
    capture = result.document
    graph_document = documents.new_document(
        "scene-graph", params={"source": "capture"}, graph=ingest.scene_graph_data(capture)
    )
    return capture, graph_document


@dataclass
class Run:
    capture: dict[str, Any]
    graph_document: dict[str, Any]
    result: poses.PosesResult
    workspace: Path
    photos: Path
    seconds: float
    progress: list[Any]
    terminal: str


def reconstruct(photos: Path, workspace: Path, max_size: int, config: PosesConfig) -> Run:
    capture, graph_document = ingest_folder(photos, workspace, max_size)
    calls: list[Any] = []
    started = time.perf_counter()
    with terminal_output() as terminal:
        result = poses.run(
            config,
            capture,
            graph_document,
            workspace / "images",
            workspace / "poses",
            progress=lambda done, total: calls.append((done, total)),
            phase=calls.append,
        )
    seconds = time.perf_counter() - started
    return Run(capture, graph_document, result, workspace, photos, seconds, calls, terminal[0])


@pytest.fixture(scope="module")
def fox_run(fox_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Run:
    root = tmp_path_factory.mktemp("fox")
    names = sorted(path.name for path in (fox_dir / "images").glob("*.jpg"))
    assert len(names) == 50, f"expected 50 fox photos in {fox_dir / 'images'}"
    for index, name in enumerate(names):
        node = ("left", "middle", "right")[index * 3 // len(names)]
        (root / "photos" / node).mkdir(parents=True, exist_ok=True)
        shutil.copy2(fox_dir / "images" / name, root / "photos" / node / name)
    config = PosesConfig(matcher="exhaustive", max_image_size=FOX_SIZE, threads=2)
    return reconstruct(root / "photos", root / "workspace", FOX_SIZE, config)


@pytest.fixture(scope="module")
def tum_run(tum_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Run:
    root = tmp_path_factory.mktemp("tum")
    frames = sorted(tum_dir.glob("*.png"))
    assert len(frames) == 17, f"expected the 17 TUM frames in {tum_dir}"
    for index, frame in enumerate(frames):
        node = f"desk_{1 + max(0, index - 1) // 4}"  # 5, 4, 4, 4 frames
        (root / "photos" / node).mkdir(parents=True, exist_ok=True)
        shutil.copy2(frame, root / "photos" / node / frame.name)
    return reconstruct(root / "photos", root / "workspace", 640, PosesConfig(threads=2))


def known_centres(fox_dir: Path) -> dict[str, np.ndarray]:
    """Camera centres of transforms.json by file name: the translation of camera-to-world."""
    data = json.loads((fox_dir / "transforms.json").read_text())
    return {
        Path(frame["file_path"]).name: np.asarray(frame["transform_matrix"], float)[:3, 3]
        for frame in data["frames"]
    }


# --------------------------------------------------------------------------- fox (real photos)


@pytest.mark.slow
def test_fox_registers_nine_in_ten_and_matches_the_known_poses(fox_run: Run, fox_dir: Path) -> None:
    result = fox_run.result
    images = result.poses["images"]
    registered = [entry for entry in images if entry["registered"]]
    assert len(images) == 50
    assert len(registered) >= 0.9 * len(images), result.poses["nodes"]

    known = known_centres(fox_dir)
    recovered = np.array([entry["centre"] for entry in registered])
    truth = np.array([known[Path(entry["path"]).name] for entry in registered])
    scale, rotation, translation = umeyama(recovered, truth)
    aligned = scale * recovered @ rotation.T + translation
    rmse = float(np.sqrt(((aligned - truth) ** 2).sum(axis=1).mean()))
    span = max(math.dist(a, b) for a in truth for b in truth)
    assert rmse < 0.01 * span, f"RMSE {rmse:.4f} vs 1% of {span:.3f}"

    # The stage said what it did, and nothing reached the terminal.
    assert fox_run.terminal == ""
    log = result.log_file.read_text()
    assert "Feature extraction" in log and "Processed file" in log
    assert (result.model_dir / "images.bin").is_file()
    assert result.poses["models"][0]["kept"] and not result.reused
    assert fox_run.seconds < 120, f"the fox reconstruction took {fox_run.seconds:.0f} s"


@pytest.mark.slow
def test_fox_progress_moves_through_the_phases(fox_run: Run) -> None:
    phases = [call for call in fox_run.progress if isinstance(call, str)]
    assert phases == [
        "extracting features",
        "matching (exhaustive)",
        "mapping (incremental)",
        "building the graph",
    ]
    mapping = fox_run.progress[fox_run.progress.index("mapping (incremental)") + 1 : -1]
    done = [call[0] for call in mapping]
    assert done == sorted(done) and all(call[1] == 50 for call in mapping)
    assert done[-1] >= fox_run.result.poses["totals"]["registered"]


@pytest.mark.slow
def test_fox_known_distance_makes_metres_without_running_colmap_again(fox_run: Run) -> None:
    registered = [entry for entry in fox_run.result.poses["images"] if entry["registered"]]
    first, last = registered[0], registered[-1]
    capture = {
        **fox_run.capture,
        "scale": {"between": [first["path"], last["path"]], "distance": 2.5, "unit": "m"},
    }
    started = time.perf_counter()
    result = poses.run(
        PosesConfig(matcher="exhaustive", max_image_size=FOX_SIZE, threads=2),
        capture,
        fox_run.graph_document,
        fox_run.workspace / "images",
        fox_run.workspace / "poses",
    )
    assert result.reused and time.perf_counter() - started < 10
    assert result.poses["distance_unit"] == "m"
    assert result.graph_data["graph"]["distance_unit"] == "m"
    centres = {entry["path"]: entry["centre"] for entry in result.poses["images"]}
    assert math.dist(centres[first["path"]], centres[last["path"]]) == pytest.approx(2.5, 1e-6)
    factor = result.poses["scale"]["factor"]
    before = {n["id"]: n["position"] for n in fox_run.result.graph_data["nodes"]}
    after = {n["id"]: n["position"] for n in result.graph_data["nodes"]}
    assert after["left"] == pytest.approx([factor * v for v in before["left"]], abs=1e-5)


@pytest.mark.slow
def test_fox_transforms_json_projects_like_the_colmap_model(fox_run: Run, tmp_path: Path) -> None:
    """One camera round trip: a 3D point seen by a photo lands on the same pixel through the
    COLMAP model and through transforms.json (camera-to-world, OpenGL axes, z-up frame)."""
    result = fox_run.result
    output = tmp_path / "export" / "transforms.json"
    ply = poses.write_ply(
        result.model_dir, tmp_path / "export" / "points.ply", result.poses["position_frame"]
    )
    poses.write_transforms(result.poses, output, fox_run.workspace / "images", ply=ply)
    data = json.loads(output.read_text())
    registered = [entry for entry in result.poses["images"] if entry["registered"]]
    assert len(data["frames"]) == len(registered)
    assert data["real2sim"]["pose"] == "camera-to-world" and data["real2sim"]["axes"] == "opengl"
    assert data["ply_file_path"] == "points.ply"
    for frame in data["frames"]:
        assert (output.parent / frame["file_path"]).is_file()

    model = pycolmap.Reconstruction(str(result.model_dir))
    entry = registered[len(registered) // 2]
    image = model.find_image_with_name(entry["colmap_name"])
    point_id = next(p.point3D_id for p in image.points2D if p.has_point3D())
    x_model = model.points3D[point_id].xyz
    expected = image.camera.img_from_cam(image.cam_from_world() * x_model)

    frame_data = next(f for f in data["frames"] if f["file_path"].endswith(entry["working_copy"]))
    intrinsics = {**data, **frame_data}  # one camera per node: intrinsics per frame
    position_frame = result.poses["position_frame"]
    x_frame = position_frame["scale"] * np.asarray(position_frame["rotation"]) @ x_model
    c2w = np.asarray(frame_data["transform_matrix"])
    x_gl = np.linalg.inv(c2w) @ np.append(x_frame, 1.0)
    x_cv = np.array([x_gl[0], -x_gl[1], -x_gl[2]])  # OpenGL camera axes -> OpenCV
    u, v = x_cv[0] / x_cv[2], x_cv[1] / x_cv[2]
    radial = 1 + intrinsics["k1"] * (u * u + v * v)
    pixel = [
        intrinsics["fl_x"] * u * radial + intrinsics["cx"],
        intrinsics["fl_y"] * v * radial + intrinsics["cy"],
    ]
    assert pixel == pytest.approx(list(expected), abs=1e-3)

    # The PLY holds every point of the model, in the same frame.
    raw = ply.read_bytes()
    header, body = raw.split(b"end_header\n", 1)
    count = int(header.split(b"element vertex ")[1].split(b"\n")[0])
    assert count == model.num_points3D() and len(body) == count * 15
    first = sorted(model.points3D)[0]
    xyz = struct.unpack("<3f", body[:12])
    expected_xyz = (
        position_frame["scale"]
        * np.asarray(position_frame["rotation"])
        @ (model.points3D[first].xyz)
    )
    assert xyz == pytest.approx(list(expected_xyz), rel=1e-5, abs=1e-5)


@pytest.mark.slow
def test_fox_transforms_of_the_originals_scale_the_intrinsics(fox_run: Run, tmp_path: Path) -> None:
    result = fox_run.result
    working = json.loads(
        poses.write_transforms(
            result.poses, tmp_path / "w.json", fox_run.workspace / "images"
        ).read_text()
    )
    originals = json.loads(
        poses.write_transforms(
            result.poses,
            tmp_path / "o.json",
            fox_run.workspace / "images",
            photos_dir=fox_run.photos,
        ).read_text()
    )
    first_w, first_o = working["frames"][0], originals["frames"][0]
    assert (first_w["w"], first_w["h"]) == (270, 480)
    assert (first_o["w"], first_o["h"]) == (1080, 1920)
    assert first_o["fl_x"] == pytest.approx(4 * first_w["fl_x"], rel=1e-6)
    assert (tmp_path / first_o["file_path"]).resolve().is_relative_to(fox_run.photos.resolve())


@pytest.mark.slow
def test_draw_top_down_writes_the_picture(fox_run: Run, tmp_path: Path) -> None:
    output = poses.draw_top_down(
        fox_run.result.graph_data, fox_run.result.model_dir, tmp_path / "top.png"
    )
    with Image.open(output) as picture:
        assert picture.size[0] > 800 and picture.size[1] > 600
    again = poses.draw_top_down(
        fox_run.result.graph_data, fox_run.result.model_dir, tmp_path / "top2.png"
    )
    assert output.read_bytes() == again.read_bytes()
    with pytest.raises(InputError, match="suffix"):
        poses.draw_top_down(fox_run.result.graph_data, fox_run.result.model_dir, tmp_path / "x")


# --------------------------------------------------------------------------- TUM (real frames)


@pytest.mark.slow
def test_tum_places_every_node_and_links_them_by_covisibility(tum_run: Run) -> None:
    result = tum_run.result
    graph = documents.graph_from_data(result.graph_data)
    assert sorted(graph) == ["desk_1", "desk_2", "desk_3", "desk_4"]
    assert all(len(graph.nodes[node]["position"]) == 3 for node in graph)
    assert all(graph.nodes[node]["pose_status"] == "ok" for node in graph)
    assert nx.is_connected(graph)
    origins = {data["origin"] for _, _, data in graph.edges(data=True)}
    assert "covisibility" in origins and "chain" not in origins
    for a, b, data in graph.edges(data=True):
        assert data["distance"] == pytest.approx(
            math.dist(graph.nodes[a]["position"], graph.nodes[b]["position"]), abs=1e-5
        )
        if data["origin"] == "covisibility":
            assert data["shared_points"] >= 15
    assert graph.graph["distance_unit"] == "colmap"
    assert graph.graph["up_axis"] == "z" and graph.graph["conventions"]["pose"] == "camera-to-world"
    assert tum_run.terminal == ""

    # The graph is a valid scene graph, and the poses a valid real2sim/poses document.
    documents.validate_document(
        documents.new_document("scene-graph", params={}, graph=result.graph_data)
    )


@pytest.mark.slow
def test_tum_poses_document_validates(tum_run: Run, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(documents.CURRENT_VERSIONS, "poses", 1)
    document = poses.poses_document(tum_run.result, PosesConfig(threads=2))
    documents.validate_document(document)
    assert document["producer"]["pycolmap"] == pycolmap.__version__
    assert documents.load_document(json.loads(documents.dumps(document)))["images"]


@pytest.mark.slow
def test_tum_up_axis_points_up_in_the_picture(tum_run: Run) -> None:
    """The frames were filmed by a person walking past a desk: in the z-up frame the cameras'
    own up vectors (-y of each camera) point up, and the walk is mostly horizontal."""
    entries = [e for e in tum_run.result.poses["images"] if e["registered"]]
    ups = np.array([-np.asarray(e["camera_to_world"])[:3, 1] for e in entries])
    assert (ups[:, 2] > 0.7).all()
    centres = np.array([e["centre"] for e in entries])
    spread = centres.max(axis=0) - centres.min(axis=0)
    assert spread[2] < 0.5 * max(spread[0], spread[1])


@pytest.mark.slow
def test_tum_rerun_with_another_threshold_reuses_the_model(tum_run: Run) -> None:
    started = time.perf_counter()
    result = poses.run(
        PosesConfig(threads=2, min_shared_points=100_000),
        tum_run.capture,
        tum_run.graph_document,
        tum_run.workspace / "images",
        tum_run.workspace / "poses",
    )
    assert result.reused and time.perf_counter() - started < 10
    graph = documents.graph_from_data(result.graph_data)
    # No pair shares that many points: every link is a flagged bridge, and the graph connected.
    assert {data["origin"] for _, _, data in graph.edges(data=True)} == {"bridge"}
    assert all(data["bridged"] for _, _, data in graph.edges(data=True))
    assert nx.is_connected(graph) and graph.number_of_edges() == 3
    assert any("bridging edge" in warning for warning in result.warnings)


@pytest.mark.slow
def test_unmatchable_photos_raise_a_clear_pose_error(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    for index in range(6):
        folder = tmp_path / "photos" / ("a" if index < 3 else "b")
        folder.mkdir(parents=True, exist_ok=True)
        pixels = (rng.random((240, 320, 3)) * 255).astype(np.uint8)
        Image.fromarray(pixels).save(folder / f"noise_{index}.png")
    capture, graph_document = ingest_folder(tmp_path / "photos", tmp_path / "ws", 320)
    with terminal_output() as terminal, pytest.raises(PoseError) as caught:
        poses.run(
            PosesConfig(threads=2),
            capture,
            graph_document,
            tmp_path / "ws" / "images",
            tmp_path / "ws" / "poses",
        )
    message = str(caught.value)
    assert isinstance(caught.value, Real2SimError)
    assert "no model" in message and "of 6 photos" in message
    assert "0 photo pairs matched" in message
    assert "overlap" in message and "--matcher exhaustive" in message
    assert str(tmp_path / "ws" / "poses" / "colmap.log") in message
    assert terminal[0] == ""
    assert not (tmp_path / "ws" / "poses" / poses.STATE_NAME).exists()


def test_too_few_photos_and_bad_options_are_refused(tmp_path: Path) -> None:
    capture = {"images": [], "edges": [], "scale": None}
    graph = nx.Graph()
    graph.add_node("a", room=None, images=[])
    graph_document = {"graph": documents.graph_to_data(graph)}
    with pytest.raises(PoseError, match="at least 2 photos"):
        poses.run(PosesConfig(), capture, graph_document, tmp_path, tmp_path / "poses")
    for bad, match in (
        (replace(PosesConfig(), matcher="fuzzy"), "--matcher"),  # type: ignore[arg-type]
        (PosesConfig(threads=0), "--threads"),
        (PosesConfig(min_shared_points=0), "--min-shared-points"),
        (PosesConfig(max_image_size=4), "--max-image-size"),
        (PosesConfig(max_edge_distance=0.0), "max_edge_distance"),
    ):
        with pytest.raises(InputError, match=match):
            poses.run(bad, capture, graph_document, tmp_path, tmp_path / "poses")


# --------------------------------------------------------------------------- conventions


def test_camera_centre_is_minus_r_transpose_t_for_a_hand_made_pose() -> None:
    # A camera turned 90 degrees about z, at cam_from_world translation (1, 2, 3).
    rotation = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    translation = np.array([1.0, 2.0, 3.0])
    centre = poses.camera_centre(rotation, translation)
    assert centre.tolist() == [-2.0, 1.0, -3.0]  # -R^T t, worked by hand

    rigid = pycolmap.Rigid3d(pycolmap.Rotation3d(rotation), translation)
    assert centre == pytest.approx(rigid.inverse().translation)
    assert centre == pytest.approx(rigid.tgt_origin_in_src())

    c2w = poses.camera_to_world(rotation, translation)
    assert c2w[:3, 3] == pytest.approx(centre)
    assert c2w @ np.array([0.0, 0.0, 1.0, 0.0]) == pytest.approx([*rotation[2], 0.0])
    world_point = np.array([0.5, -1.0, 2.0])
    in_camera = rotation @ world_point + translation
    assert (c2w @ np.append(in_camera, 1.0))[:3] == pytest.approx(world_point)

    gl = poses.opencv_to_opengl(c2w)
    assert gl[:3, 0] == pytest.approx(c2w[:3, 0])
    assert gl[:3, 1] == pytest.approx(-c2w[:3, 1]) and gl[:3, 2] == pytest.approx(-c2w[:3, 2])
    assert gl[:3, 3] == pytest.approx(centre)


def test_rotation_between_takes_the_first_direction_to_the_second() -> None:
    for source in ([0, -1, 0], [0.3, 0.2, -0.9], [0, 0, 1], [0, 0, -1], [1, 0, 0]):
        rotation = poses.rotation_between(source, [0, 0, 1])
        assert rotation @ rotation.T == pytest.approx(np.eye(3), abs=1e-12)
        assert np.linalg.det(rotation) == pytest.approx(1.0)
        unit = np.asarray(source, float) / np.linalg.norm(source)
        assert rotation @ unit == pytest.approx([0, 0, 1], abs=1e-12)


def test_estimate_up_from_upright_and_from_mixed_cameras() -> None:
    rng = np.random.default_rng(0)
    up = np.array([0.0, 0.0, 1.0])
    rotations = []
    for yaw in rng.uniform(0, 2 * math.pi, 12):
        # Cameras looking horizontally (z forward in the xy plane), upright (-y = world up).
        forward = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        down = -up
        right = np.cross(down, forward)
        rotations.append(np.array([right, down, forward]))  # rows: camera axes in world
    estimated, method = poses.estimate_up(rotations, rng.normal(size=(12, 3)))
    assert method == "camera up" and estimated == pytest.approx(up)

    # Cameras rolled all the way round their viewing axis (their ups cancel out), with centres
    # on the floor plane: the plane decides.
    rolled = []
    for index, roll in enumerate(np.linspace(0, 2 * math.pi, 12, endpoint=False)):
        forward = np.array([math.cos(index), math.sin(index), 0.0])
        side = np.cross(forward, up)
        camera_up = math.cos(roll) * up + math.sin(roll) * side
        down = -camera_up
        rolled.append(np.array([np.cross(down, forward), down, forward]))
    centres = np.column_stack([rng.uniform(-5, 5, 12), rng.uniform(-5, 5, 12), np.zeros(12)])
    estimated, method = poses.estimate_up(rolled, centres)
    assert method == "centre plane"
    assert abs(estimated[2]) == pytest.approx(1.0)


# --------------------------------------------------------------------------- the graph


def small_graph() -> nx.Graph:
    """Five nodes in a chain, as ingest makes them without a manifest."""
    graph = nx.Graph(name="lab", distance_unit="unknown")
    for node in "abcde":
        graph.add_node(node, room=None, images=[])
    for a, b in ("ab", "bc", "cd", "de"):
        graph.add_edge(a, b, distance=1.0, estimated=True)
    return graph


def test_build_pose_graph_links_by_covisibility_bridges_and_keeps_fallback_edges() -> None:
    positions = {"a": [0, 0, 0], "b": [1, 0, 0], "c": [2, 0, 0], "d": [9, 0, 0]}
    shared = {("a", "b"): 100, ("b", "c"): 5, ("c", "a"): 40, ("a", "d"): 300}
    origins = {frozenset(pair): "chain" for pair in ("ab", "bc", "cd", "de")}
    graph, warnings, limit = poses.build_pose_graph(
        small_graph(), positions, shared, origins, 15, None, "colmap"
    )
    assert limit == pytest.approx(3.0)  # 3 x the median nearest-neighbour distance (1)
    edges = {frozenset((a, b)): data for a, b, data in graph.edges(data=True)}
    assert edges[frozenset("ab")] == {
        "distance": 1.0,
        "origin": "covisibility",
        "shared_points": 100,
    }
    assert edges[frozenset("ac")]["origin"] == "covisibility"  # 40 points, 2 apart
    assert frozenset("bc") not in edges  # 5 points are not enough, and a-c already joins them
    # a-d shares 300 points but lies 9 away (> 3): not nearby. d is only reachable by a bridge,
    # the shortest one (c-d, 7), not a-d.
    assert edges[frozenset("cd")] == {
        "distance": 7.0,
        "origin": "bridge",
        "bridged": True,
        "shared_points": 0,
    }
    # e has no registered photo: it keeps its fallback edge, flagged, with a placeholder length.
    assert edges[frozenset("de")] == {
        "distance": 1.5,
        "origin": "chain",
        "unplaced_endpoint": True,
        "estimated": True,
    }
    assert "position" not in graph.nodes["e"] and graph.nodes["d"]["position"] == [9, 0, 0]
    assert nx.is_connected(graph)
    assert len(warnings) == 1 and "1 bridging edge" in warnings[0]


def test_build_pose_graph_keeps_manifest_edges_and_their_metres() -> None:
    graph = nx.Graph(name="lab")
    for node in "abc":
        graph.add_node(node, room=None, images=[])
    graph.add_edge("a", "b", distance=4.0)  # walkable distance from the manifest, in metres
    graph.add_edge("b", "c", distance=2.0)
    origins = {frozenset("ab"): "manifest", frozenset("bc"): "manifest"}
    positions = {"a": [0, 0, 0], "b": [3, 0, 0]}
    result, warnings, _ = poses.build_pose_graph(graph, positions, {}, origins, 15, None, "m")
    ab = result.edges["a", "b"]
    assert ab["distance"] == 4.0 and ab["distance_source"] == "manifest"
    assert result.edges["b", "c"] == {
        "distance": 2.0,
        "origin": "manifest",
        "unplaced_endpoint": True,
    }
    # In COLMAP units the straight line is measured instead, and metres are labelled as such.
    result, _, _ = poses.build_pose_graph(graph, positions, {}, origins, 15, None, "colmap")
    assert result.edges["a", "b"]["distance"] == 3.0
    assert result.edges["b", "c"]["distance_unit"] == "m"
    assert warnings == []


def test_an_isolated_unplaced_node_is_reported() -> None:
    graph = nx.Graph(name="lab")
    for node in "abz":
        graph.add_node(node, room=None, images=[])
    positions = {"a": [0, 0, 0], "b": [1, 0, 0]}
    result, warnings, _ = poses.build_pose_graph(
        graph, positions, {("a", "b"): 50}, {}, 15, None, "colmap"
    )
    assert result.degree("z") == 0
    assert any("2 separate parts" in w and "z" in w for w in warnings)


def test_registration_warnings_grow_louder_below_80_and_40_percent() -> None:
    graph = small_graph()
    reports = [
        {"id": "a", "registered": 9, "total": 10, "status": "ok"},
        {"id": "b", "registered": 6, "total": 10, "status": "partial"},
        {"id": "c", "registered": 3, "total": 10, "status": "poor"},
        {"id": "d", "registered": 0, "total": 10, "status": "unplaced"},
    ]
    models = [{"images": 18, "kept": True}, {"images": 4, "kept": False}]
    warnings = poses._report_warnings(reports, graph, models, 18, 40)
    by_node = {node: [w for w in warnings if w.startswith(f"node {node!r}")] for node in "abcd"}
    assert by_node["a"] == []
    assert "6 of its 10 photos (60%)" in by_node["b"][0] and "Likely" not in by_node["b"][0]
    assert "only 3 of its 10 photos (30%)" in by_node["c"][0]
    assert "Likely causes" in by_node["c"][0] and "--matcher exhaustive" in by_node["c"][0]
    assert "none of its 10 photos" in by_node["d"][0] and "d-c, d-e" in by_node["d"][0]
    assert any("2 separate models" in w and "(4 photos)" in w for w in warnings)
    assert [poses._node_report(*counts) for counts in ((8, 10), (4, 10), (3, 10), (0, 3))] == [
        "ok",
        "partial",
        "poor",
        "unplaced",
    ]


def test_min_model_size_grows_with_the_capture() -> None:
    assert [poses.min_model_size(n) for n in (2, 17, 50, 100, 500)] == [3, 3, 5, 10, 10]


def test_colmap_log_redirect_restores_glog_flags(tmp_path: Path) -> None:
    glog = pycolmap.logging
    before = (glog.alsologtostderr, glog.stderrthreshold, glog.logtostderr)
    with terminal_output() as terminal:
        with poses._colmap_log(tmp_path / "colmap.log"):
            assert glog.alsologtostderr is False
            glog.warning("a message for the file only")
        assert (glog.alsologtostderr, glog.stderrthreshold, glog.logtostderr) == before
    assert terminal[0] == ""
    assert "a message for the file only" in (tmp_path / "colmap.log").read_text()
    assert list(tmp_path.iterdir()) == [tmp_path / "colmap.log"]


def test_focal_prior_from_exif_35mm() -> None:
    record = {
        "path": "hall/a.jpg",
        "working_width": 1600,
        "working_height": 1200,
        "exif": {"make": "Apple", "model": "iPhone 12", "focal_length_35mm": 26},
    }
    photos = [
        poses._Photo("hall/a.jpg", "hall", record, "00001-a.jpg", poses._group_label(record, m))
        for m in ("per-camera-model",)
    ]
    groups, warnings = poses._camera_groups(photos)
    (group,) = groups.values()
    assert group.label == "Apple iPhone 12 26 mm 1600x1200"
    # 26 mm on the 43.27 mm film diagonal, for a 2000 px image diagonal.
    assert group.focal_prior is not None
    assert group.focal_prior["focal_px"] == pytest.approx(26 * 2000 / math.hypot(36, 24), 1e-3)
    assert warnings == []
