"""Hostile inputs to ingestion (issue 12): bad names, deep images, damaged working copies,
links out of the photo folder, file-system errors, and a big graph for ``show``.

Each case makes real files in tmp_path; command-line cases run ``python -m real2sim`` as a
subprocess. Permission cases drop the capabilities that let root ignore permissions (with
``setpriv``), so they run for root as for anyone else.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
import pytest
from PIL import Image

from real2sim import documents, ingest, show
from real2sim.ingest import IngestConfig

# Neither a workspace nor a detection model comes from the caller's environment.
UNSET_VARIABLES = ("REAL2SIM_WORKSPACE", "REAL2SIM_MODEL")
# Capabilities that let root read and write whatever the permissions say.
OVERRIDES = "-dac_override,-dac_read_search"


# --------------------------------------------------------------------------- helpers


def make_image(path: Path, seed: int, size: tuple[int, int] = (160, 120), **save: Any) -> Path:
    """A distinct noise image (no two seeds give the same bytes), in the format of the suffix."""
    rng = np.random.default_rng(seed)
    pixels = (rng.random((size[1], size[0], 3)) * 255).astype(np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(pixels).save(path, **save)
    return path


def real2sim(*args: Any, cwd: Path, bound: bool = False) -> subprocess.CompletedProcess[str]:
    """``python -m real2sim ARGS`` in ``cwd``; ``bound``: as a process that file permissions
    bind (root without the capabilities that override them)."""
    env = {key: value for key, value in os.environ.items() if key not in UNSET_VARIABLES}
    command = [sys.executable, "-m", "real2sim", *map(str, args)]
    if bound and os.geteuid() == 0:
        setpriv = shutil.which("setpriv")
        if setpriv is None:
            pytest.skip("running as root without setpriv, so permissions cannot bind the run")
        command = [setpriv, f"--bounding-set={OVERRIDES}", "--", *command]
    return subprocess.run(
        command, cwd=cwd, env=env, capture_output=True, text=True, timeout=300, check=False
    )


def assert_one_line_error(result: subprocess.CompletedProcess[str], *named: str) -> str:
    """The run failed with exit 1 and one ``error:`` line naming ``named``; that line."""
    assert result.returncode == 1, result.stderr
    assert "internal error" not in result.stderr and "Traceback" not in result.stderr
    (line,) = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    for name in named:
        assert name in line, line
    return line


def capture_of(photos: Path) -> dict[str, Any]:
    """The workspace's capture document, read and validated."""
    return documents.read_document(photos / ".real2sim" / "capture.json", "capture")


def rejections(capture: dict[str, Any]) -> dict[str, tuple[str, str]]:
    return {entry["path"]: (entry["reason"], entry["detail"]) for entry in capture["rejected"]}


def working_copy(photos: Path, capture: dict[str, Any], path: str) -> Path:
    (record,) = [record for record in capture["images"] if record["path"] == path]
    return photos / ".real2sim" / "images" / record["working_copy"]


# --------------------------------------------------------------------------- names


def test_a_control_character_in_a_name_rejects_that_file_or_folder_only(tmp_path: Path) -> None:
    photos = tmp_path / "photos"
    make_image(photos / "desk" / "ok.jpg", seed=1)
    make_image(photos / "desk" / "bad\nname.jpg", seed=2)
    make_image(photos / "desk" / "colour\x1b[31m.jpg", seed=3)
    make_image(photos / "sofa\nbed" / "x.jpg", seed=4)
    make_image(photos / "kitchen" / "tab\there.jpg", seed=5)
    make_image(photos / "kitchen" / "y.jpg", seed=6)

    result = real2sim("ingest", photos, cwd=tmp_path)

    assert result.returncode == 0, result.stderr
    capture = capture_of(photos)  # validates: every recorded path is one line
    assert [node["id"] for node in capture["nodes"]] == ["desk", "kitchen"]
    assert [image["path"] for image in capture["images"]] == ["desk/ok.jpg", "kitchen/y.jpg"]
    found = rejections(capture)
    assert set(found) == {
        "desk/bad\\nname.jpg",
        "desk/colour\\x1b[31m.jpg",
        "kitchen/tab\\there.jpg",
        "sofa\\nbed",
    }
    assert found["desk/bad\\nname.jpg"] == (
        "unreadable",
        "its name holds a control character (\\n); rename it",
    )
    assert all(reason == "unreadable" for reason, _ in found.values())
    # The warnings show each name on one line, with the escape.
    assert "desk/bad\\nname.jpg: rejected (unreadable)" in result.stderr
    assert "\x1b" not in result.stderr


