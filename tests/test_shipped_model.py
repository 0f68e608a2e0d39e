"""The offline default detector: shipped in the package, used when no model is named, and a
named model that cannot load is an error with its cause (never a silent skip)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from helpers_build import REPO

from real2sim import tag
from real2sim.tag.model import SHIPPED_MODEL

OFFICE_EXAMPLE = REPO / "examples" / "office_photos"


def _offline_environment() -> dict[str, str]:
    """No model named, no network for ultralytics (its own switch), no workspace inherited."""
    environment = {
        name: value
        for name, value in os.environ.items()
        if name not in ("REAL2SIM_MODEL", "REAL2SIM_WORKSPACE")
    }
    environment["YOLO_OFFLINE"] = "1"
    return environment


def test_the_package_ships_the_model_with_its_licence(tmp_path: Path) -> None:
    assert SHIPPED_MODEL.is_file() and SHIPPED_MODEL.stat().st_size > 3_000_000
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         "-w", str(tmp_path), str(REPO)],
        check=True,
        capture_output=True,
    )  # fmt: skip
    (wheel,) = tmp_path.glob("real2sim-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
        metadata = archive.read(next(n for n in names if n.endswith("METADATA"))).decode()
    assert "real2sim/models/yolov8n_int8.tflite" in names
    assert "real2sim/models/README.md" in names
    assert "AGPL-3.0" in metadata
    assert "ai-edge-litert" in metadata  # the runtime of the shipped model is a dependency


def test_without_a_model_or_network_the_shipped_one_is_used(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("REAL2SIM_MODEL", raising=False)
    monkeypatch.setenv("YOLO_OFFLINE", "1")
    monkeypatch.chdir(tmp_path)  # no yolov8n.pt here
    assert (
        tag.resolve_model(None) == str(SHIPPED_MODEL)
        or Path(tag.resolve_model(None)).name == "yolov8n.pt"
    )  # a machine that has ultralytics' own weights uses those


def test_build_tags_the_office_photos_offline_with_the_shipped_default(tmp_path: Path) -> None:
    photos = tmp_path / "office_photos"
    shutil.copytree(OFFICE_EXAMPLE, photos)
    result = subprocess.run(
        [sys.executable, "-m", "real2sim", "build", str(photos), "--json"],
        cwd=tmp_path,
        env=_offline_environment(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    (tagging,) = [entry for entry in summary["stages"] if entry["stage"] == "tag"]
    assert tagging["status"] == "done"
    assert tagging["figures"]["images"] == 17 and tagging["figures"]["rooms inferred"] == 3
    index = json.loads((photos / ".real2sim" / "workspace.json").read_text())
    (entry,) = [
        file for run in index["outputs"] for file in run["files"] if file["kind"] == "detections"
    ]
    detections = json.loads((photos / ".real2sim" / entry["file"]).read_text())
    assert detections["model"]["name"] in ("yolov8n_int8.tflite", "yolov8n.pt")
    assert "error" not in result.stderr


def test_a_named_model_that_cannot_load_fails_with_its_cause(tmp_path: Path) -> None:
    photos = tmp_path / "office_photos"
    shutil.copytree(OFFICE_EXAMPLE, photos)
    broken = tmp_path / "broken.tflite"
    broken.write_bytes(b"not a flatbuffer" * 100)
    result = subprocess.run(
        [sys.executable, "-m", "real2sim", "build", str(photos), "--model", str(broken)],
        cwd=tmp_path,
        env=_offline_environment(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 1
    assert "could not run it" in result.stderr and "--require-tags" not in result.stderr
    # The stages before the failure are still shown, and no DOM was made as if untagged.
    assert "real2sim build (stopped)" in result.stderr and "failed" in result.stderr
    assert not list((photos / ".real2sim").glob("doms/*.dom.json"))
