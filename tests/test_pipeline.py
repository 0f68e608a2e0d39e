"""The one runner: every stage keyed, skipped before any work when nothing changed, recorded.

Real stages on real photos (the TUM office frames in four folders): ingest, graph, pycolmap
poses, the int8 YOLOv8n tagger, compositing a cup from the capture's own detections, domify.
Stage functions are wrapped by a counting spy that calls the real one.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from helpers_build import (
    UNSET_VARIABLES,
    WORKSPACE,
    assert_ok,
    documents_of,
    invoke,
    snapshot,
    tum_folders,
)

from real2sim import build, composite, domify, ingest, pipeline, poses, tag
from real2sim.pipeline import Input, Output, Status
from real2sim.workspace import Workspace

STAGE_CLASSES = (
    ingest.IngestStage,
    ingest.GraphStage,
    poses.PosesStage,
    tag.TagStage,
    composite.CompositeStage,
    domify.DomifyStage,
)


@pytest.fixture(autouse=True)
def _clean_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in UNSET_VARIABLES:
        monkeypatch.delenv(name, raising=False)


def _count_runs(monkeypatch: pytest.MonkeyPatch) -> Counter[str]:
    """Every stage's ``run``, spied on: the real function runs, its calls are counted."""
    calls: Counter[str] = Counter()
    for stage_class in STAGE_CLASSES:
        real = stage_class.run

        def spy(self: Any, *args: Any, _real: Callable[..., Output] = real, **kw: Any) -> Output:
            calls[pipeline.report_name(self)] += 1
            return _real(self, *args, **kw)

        monkeypatch.setattr(stage_class, "run", spy)
    return calls


def _every_stage(workspace: Workspace, photos: Path, model: Path) -> list[pipeline.StageResult]:
    """ingest -> graph -> poses -> tag -> composite -> domify, each through the runner."""
    steps = [build.ingest_photos(workspace, photos), build.make_graph(workspace)]
    revision = steps[-1].revision
    assert revision is not None
    steps.append(build.recover_poses(workspace, revision, poses.PosesConfig(threads=1)))
    revision = steps[-1].revision
    assert revision is not None and revision.stage == "poses", steps[-1].report
    steps.append(build.tag_revision(workspace, revision, tag.TagConfig(model=str(model))))
    revision = steps[-1].revision
    assert revision is not None and revision.stage == "tag"
    # The capture's only confident cup is a bin cut off by the frame: refused as a picture.
    config = composite.CompositeConfig(object="bottle", per_node=1)
    steps.append(build.composite_object(workspace, revision, config))
    revision = steps[-1].revision
    assert revision is not None and revision.stage == "composite", steps[-1].report
    steps.append(build.domify_revision(workspace, revision, domify.DomifyConfig(episodes=3)))
    return steps


