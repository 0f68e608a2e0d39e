"""Photo folders and workspace checks shared by the build and workspace tests.

Captures are made for real in tmp_path: the bundled example copied, the real TUM frames copied
into node folders or a flat folder with a manifest, or noise JPEGs generated with a fixed seed.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image
from typer.testing import CliRunner

from real2sim.cli import app

REPO = Path(__file__).resolve().parent.parent
LAB_EXAMPLE = REPO / "examples" / "lab_photos"
WORKSPACE = ".real2sim"

# No workspace comes from the caller's environment: workspaces are found from the current
# folder. The detector is off (REAL2SIM_MODEL=none, set for every test in conftest.py), so the
# tag stage is skipped unless a test names a model.
UNSET_VARIABLES = ("REAL2SIM_WORKSPACE",)

# The TUM frames split into four locations; three names say their room, the corridor's does not.
TUM_FOLDERS = {
    "office": range(0, 5),
    "kitchen": range(5, 9),
    "bathroom": range(9, 13),
    "corridor": range(13, 17),
}

TUM_MANIFEST = textwrap.dedent(
    """\
    # four locations photographed into one folder, with measured walkable links
    nodes:
      desk: {images: ["desk_*.png"], room: Office}
      sink: {images: ["sink_*.png"], room: Kitchen}
      shower: {images: ["shower_*.png"], room: bathroom}
      hall: {images: ["hall_*.png"]}
    edges:
      - {source: desk, target: hall, distance: 3.5}
      - {source: hall, target: sink, distance: 2.0}
      - {source: hall, target: shower, distance: 4.25}
    """
)


# --------------------------------------------------------------------------- the command line


def invoke(*args: Any) -> Any:
    """``real2sim ARGS`` in this process (stdout and stderr kept apart)."""
    return CliRunner().invoke(app, [str(arg) for arg in args])


def assert_ok(result: Any) -> None:
    assert result.exit_code == 0, result.output
    assert "error:" not in result.stderr, result.stderr


def build_json(*args: Any) -> dict[str, Any]:
    """``real2sim build ARGS --json``, which must succeed; its summary."""
    result = invoke("build", *args, "--json")
    assert_ok(result)
    return json.loads(result.stdout)


def stage(summary: dict[str, Any], name: str) -> dict[str, Any]:
    (found,) = [entry for entry in summary["stages"] if entry["stage"] == name]
    return found


# --------------------------------------------------------------------------- captures


def copy_lab(dest: Path) -> Path:
    """The bundled example (7 folders, 14 JPEGs, capture.yaml) at ``dest``; copy2 keeps mtimes."""
    return Path(shutil.copytree(LAB_EXAMPLE, dest))


def tum_frames(tum_dir: Path) -> list[Path]:
    frames = sorted(tum_dir.glob("*.png"))
    assert len(frames) == 17, f"expected the 17 TUM frames in {tum_dir}"
    return frames


def tum_folders(tum_dir: Path, dest: Path) -> Path:
    """The real frames in one folder per location (layout A)."""
    frames = tum_frames(tum_dir)
    for folder, indices in TUM_FOLDERS.items():
        (dest / folder).mkdir(parents=True)
        for index in indices:
            shutil.copy2(frames[index], dest / folder / frames[index].name)
    return dest


def tum_flat_with_manifest(tum_dir: Path, dest: Path) -> Path:
    """The real frames in one flat folder, assigned to nodes by capture.yaml (layout B)."""
    dest.mkdir(parents=True)
    for index, frame in enumerate(tum_frames(tum_dir)):
        group = ("desk", "sink", "shower", "hall")[min(index // 4, 3)]
        shutil.copy2(frame, dest / f"{group}_{index:02d}.png")
    (dest / "capture.yaml").write_text(TUM_MANIFEST, encoding="utf-8")
    return dest


def make_jpeg(path: Path, seed: int, size: tuple[int, int] = (160, 120)) -> Path:
    """A distinct noise JPEG: no two seeds give the same bytes."""
    rng = np.random.default_rng(seed)
    pixels = (rng.random((size[1], size[0], 3)) * 255).astype(np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(pixels).save(path, quality=90)
    return path


def generated_capture(dest: Path, count: int, nodes: int = 6) -> Path:
    """``count`` noise JPEGs spread over ``nodes`` folders whose names give a room."""
    rooms = ("office", "kitchen", "bathroom", "lounge", "bedroom", "dining")
    for index in range(count):
        folder = f"{rooms[index % nodes % len(rooms)]}_{index % nodes}"
        make_jpeg(dest / folder / f"img_{index:04d}.jpg", seed=index)
    return dest


# --------------------------------------------------------------------------- snapshots


def originals(photos: Path) -> dict[str, tuple[str, int]]:
    """sha256 and mtime of every file of the capture outside its workspace."""
    found = {}
    for path in sorted(photos.rglob("*")):
        if path.is_file() and WORKSPACE not in path.relative_to(photos).parts:
            found[path.relative_to(photos).as_posix()] = (
                hashlib.sha256(path.read_bytes()).hexdigest(),
                path.stat().st_mtime_ns,
            )
    assert found, f"no files in {photos}"
    return found


def snapshot(root: Path) -> dict[str, tuple[bytes, int, int]]:
    """Bytes, mtime and inode of every file below ``root``: a rewrite changes one of them, even
    an atomic replace with the same bytes (new inode)."""
    return {
        path.relative_to(root).as_posix(): (
            path.read_bytes(),
            path.stat().st_mtime_ns,
            path.stat().st_ino,
        )
        for path in sorted(root.rglob("*"))
        if path.is_file()
    }


def documents_of(workspace: Path) -> dict[str, bytes]:
    """The bytes of every JSON document of a workspace (index, capture, revisions, DOMs)."""
    return {
        path.relative_to(workspace).as_posix(): path.read_bytes()
        for path in sorted(workspace.rglob("*.json"))
    }


def index_of(workspace: Path) -> dict[str, Any]:
    return json.loads((workspace / "workspace.json").read_text(encoding="utf-8"))
