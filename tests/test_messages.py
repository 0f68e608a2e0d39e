"""Messages that must say what is true (issue 12, item 10): each names the option of the
command that printed it and the real cause."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from helpers_build import LAB_EXAMPLE, assert_ok, invoke


@pytest.fixture
def lab(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    photos = tmp_path / "lab_photos"
    shutil.copytree(LAB_EXAMPLE, photos)
    monkeypatch.chdir(tmp_path)
    assert_ok(invoke("build", "lab_photos", "-E", "2", "-T", "5"))
    return photos


def test_tag_force_runs_the_model_on_every_image(lab: Path, yolo_model: Path) -> None:
    assert_ok(invoke("tag", "--model", yolo_model))
    result = invoke("tag", "--model", yolo_model, "--force", "--json")
    assert_ok(result)
    assert '"cached": 0' in result.stdout and '"tagged": 14' in result.stdout


def test_a_model_that_cannot_load_is_not_blamed_on_require_tags(lab: Path, tmp_path: Path) -> None:
    broken = tmp_path / "broken.tflite"
    broken.write_bytes(b"\0" * 64)
    for command in (("tag",), ("build", "lab_photos")):
        result = invoke(*command, "--model", broken)
        assert result.exit_code == 1
        assert "--require-tags" not in result.stderr
        assert str(broken) in " ".join(result.stderr.split())


def test_an_empty_object_list_blames_the_list(lab: Path) -> None:
    result = invoke("domify", "--objects", ",")
    assert result.exit_code == 1
    line = " ".join(result.stderr.split())
    assert "--objects" in line and "names nothing" in line and "room" not in line