@pytest.mark.slow
def test_every_stage_twice_the_second_run_does_no_work(
    tum_dir: Path, yolo_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    photos = tum_folders(tum_dir, tmp_path / "office")
    calls = _count_runs(monkeypatch)
    first = _every_stage(build.open_workspace(photos, None), photos, yolo_model)
    assert [step.report.status for step in first] == [Status.DONE] * 6, [
        step.report for step in first
    ]
    assert calls == Counter(
        {"ingest": 1, "graph": 1, "poses": 1, "tag": 1, "composite": 1, "domify": 1}
    )
    state = snapshot(photos / WORKSPACE)

    calls.clear()
    again = _every_stage(build.open_workspace(photos, None), photos, yolo_model)
    assert not calls, f"stage functions called on an unchanged re-run: {dict(calls)}"
    assert [step.report.status for step in again] == [Status.UNCHANGED] * 6
    assert snapshot(photos / WORKSPACE) == state, "an unchanged re-run must not write any file"
    for before, after in zip(first, again, strict=True):
        assert after.revision == before.revision
        assert after.paths == before.paths
        assert after.report.output == before.report.output


@pytest.mark.slow
def test_every_output_is_in_the_index_with_kind_key_and_parent(
    tum_dir: Path, yolo_model: Path, tmp_path: Path
) -> None:
    photos = tum_folders(tum_dir, tmp_path / "office")
    workspace = build.open_workspace(photos, None)
    _every_stage(workspace, photos, yolo_model)
    index = json.loads(workspace.index_path.read_text(encoding="utf-8"))
    runs = {run["stage"]: run for run in index["outputs"]}
    assert list(runs) == ["ingest", "poses", "tag", "composite", "domify"] or set(runs) >= {
        "ingest",
        "poses",
        "tag",
        "composite",
        "domify",
    }
    kinds = {entry["kind"] for run in index["outputs"] for entry in run["files"]}
    assert kinds >= {"capture", "scene-graph", "poses", "detections", "composites", "dom"}
    for run in index["outputs"]:
        assert len(run["key"]) == 64
        for entry in run["files"]:
            assert (workspace.root / entry["file"]).is_file()
    tag_run = next(run for run in index["outputs"] if run["stage"] == "tag")
    assert tag_run["parent"] == next(r for r in index["revisions"] if r["stage"] == "poses")["id"]
    # Later stages find what they need by asking the index, not by reading the chain.
    tagged = workspace.revision_by_id(tag_run["revision"])
    assert tagged is not None
    detections = workspace.output_of(tagged, "detections")
    assert detections is not None and detections.name.endswith(".detections.json")
    assert workspace.output_in_chain(tagged, "poses") is not None


def test_a_changed_input_reruns_the_stage_and_an_unchanged_one_does_not(tmp_path: Path) -> None:
    """The key holds every keyed input's sha256: a touched photo reruns ingest (its listing
    changed); the graph stage reruns only if the capture's bytes changed."""
    from helpers_build import make_jpeg

    photos = tmp_path / "photos"
    make_jpeg(photos / "kitchen" / "a.jpg", seed=1)
    make_jpeg(photos / "office" / "b.jpg", seed=2)
    workspace = build.open_workspace(photos, None)
    assert build.ingest_photos(workspace, photos).report.status is Status.DONE
    assert build.make_graph(workspace).report.status is Status.DONE
    assert build.ingest_photos(workspace, photos).report.status is Status.UNCHANGED
    capture = workspace.capture_path.read_bytes()

    image = photos / "kitchen" / "a.jpg"
    os.utime(image, ns=(image.stat().st_atime_ns, image.stat().st_mtime_ns + 10**9))
    again = build.ingest_photos(workspace, photos)
    assert again.report.figures["decoded"] <= 1
    graph = build.make_graph(workspace)
    expected = Status.UNCHANGED if workspace.capture_path.read_bytes() == capture else Status.DONE
    assert graph.report.status is expected


def test_an_input_is_named_by_its_content(tmp_path: Path) -> None:
    a = tmp_path / "a"
    a.mkdir()
    (a / "x.txt").write_text("one", encoding="utf-8")
    before = pipeline.folder_fingerprint(a)
    (a / "x.txt").write_text("two", encoding="utf-8")
    assert pipeline.folder_fingerprint(a) != before
    skipped = a / "skip"
    skipped.mkdir()
    current = pipeline.folder_fingerprint(a, (skipped,))
    (skipped / "y.txt").write_text("ignored", encoding="utf-8")
    assert pipeline.folder_fingerprint(a, (skipped,)) == current
    entry = Input("photos", a, "0" * 64, "a").entry()
    assert entry == {"path": "a", "sha256": "0" * 64, "kind": "photos"}


def test_field_docstrings_are_the_help_and_defaults_are_written_once() -> None:
    docs = pipeline.field_docs(tag.TagConfig)
    assert docs["conf"].startswith("Smallest confidence")
    assert pipeline.default_of(tag.TagConfig, "conf") == 0.25
    assert pipeline.default_of(ingest.IngestConfig, "max_size") == 1600
    assert "\\[" not in pipeline.option_help(tag.TagConfig, "model") or "[" in docs["model"]


@pytest.mark.slow
def test_build_and_the_single_commands_give_byte_identical_documents(
    tum_dir: Path, yolo_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    one = tum_folders(tum_dir, tmp_path / "one" / "office")
    two = tum_folders(tum_dir, tmp_path / "two" / "office")
    monkeypatch.chdir(tmp_path / "one")
    assert_ok(invoke("build", "office", "--model", yolo_model, "--episodes", "4"))
    monkeypatch.chdir(tmp_path / "two")
    assert_ok(invoke("ingest", "office"))
    assert_ok(invoke("tag", "--model", yolo_model))
    assert_ok(invoke("domify", "--episodes", "4"))
    built, single = documents_of(one / WORKSPACE), documents_of(two / WORKSPACE)
    assert sorted(built) == sorted(single)
    for name in built:
        assert built[name] == single[name], f"{name} differs between build and the commands"