def test_a_control_character_in_a_name_the_manifest_matches(tmp_path: Path) -> None:
    photos = tmp_path / "photos"
    make_image(photos / "a.jpg", seed=1)
    make_image(photos / "b\nc.jpg", seed=2)
    make_image(photos / "extra" / "d.jpg", seed=3)
    make_image(photos / "extra" / "e\u2028f.jpg", seed=4)
    make_image(photos / "odd\rfolder" / "g.jpg", seed=5)
    (photos / "capture.yaml").write_text(
        'nodes:\n  desk: {images: ["*.jpg"]}\n  sofa: {images: ["extra/", "odd*/*.jpg"]}\n',
        encoding="utf-8",
    )

    result = ingest.run(IngestConfig(photos, tmp_path / "work"))

    documents.validate_document(result.document)
    assert [image["path"] for image in result.document["images"]] == ["a.jpg", "extra/d.jpg"]
    assert {path: reason for path, (reason, _) in rejections(result.document).items()} == {
        "b\\nc.jpg": "unreadable",
        "extra/e\\u2028f.jpg": "unreadable",
        "odd\\rfolder/g.jpg": "unreadable",
    }


def test_a_capture_of_only_bad_names_fails_in_one_line_and_leaves_no_workspace(
    tmp_path: Path,
) -> None:
    photos = tmp_path / "photos"
    make_image(photos / "desk" / "bad\nname.jpg", seed=1)

    result = real2sim("ingest", photos, cwd=tmp_path)

    line = assert_one_line_error(result, "no usable image", "1 unreadable")
    assert "\n" not in line
    assert not (photos / ".real2sim").exists()


# --------------------------------------------------------------------------- deep pixels


