"""The three mappers of pose recovery (incremental, global, hierarchical) on real photos.

Every other fox photo (25 of ../shared/data/fox), ingested at 320 px long side into five nodes
of five photos, goes through ``poses.run`` with each mapper in turn in one work folder: the
first run extracts and matches, the next two reuse those features and matches and only map
(about 20 s in all on two cores). The known poses in transforms.json say where the cameras
were. The command line is run as a real ``python -m real2sim`` process.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
import pytest
from test_poses import ingest_folder, known_centres, terminal_output, umeyama

from real2sim import documents, poses
from real2sim import workspace as workspaces
from real2sim.errors import InputError, PoseError
from real2sim.poses import PosesConfig
from real2sim.poses.colmap import STATE_NAME, read_model

SIZE = 320
MAPPERS = ("incremental", "global", "hierarchical")


@dataclass
class MapperRun:
    result: poses.PosesResult
    config: PosesConfig
    capture: dict[str, Any]
    graph_document: dict[str, Any]
    phases: list[str]
    terminal: str
    state: dict[str, Any]


def fox_photos(fox_dir: Path, target: Path) -> Path:
    """Every other fox photo, five consecutive ones per node folder n1 ... n5."""
    names = sorted(path.name for path in (fox_dir / "images").glob("*.jpg"))[::2]
    assert len(names) == 25, f"expected 50 fox photos in {fox_dir / 'images'}"
    for index, name in enumerate(names):
        folder = target / f"n{1 + index // 5}"
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copy2(fox_dir / "images" / name, folder / name)
    return target


@pytest.fixture(scope="module")
def workspace(fox_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("mappers")


RUNS = (
    ("incremental", "auto"),
    ("global", "per-folder"),
    ("hierarchical", "auto"),
    ("global", "auto"),
)
"""The runs, in this order in one work folder: the second and third reuse the first's features
(a camera per node folder); the last groups the photos by camera, so it extracts again."""


def run_name(mapper: str, camera_mode: str) -> str:
    return mapper if camera_mode == "auto" else f"{mapper} {camera_mode}"


@pytest.fixture(scope="module")
def mapper_runs(fox_dir: Path, workspace: Path) -> dict[str, MapperRun]:
    capture, graph_document = ingest_folder(
        fox_photos(fox_dir, workspace / "photos"), workspace, SIZE
    )
    runs = {}
    for mapper, camera_mode in RUNS:
        config = PosesConfig(
            mapper=mapper,  # type: ignore[arg-type]
            camera_mode=camera_mode,  # type: ignore[arg-type]
            max_image_size=SIZE,
            # One thread makes the global model repeatable.
            threads=1 if mapper == "global" else 2,
        )
        phases: list[str] = []
        with terminal_output() as terminal:
            result = poses.run(
                config,
                capture,
                graph_document,
                workspace / "images",
                workspace / "poses",
                phase=phases.append,
            )
        state = json.loads((workspace / "poses" / poses.STATE_NAME).read_text())
        runs[run_name(mapper, camera_mode)] = MapperRun(
            result, config, capture, graph_document, phases, terminal[0], state
        )
    return runs


def shape(value: Any) -> Any:
    """The structure of a document: its keys all the way down, a list of objects as the merged
    shape of its items (any other list is just a list: warnings may be there or not), and the
    kind of each value."""
    if isinstance(value, dict):
        return {key: shape(item) for key, item in value.items()}
    if isinstance(value, list):
        merged: dict[str, Any] = {}
        for item in value:
            if isinstance(item, dict):
                merged.update(shape(item))
        return [merged] if merged else "list"
    if isinstance(value, bool) or value is None:
        return type(value).__name__
    return "number" if isinstance(value, int | float) else type(value).__name__


@pytest.mark.slow
@pytest.mark.parametrize("mapper", MAPPERS)
def test_each_mapper_registers_the_fox_photos_near_their_known_poses(
    mapper_runs: dict[str, MapperRun], fox_dir: Path, mapper: str
) -> None:
    run = mapper_runs[mapper]
    result = run.result
    registered = [entry for entry in result.poses["images"] if entry["registered"]]
    assert len(registered) >= 0.9 * 25, (mapper, result.poses["nodes"], result.warnings)

    known = known_centres(fox_dir)
    recovered = np.array([entry["centre"] for entry in registered])
    truth = np.array([known[Path(entry["path"]).name] for entry in registered])
    scale, rotation, translation = umeyama(recovered, truth)
    aligned = scale * recovered @ rotation.T + translation
    rmse = float(np.sqrt(((aligned - truth) ** 2).sum(axis=1).mean()))
    span = max(math.dist(a, b) for a in truth for b in truth)
    assert rmse < 0.01 * span, f"{mapper}: RMSE {rmse:.4f} vs 1% of {span:.3f}"

    # Which mapper made the model is written down, and the graph is a usable scene graph.
    assert result.poses["model"]["mapper"] == mapper
    document = poses.poses_document(result, run.config)
    assert document["params"]["mapper"] == mapper
    assert result.graph_data["graph"]["pose_recovery"]["mapper"] == mapper
    graph = documents.graph_from_data(result.graph_data)
    assert all(len(graph.nodes[node]["position"]) == 3 for node in graph)
    assert nx.is_connected(graph)
    assert run.terminal == ""
    # The fox photos carry no EXIF focal length: with the camera mode auto the global mapper
    # shares one camera among them. That was right here (320 px) and a quarter of the scene
    # off at 1600 px, so a global run without priors always says to check its model.
    unsure = [w for w in result.warnings if "focal-length prior" in w]
    if mapper == "global":
        (warning,) = unsure
        assert "1 camera(s) have no focal-length prior" in warning, warning
        assert "a quarter of the scene off" in warning and "show --points" in warning
    else:
        assert not unsure, result.warnings
    cameras = result.poses["cameras"]
    assert len(cameras) == (1 if mapper == "global" else 5), cameras
    used = "per-camera-model" if mapper == "global" else "per-folder"
    assert document["params"]["camera_mode"] == used


@pytest.mark.slow
def test_global_mapping_with_a_camera_per_node_warns_of_its_focal_lengths(
    mapper_runs: dict[str, MapperRun],
) -> None:
    result = mapper_runs["global per-folder"].result
    (unsure,) = [w for w in result.warnings if "focal-length prior" in w]
    assert "5 camera(s) have no focal-length prior" in unsure and "only 5 photos" in unsure
    assert "--camera-mode auto or single" in unsure
    # It used the five cameras it was asked for.
    assert len(result.poses["cameras"]) == 5


@pytest.mark.slow
def test_every_mapper_gives_a_poses_document_of_the_same_shape(
    mapper_runs: dict[str, MapperRun],
) -> None:
    made = {
        mapper: poses.poses_document(run.result, run.config) for mapper, run in mapper_runs.items()
    }
    for document in made.values():
        documents.validate_document(document)
    shapes = {mapper: shape(document) for mapper, document in made.items()}
    # Camera mode auto gives global one camera for the phone, the others one per node.
    assert shapes["global per-folder"] == shapes["incremental"]
    assert shapes["hierarchical"] == shapes["incremental"]
    one_camera = {key: value for key, value in shapes["global"].items() if key != "cameras"}
    assert one_camera == {
        key: value for key, value in shapes["incremental"].items() if key != "cameras"
    }
    assert shapes["global"]["cameras"] == {"1": shapes["incremental"]["cameras"]["1"]}
    graphs = {mapper: shape(run.result.graph_data) for mapper, run in mapper_runs.items()}
    assert len(set(map(str, graphs.values()))) == 1


@pytest.mark.slow
def test_another_mapper_only_maps_again(mapper_runs: dict[str, MapperRun], workspace: Path) -> None:
    first = mapper_runs["incremental"]
    assert first.phases == [
        "extracting features",
        "matching (exhaustive)",
        "mapping (incremental)",
        "building the graph",
    ]
    for name, mapper in (("global per-folder", "global"), ("hierarchical", "hierarchical")):
        run = mapper_runs[name]
        assert run.phases == [
            "reusing the features and matches of the last run",
            f"mapping ({mapper})",
            "building the graph",
        ]
        assert "features" not in run.result.timings and "matching" not in run.result.timings
        assert run.result.timings["mapping"] > 0 and not run.result.reused
        # The feature counts come from the same database.
        assert run.state["features"] == first.state["features"]
    # Global with the camera mode auto shares one camera: that is another database.
    assert mapper_runs["global"].phases[:2] == ["extracting features", "matching (exhaustive)"]
    keys = {run.state["key"] for run in mapper_runs.values()}
    assert len(keys) == 4
    # Global mapping calibrates a copy of the database, which is gone afterwards.
    assert not (workspace / "poses" / "database-calibrated.db").exists()


@pytest.mark.slow
def test_a_damaged_reused_database_fails_naming_the_mapper(
    mapper_runs: dict[str, MapperRun], workspace: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "ws"
    shutil.copytree(workspace, copy, symlinks=True)
    (copy / "poses" / poses.DATABASE_NAME).write_bytes(b"not a database")
    # The last run was global's: without its recorded state it maps again on its database.
    (copy / "poses" / STATE_NAME).unlink()
    run = mapper_runs["global"]
    with pytest.raises(PoseError) as caught:
        poses.run(
            run.config,
            run.capture,
            run.graph_document,
            copy / "images",
            copy / "poses",
        )
    message = str(caught.value)
    assert "pycolmap failed (global mapper)" in message
    assert "--force" in message and "--mapper incremental" in message
    assert str(copy / "poses" / "colmap.log") in message


def test_a_mapper_that_is_not_one_is_refused(tmp_path: Path) -> None:
    capture = {"images": [], "edges": [], "scale": None}
    graph_document = {"graph": documents.graph_to_data(nx.Graph())}
    bad = replace(PosesConfig(), mapper="glomap")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="--mapper: 'glomap' is not a mapper; use one of"):
        poses.run(bad, capture, graph_document, tmp_path, tmp_path / "poses")

    for command in ("poses", "build"):
        photos = [tmp_path] if command == "build" else []
        completed = real2sim(tmp_path, command, *photos, "--mapper", "glomap")
        assert completed.returncode == 1, completed.stderr
        assert "error: --mapper: 'glomap'; use incremental, global or hierarchical." in (
            completed.stderr
        )
        assert "Traceback" not in completed.stderr


def test_messages_say_which_mapper_ran_and_what_to_try() -> None:
    graph = nx.Graph()
    graph.add_node("a")
    reports = [{"id": "a", "registered": 3, "total": 10, "status": "poor"}]
    models = [{"images": 3, "kept": True}]
    for mapper, other in (("global", "incremental"), ("incremental", "global")):
        warnings = poses._report_warnings(reports, graph, models, 3, 10, mapper)
        (overall,) = [w for w in warnings if w.startswith("only 3 of 10 photos")]
        assert f"Mapper used: {mapper}." in overall and f"--mapper {other}" in overall

    photos = [poses._Photo(f"a/{i}.jpg", "a", {}, f"0000{i}-{i}.jpg", "g") for i in range(3)]
    features = {photo.colmap_name: 500 for photo in photos}
    log = Path("colmap.log")
    message = poses._no_model_message(photos, features, 2, log, "hierarchical")
    assert "Mapper used: hierarchical." in message and "--mapper incremental" in message
    # With no pair matched, no mapper could start: the advice is about the photos only.
    assert "Mapper used" not in poses._no_model_message(photos, features, 0, log, "global")


@pytest.mark.slow
def test_the_command_line_switches_mappers_and_the_same_mapper_is_work_free(
    fox_dir: Path, tmp_path: Path
) -> None:
    photos = fox_photos(fox_dir, tmp_path / "fox")
    build = ["build", photos, "--max-size", SIZE, "--poses", "--mapper", "global", "--episodes", 2]
    built = poses_entry(real2sim(tmp_path, *build, "--json"))
    assert built["status"] == "done" and built["figures"]["mapper"] == "global", built
    assert poses_entry(real2sim(tmp_path, *build, "--json"))["status"] == "unchanged"

    # The same graph revision placed again with another mapper is a new run.
    found = workspaces.discover(photos / ".real2sim")
    placed = found.head()
    assert placed is not None and placed.stage == "poses" and placed.parent is not None
    command = ["poses", placed.parent, "--workspace", found.root, "--mapper", "incremental"]
    switched = poses_entry(real2sim(tmp_path, *command, "--json"))
    assert switched["status"] == "done" and switched["figures"]["mapper"] == "incremental"
    found = workspaces.discover(found.root)  # read again: the index has grown
    head = found.head()
    assert head is not None and head.id != placed.id
    poses_file = found.output_in_chain(head, "poses")
    assert poses_file is not None
    document = documents.read_document(poses_file, expected="poses")
    assert document["params"]["mapper"] == "incremental"
    assert document["model"]["mapper"] == "incremental"
    assert poses_entry(real2sim(tmp_path, *command, "--json"))["status"] == "unchanged"

    # Back to global: the recorded run is reused, and the model it names is still its own
    # (one model folder for every mapper used to hold the incremental one by then).
    back = ["poses", placed.parent, "--workspace", found.root, "--mapper", "global"]
    assert poses_entry(real2sim(tmp_path, *back, "--json"))["status"] == "unchanged"
    first_file = found.output_in_chain(placed, "poses")
    assert first_file is not None
    for path in (first_file, poses_file):
        placed_by = documents.read_document(path, expected="poses")["model"]
        model = read_model(found.root / "colmap" / placed_by["path"])
        assert int(model.num_points3D()) == placed_by["points"], placed_by["mapper"]
        assert len(model.reg_image_ids()) == placed_by["images"], placed_by["mapper"]


def real2sim(cwd: Path, *arguments: Any) -> subprocess.CompletedProcess[str]:
    environment = {**os.environ, "REAL2SIM_MODEL": "none"}
    environment.pop("REAL2SIM_WORKSPACE", None)
    return subprocess.run(
        [sys.executable, "-m", "real2sim", *map(str, arguments)],
        cwd=cwd,
        env=environment,
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )


def poses_entry(completed: subprocess.CompletedProcess[str]) -> dict[str, Any]:
    """The poses stage of a successful ``--json`` run."""
    assert completed.returncode == 0, completed.stderr
    (entry,) = [e for e in json.loads(completed.stdout)["stages"] if e["stage"] == "poses"]
    return entry