def pattern(width: int = 256, height: int = 192) -> np.ndarray:
    """0..1: a left-to-right ramp with a checkerboard on it (structure to find again)."""
    rows, columns = np.mgrid[0:height, 0:width]
    return (columns / (width - 1)) * 0.7 + ((rows // 16 + columns // 16) % 2) * 0.3


DEEP_IMAGES = {
    # mode: (pixels from the 0..1 pattern, the 8-bit picture expected before any resize)
    "F": (lambda p: p.astype(np.float32) * 3.5 - 1.0, lambda p: p * 255),
    "I": (lambda p: (p * 2_000_000_000).astype(np.int32), lambda p: p * 255),
    "I;16": (lambda p: (p * 65535).astype(np.uint16), lambda p: p * 255),
}


@pytest.mark.parametrize("max_size", [1600, 40])
@pytest.mark.parametrize("mode", sorted(DEEP_IMAGES))
def test_float_and_deep_tiffs_give_working_copies_that_keep_the_picture(
    tmp_path: Path, mode: str, max_size: int
) -> None:
    photos = tmp_path / "photos"
    (photos / "lab").mkdir(parents=True)
    pixels, expected = DEEP_IMAGES[mode]
    source = pattern()
    Image.fromarray(pixels(source)).save(photos / "lab" / "deep.tif")
    assert Image.open(photos / "lab" / "deep.tif").mode == mode

    result = ingest.run(IngestConfig(photos, tmp_path / "work", max_size=max_size))

    assert result.document["rejected"] == []
    (record,) = result.document["images"]
    copy = np.asarray(Image.open(tmp_path / "work" / record["working_copy"]).convert("L"))
    reference = Image.fromarray(expected(source).astype(np.float32), "F")
    reference = np.asarray(reference.resize((copy.shape[1], copy.shape[0]), Image.LANCZOS))
    assert copy.max() >= 200, "not black"
    assert (copy == 255).mean() < 0.1, "not saturated"
    assert np.corrcoef(copy.ravel(), reference.ravel())[0, 1] > 0.98, "the picture is kept"
    if max_size == 1600:
        assert np.abs(copy - reference).mean() < 3


def test_a_float_tiff_with_nan_and_infinity(tmp_path: Path) -> None:
    photos = tmp_path / "photos"
    (photos / "lab").mkdir(parents=True)
    values = pattern().astype(np.float32)
    values[0, :4] = [np.nan, np.inf, -np.inf, np.nan]
    Image.fromarray(values).save(photos / "lab" / "odd.tif")

    result = ingest.run(IngestConfig(photos, tmp_path / "work"))

    (record,) = result.document["images"]
    copy = np.asarray(Image.open(tmp_path / "work" / record["working_copy"]).convert("L"))
    assert copy.max() >= 250 and copy[1:].min() <= 5
    assert np.corrcoef(copy[1:].ravel(), pattern()[1:].ravel())[0, 1] > 0.98


# --------------------------------------------------------------------------- working copies


def damaged_capture(tmp_path: Path) -> tuple[Path, dict[str, Any], dict[str, bytes]]:
    """A built capture (rooms in the names) whose three working copies were then damaged: the
    re-encoded copy of a big JPEG cut short, the re-encoded copy of a big PNG with alpha and
    the copy of a small PNG (its own bytes) changed inside. Also returns the copies' bytes as
    they were made."""
    photos = tmp_path / "photos"
    make_image(photos / "kitchen" / "big.jpg", seed=1, size=(2400, 1600), quality=90)
    rng = np.random.default_rng(2)
    alpha = (rng.random((1800, 1000, 4)) * 255).astype(np.uint8)
    Image.fromarray(alpha, "RGBA").save(photos / "kitchen" / "alpha.png")
    make_image(photos / "office" / "small.png", seed=3)
    result = real2sim("ingest", photos, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    capture = capture_of(photos)
    made = {
        path: working_copy(photos, capture, path).read_bytes()
        for path in ("kitchen/alpha.png", "kitchen/big.jpg", "office/small.png")
    }
    big = working_copy(photos, capture, "kitchen/big.jpg")
    big.write_bytes(made["kitchen/big.jpg"][: len(made["kitchen/big.jpg"]) // 2])
    for path in ("kitchen/alpha.png", "office/small.png"):
        changed = bytearray(made[path])
        middle = len(changed) // 2
        changed[middle : middle + 100] = bytes(100)
        working_copy(photos, capture, path).write_bytes(bytes(changed))
    return photos, capture, made


def test_a_damaged_working_copy_is_made_again_by_build_force(tmp_path: Path) -> None:
    photos, capture, made = damaged_capture(tmp_path)

    result = real2sim("build", photos, "--force", cwd=tmp_path)

    assert result.returncode == 0, result.stderr
    for path, data in made.items():
        assert working_copy(photos, capture, path).read_bytes() == data, path
        assert f"{path}: its working copy" in result.stderr, result.stderr
    assert capture_of(photos)["images"] == capture["images"]


def test_a_damaged_working_copy_is_made_again_when_ingest_runs_again(tmp_path: Path) -> None:
    photos, capture, made = damaged_capture(tmp_path)
    make_image(photos / "office" / "new.jpg", seed=3)  # something changed: ingest runs

    result = real2sim("ingest", photos, "--json", cwd=tmp_path)

    assert result.returncode == 0, result.stderr
    for path, data in made.items():
        assert working_copy(photos, capture, path).read_bytes() == data, path
    summary = json.loads(result.stdout)
    (stage,) = [entry for entry in summary["stages"] if entry["stage"] == "ingest"]
    assert stage["figures"]["decoded"] == 4, "the new photo and the three damaged ones"
    # And a run with nothing damaged reads only what changed.
    make_image(photos / "office" / "newer.jpg", seed=4)
    again = json.loads(real2sim("ingest", photos, "--json", cwd=tmp_path).stdout)
    (stage,) = [entry for entry in again["stages"] if entry["stage"] == "ingest"]
    assert stage["figures"]["decoded"] == 1


# --------------------------------------------------------------------------- escapes


def test_a_link_out_of_the_photo_folder_is_rejected_even_when_the_manifest_lists_it(
    tmp_path: Path,
) -> None:
    outside = tmp_path / "private"
    secret = make_image(outside / "secret.jpg", seed=1)
    make_image(outside / "album" / "other.jpg", seed=2)
    make_image(outside / "globbed.png", seed=3)
    photos = tmp_path / "photos"
    make_image(photos / "a.jpg", seed=4)
    os.symlink(secret, photos / "link.jpg")
    os.symlink(outside / "album", photos / "linked")
    os.symlink(outside / "globbed.png", photos / "glob_link.png")
    (photos / "capture.yaml").write_text(
        'nodes:\n  desk: {images: ["a.jpg", "link.jpg", "*.png"]}\n  sofa: {images: ["linked/"]}\n',
        encoding="utf-8",
    )
    (tmp_path / "photos_link").symlink_to(photos)  # the folder itself may be reached by a link

    result = real2sim("ingest", tmp_path / "photos_link", cwd=tmp_path)

    assert result.returncode == 0, result.stderr
    capture = capture_of(photos)
    assert [image["path"] for image in capture["images"]] == ["a.jpg"]
    found = rejections(capture)
    assert found.pop(None)[0] == "empty node folder"  # sofa: its only folder leads out
    assert set(found) == {"glob_link.png", "link.jpg", "linked"}
    for reason, detail in found.values():
        assert reason == "unreadable"
        assert "outside the photo folder" in detail and str(outside) in detail
    secret_sha = hashlib.sha256(secret.read_bytes()).hexdigest()
    assert not list((photos / ".real2sim" / "images").rglob(f"{secret_sha}*"))


# --------------------------------------------------------------------------- file-system errors


def test_photos_the_run_cannot_read_are_rejected_naming_them(tmp_path: Path) -> None:
    photos = tmp_path / "photos"
    make_image(photos / "kitchen" / "a.jpg", seed=1)
    make_image(photos / "kitchen" / "locked.jpg", seed=2).chmod(0)
    make_image(photos / "shut" / "b.jpg", seed=3)
    (photos / "shut").chmod(0)
    deep = photos / "office"  # a path longer than the system allows (PATH_MAX)
    deep.mkdir()
    folder = os.open(deep, os.O_RDONLY)
    try:
        for level in range(20):
            name = f"{level:02d}" + "x" * 240
            os.mkdir(name, dir_fd=folder)
            inner = os.open(name, os.O_RDONLY, dir_fd=folder)
            os.close(folder)
            folder = inner
        with os.fdopen(os.open("c.jpg", os.O_WRONLY | os.O_CREAT, 0o644, dir_fd=folder), "wb") as f:
            f.write((photos / "kitchen" / "a.jpg").read_bytes())
    finally:
        os.close(folder)

    try:
        result = real2sim("ingest", photos, cwd=tmp_path, bound=True)
    finally:
        (photos / "shut").chmod(0o755)
    assert result.returncode == 0, result.stderr
    found = rejections(capture_of(photos))
    assert found["kitchen/locked.jpg"] == ("unreadable", "cannot read it: Permission denied")
    assert found["shut"] == ("unreadable", "cannot list the folder: Permission denied")
    (too_long,) = [path for path in found if path.startswith("office/")]
    assert found[too_long] == ("unreadable", "cannot list the folder: File name too long")


def test_a_photo_folder_that_cannot_be_searched_gives_one_line_naming_it(tmp_path: Path) -> None:
    photos = tmp_path / "photos"
    make_image(photos / "kitchen" / "a.jpg", seed=1)
    photos.chmod(0o644)  # its names can be listed, but nothing in it opened
    try:
        result = real2sim(
            "ingest", photos, "--workspace", tmp_path / "ws", cwd=tmp_path, bound=True
        )
    finally:
        photos.chmod(0o755)
    assert "Permission denied" in assert_one_line_error(result, str(photos))


def test_working_copies_that_cannot_be_written_give_one_line_naming_the_path(
    tmp_path: Path,
) -> None:
    photos = tmp_path / "photos"
    make_image(photos / "kitchen" / "a.jpg", seed=1)
    assert real2sim("ingest", photos, cwd=tmp_path).returncode == 0
    images = photos / ".real2sim" / "images"
    make_image(photos / "kitchen" / "new.jpg", seed=2)
    images.chmod(0o555)
    try:
        result = real2sim("ingest", photos, cwd=tmp_path, bound=True)
    finally:
        images.chmod(0o755)
    assert "Permission denied" in assert_one_line_error(result, str(images), "working copy")
    # A file where the working copies' folder should be.
    shutil.rmtree(images)
    images.write_bytes(b"not a folder")
    result = real2sim("ingest", photos, cwd=tmp_path)
    assert_one_line_error(result, str(images), "cannot write a working copy")


# --------------------------------------------------------------------------- show


def test_show_draws_a_600_node_graph_without_positions_and_without_scipy(tmp_path: Path) -> None:
    grid = nx.grid_2d_graph(30, 20)
    graph = nx.relabel_nodes(grid, {node: f"n{node[0]}_{node[1]}" for node in grid})
    graph.graph.update(name="grid", distance_unit="m")
    for node in graph:
        graph.nodes[node]["room"] = "Kitchen" if node.startswith("n1") else None
    nx.set_edge_attributes(graph, 1.0, "distance")
    document = documents.new_document(
        "scene-graph", params={}, parent=None, graph=documents.graph_to_data(graph)
    )
    documents.write_document(document, tmp_path / "grid.json")
    # scipy hidden from the run even where it is installed: it is not a dependency.
    (tmp_path / "scipy.py").write_text("raise ImportError('no scipy here')\n", encoding="utf-8")

    result = real2sim("show", tmp_path / "grid.json", "-o", tmp_path / "grid.png", cwd=tmp_path)

    assert result.returncode == 0, result.stderr
    assert Image.open(tmp_path / "grid.png").size[0] > 100
    positions, labels = show.node_positions(graph)
    assert len(positions) == 600 and labels == ("", "")
    spread = np.array([xy[:2] for xy in positions.values()])
    assert np.isfinite(spread).all() and spread.std(axis=0).min() > 0.1
