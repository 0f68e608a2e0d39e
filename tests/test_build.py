"""`real2sim build` end to end: both capture layouts on the real TUM frames, the three commands
of the README on the bundled example (in this process and as real subprocesses), resumability
(no-change rebuilds, added and removed photos, SIGKILL at several moments), bad input, and
byte-identical results from identical captures.

Every capture is a copy in tmp_path; nothing is mocked. The tag stage is only required to be
"not done" and to let build go on to a DOM (in CI it finds no model).
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from helpers_build import (
    UNSET_VARIABLES,
    WORKSPACE,
    assert_ok,
    build_json,
    copy_lab,
    documents_of,
    generated_capture,
    index_of,
    invoke,
    make_jpeg,
    originals,
    snapshot,
    stage,
    tum_flat_with_manifest,
    tum_folders,
)
from helpers_graphs import assert_cli_error

from real2sim import documents


@pytest.fixture(autouse=True)
def clean_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in UNSET_VARIABLES:
        monkeypatch.delenv(name, raising=False)


def subprocess_environment() -> dict[str, str]:
    return {name: value for name, value in os.environ.items() if name not in UNSET_VARIABLES}


def subprocess_real2sim(*args: Any, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``python -m real2sim ARGS`` as a user runs it, in ``cwd``."""
    return subprocess.run(
        [sys.executable, "-m", "real2sim", *map(str, args)],
        cwd=cwd,
        env=subprocess_environment(),
        capture_output=True,
        text=True,
        timeout=120,
    )


def assert_build_went_to_a_dom(summary: dict[str, Any]) -> Path:
    """The stages in their order, the tag stage not done (no model here), a valid DOM."""
    names = [entry["stage"] for entry in summary["stages"]]
    assert names[:2] == ["ingest", "graph"] and names[-1] == "domify", names
    assert "tag" in names and stage(summary, "tag")["status"] != "done"
    assert stage(summary, "domify")["status"] in ("done", "unchanged")
    for entry in summary["stages"]:
        assert set(entry) == {"stage", "status", "detail", "figures", "output"}
    dom = Path(summary["dom"])
    workspace = Path(summary["workspace"])
    assert dom.is_file() and dom.parent == workspace / "doms"
    assert_ok(invoke("validate", dom))
    return dom


def dom_graph_summary(dom: Path) -> tuple[dict[str, Any], set[tuple[frozenset[str], float]]]:
    document = documents.read_document(dom, expected="dom")
    graph = documents.graph_of(document)
    rooms = {node: data["room"] for node, data in graph.nodes(data=True)}
    edges = {(frozenset((a, b)), data["distance"]) for a, b, data in graph.edges(data=True)}
    return rooms, edges


def table_rows(stderr: str) -> list[tuple[str, str]]:
    """(stage, status) of each row of the summary table that rich drew on stderr."""
    rows = []
    for line in stderr.splitlines():
        cells = [cell.strip() for cell in line.strip().strip("│").split("│")]
        if line.startswith("│") and len(cells) == 4 and cells[0]:
            rows.append((cells[0], cells[1]))
    return rows


def head_dom(workspace: Path) -> dict[str, Any]:
    """The index entry of the newest DOM, which must come from the newest revision."""
    index = index_of(workspace)
    entry = index["doms"][-1]
    assert entry["revision"] == index["revisions"][-1]["id"]
    return entry


# --------------------------------------------------------------------------- both layouts


def test_folders_layout_on_real_photos_builds_a_valid_dom(tum_dir: Path, tmp_path: Path) -> None:
    photos = tum_folders(tum_dir, tmp_path / "tum")
    before = originals(photos)
    result = invoke("build", photos, "--json")
    assert_ok(result)
    summary = json.loads(result.stdout)  # stdout holds only the JSON

    assert Path(summary["workspace"]) == photos / WORKSPACE
    dom = assert_build_went_to_a_dom(summary)
    ingest = stage(summary, "ingest")
    assert ingest["status"] == "done"
    assert {key: ingest["figures"][key] for key in ("images", "rejected", "nodes", "edges")} == {
        "images": 17,
        "rejected": 0,
        "nodes": 4,
        "edges": 3,
    }
    assert (ingest["figures"]["decoded"], ingest["figures"]["reused"]) == (17, 0)
    assert stage(summary, "graph")["figures"] == {"nodes": 4, "edges": 3}
    assert stage(summary, "poses")["status"] == "skipped"
    assert stage(summary, "domify")["figures"]["objects"] > 0

    # The summary table on stderr: one row per stage, saying what the JSON says.
    assert "real2sim build" in result.stderr
    assert table_rows(result.stderr) == [
        (entry["stage"], entry["status"]) for entry in summary["stages"]
    ]

    rooms, edges = dom_graph_summary(dom)
    assert rooms == {
        "office": "Office",
        "kitchen": "Kitchen",
        "bathroom": "Bathroom",
        "corridor": None,
    }
    # No manifest: a chain in sorted order with estimated unit distances.
    assert edges == {
        (frozenset(("bathroom", "corridor")), 1.0),
        (frozenset(("corridor", "kitchen")), 1.0),
        (frozenset(("kitchen", "office")), 1.0),
    }
    workspace = photos / WORKSPACE
    for name in ("workspace.json", "capture.json", stage(summary, "graph")["output"]):
        assert_ok(invoke("validate", workspace / name))
    assert originals(photos) == before, "originals must never be modified"


def test_manifest_layout_on_real_photos_builds_a_valid_dom(tum_dir: Path, tmp_path: Path) -> None:
    photos = tum_flat_with_manifest(tum_dir, tmp_path / "flat")
    before = originals(photos)
    summary = build_json(photos)

    dom = assert_build_went_to_a_dom(summary)
    figures = stage(summary, "ingest")["figures"]
    assert (figures["images"], figures["nodes"], figures["edges"], figures["rejected"]) == (
        17,
        4,
        3,
        0,
    )
    capture = documents.read_document(photos / WORKSPACE / "capture.json", expected="capture")
    assert capture["layout"] == "manifest"
    assert {node["id"]: len(node["images"]) for node in capture["nodes"]} == {
        "desk": 4,
        "hall": 5,
        "shower": 4,
        "sink": 4,
    }
    rooms, edges = dom_graph_summary(dom)
    assert rooms == {"desk": "Office", "sink": "Kitchen", "shower": "Bathroom", "hall": None}
    assert edges == {
        (frozenset(("desk", "hall")), 3.5),
        (frozenset(("hall", "sink")), 2.0),
        (frozenset(("hall", "shower")), 4.25),
    }
    document = documents.read_document(dom, expected="dom")
    assert document["graph"]["graph"]["distance_unit"] == "m"
    assert originals(photos) == before, "originals must never be modified"


# --------------------------------------------------------------------------- the three commands


def test_the_three_commands_from_one_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    before = originals(photos)
    monkeypatch.chdir(tmp_path)

    assert_ok(invoke("build", "./lab_photos"))
    # Untagged here (no model in CI): the toothbrush rests on the sink its capture.yaml marks.
    composite = invoke("composite", "--object", "toothbrush")
    assert_ok(composite)
    assert "toothbrush" in composite.output
    assert_ok(invoke("domify", "--scenario", "semi-routine"))

    workspace = photos / WORKSPACE
    entry = head_dom(workspace)
    assert entry["scenario"] == "semi-routine"
    dom = workspace / entry["file"]
    assert_ok(invoke("validate", dom))
    rooms, edges = dom_graph_summary(dom)
    assert len(rooms) == 7 and len(edges) == 8
    assert rooms["sofa"] == "Lounge" and rooms["corridor"] is None
    assert (frozenset(("corridor", "bathroom")), 4.0) in edges
    assert originals(photos) == before, "originals must never be modified"


def test_the_three_commands_as_subprocesses(tmp_path: Path) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    before = originals(photos)
    for command in (
        ["build", "./lab_photos"],
        ["composite", "--object", "toothbrush"],
        ["domify", "--scenario", "semi-routine"],
    ):
        completed = subprocess_real2sim(*command, cwd=tmp_path)
        assert completed.returncode == 0, (command, completed.stderr)
        assert "error:" not in completed.stderr, completed.stderr

    completed = subprocess_real2sim("log", "--json", cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    history = json.loads(completed.stdout)
    assert Path(history["workspace"]) == (photos / WORKSPACE).resolve()
    dom = photos / WORKSPACE / history["doms"][-1]["file"]
    completed = subprocess_real2sim("validate", dom, cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    assert originals(photos) == before, "originals must never be modified"


def test_composite_finds_the_workspace_and_the_bundled_cutout(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    result = invoke("composite", "--object", "toothbrush")
    assert_cli_error(result, "no real2sim workspace", "real2sim build PHOTOS")

    photos = copy_lab(tmp_path / "lab_photos")
    before = originals(photos)
    assert_ok(invoke("build", "lab_photos"))
    result = invoke("composite", "--object", "toothbrush", "--json")
    assert_ok(result)
    # The example is untagged here (no model in CI): the cutout comes from its
    # objects/toothbrush/ folder, the support is the sink its capture.yaml marks, and the
    # warning says what tagging would add.
    assert "is not tagged" in result.stderr.replace("\n", " ")
    summary = json.loads(result.stdout)
    assert summary["stages"][0]["status"] == "done"
    # The toothbrush goes only to the nodes its rooms (Bedroom, Bathroom) have: the bathroom.
    assert summary["stages"][0]["figures"]["composites"] == 2
    workspace = photos / WORKSPACE
    # One folder per run, named by its key: an older run's files are never overwritten.
    (record,) = (workspace / "composites" / "toothbrush").glob("*/composites.json")
    supports = [c["placement"]["support"] for c in json.loads(record.read_text())["composites"]]
    assert all(s["source"] == "manifest" and s["class"] == "sink" for s in supports), supports
    assert index_of(workspace)["head"] == "r0002-composite"
    assert originals(photos) == before
    # Nothing changed: the same revision again, no new one.
    again = json.loads(invoke("composite", "--object", "toothbrush", "--json").stdout)
    assert again["stages"][0]["status"] == "unchanged"
    assert [r["id"] for r in index_of(workspace)["revisions"]] == [
        "r0001-ingest",
        "r0002-composite",
    ]
    # The lab without its marked supports: every view is skipped and counted, and the error
    # says how to get supports, or to ask for the lower part.
    bare = copy_lab(tmp_path / "unmarked" / "lab_photos")
    manifest = bare / "capture.yaml"
    manifest.write_text(manifest.read_text().split("\nsupports:")[0] + "\n", encoding="utf-8")
    assert_ok(invoke("build", bare))
    workspace_option = ("--workspace", bare / WORKSPACE)
    assert_cli_error(
        invoke("composite", "--object", "toothbrush", *workspace_option),
        "2 show nothing it can rest on",
        "supports:",
        "--anywhere",
    )
    lower = invoke("composite", "--object", "toothbrush", "--anywhere", *workspace_option)
    assert_ok(lower)
    # An object with no cutout anywhere: exit 1 and the three ways to give one.
    assert_cli_error(invoke("composite", "--object", "mug"), "--cutout")


def test_a_later_build_keeps_head_on_the_newer_composite_revision(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A build after ``composite`` finds its stages unchanged: head stays on the composite
    revision made on top of them (it used to go back to the build's own revision), the build
    says so, and its DOM is of that revision; ``--force`` ends on the build's own revision."""
    photos = copy_lab(tmp_path / "lab_photos")
    monkeypatch.chdir(tmp_path)
    build_json("lab_photos")
    assert_ok(invoke("composite", "--object", "toothbrush"))
    workspace = photos / WORKSPACE
    assert index_of(workspace)["head"] == "r0002-composite"

    again = build_json("lab_photos")
    index = index_of(workspace)
    assert index["head"] == "r0002-composite"
    assert [r["id"] for r in index["revisions"]] == ["r0001-ingest", "r0002-composite"]
    assert (
        "of head r0002-composite, made on top of r0001-ingest" in stage(again, "domify")["detail"]
    )
    assert index["doms"][-1]["revision"] == "r0002-composite"
    assert_ok(invoke("build", "lab_photos", "--force"))
    assert index_of(workspace)["head"] != "r0002-composite"


# --------------------------------------------------------------------------- resumable


def test_rebuild_with_nothing_changed_does_no_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    before = originals(photos)
    monkeypatch.chdir(tmp_path)
    first = build_json("lab_photos")
    workspace = photos / WORKSPACE
    state = snapshot(workspace)

    result = invoke("build", "lab_photos", "--json")
    assert_ok(result)
    again = json.loads(result.stdout)
    ingest = stage(again, "ingest")
    assert ingest["status"] == "unchanged"
    assert (ingest["figures"]["decoded"], ingest["figures"]["reused"]) == (0, 14)
    assert stage(again, "graph")["status"] == "unchanged"
    assert stage(again, "domify")["status"] == "unchanged"
    assert again["dom"] == first["dom"]
    assert "nothing to do" in result.stderr
    assert snapshot(workspace) == state, "a no-change rebuild must not write any file"
    assert originals(photos) == before


def test_rebuild_by_another_spelling_of_the_same_folder_does_no_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The same folder given as an absolute path, then relative from its parent: nothing
    changed, so nothing may be redone."""
    photos = copy_lab(tmp_path / "lab_photos")
    build_json(photos.resolve())
    state = snapshot(photos / WORKSPACE)

    monkeypatch.chdir(tmp_path)
    again = build_json("lab_photos")
    statuses = {entry["stage"]: entry["status"] for entry in again["stages"]}
    assert [statuses[name] for name in ("ingest", "graph", "domify")] == ["unchanged"] * 3, (
        f"{statuses}: capture.json records the photo folder as typed on the command line"
    )
    assert snapshot(photos / WORKSPACE) == state


def test_an_added_photo_is_the_only_one_decoded_and_a_removed_one_updates(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    monkeypatch.chdir(tmp_path)
    first = build_json("lab_photos")
    workspace = photos / WORKSPACE

    copies = snapshot(workspace / "images")
    make_jpeg(photos / "sofa" / "view_3.jpg", seed=3, size=(320, 240))
    before = originals(photos)
    added = build_json("lab_photos")
    now = snapshot(workspace / "images")
    assert len(now) == len(copies) + 1, "one new working copy"
    assert {name: now[name] for name in copies} == copies, "the others are not rewritten"
    ingest = stage(added, "ingest")
    assert ingest["status"] == "done"
    assert (ingest["figures"]["decoded"], ingest["figures"]["reused"]) == (1, 14)
    assert ingest["figures"]["images"] == 15
    assert stage(added, "graph")["status"] == "done"
    assert stage(added, "domify")["status"] == "done"
    assert added["dom"] != first["dom"] and Path(first["dom"]).is_file()
    index = index_of(workspace)
    ingest_revisions = [r for r in index["revisions"] if r["stage"] == "ingest"]
    assert len(ingest_revisions) == 2
    dom_file = Path(added["dom"]).relative_to(added["workspace"]).as_posix()
    assert head_dom(workspace)["file"] == dom_file
    graph = documents.graph_of(documents.read_document(added["dom"]))
    assert "sofa/view_3.jpg" in [image["path"] for image in graph.nodes["sofa"]["images"]]

    (photos / "kitchenette" / "view_2.jpg").unlink()
    removed = build_json("lab_photos")
    ingest = stage(removed, "ingest")
    assert ingest["status"] == "done"
    assert (ingest["figures"]["decoded"], ingest["figures"]["images"]) == (0, 14)
    assert stage(removed, "graph")["status"] == "done"
    assert removed["dom"] not in (first["dom"], added["dom"])
    assert len(index_of(workspace)["revisions"]) == len(index["revisions"]) + 1
    graph = documents.graph_of(documents.read_document(removed["dom"]))
    assert [image["path"] for image in graph.nodes["kitchenette"]["images"]] == [
        "kitchenette/view_1.jpg"
    ]
    before.pop("kitchenette/view_2.jpg")
    assert originals(photos) == before


def test_after_a_photo_is_added_and_removed_again_head_describes_the_photos(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Back to the first capture: build reuses the first revision, and the commands that read
    "head" (domify, log) must then see that one, not the graph of a photo that is gone."""
    photos = copy_lab(tmp_path / "lab_photos")
    monkeypatch.chdir(tmp_path)
    first = build_json("lab_photos")
    extra = make_jpeg(photos / "sofa" / "view_3.jpg", seed=3)
    build_json("lab_photos")
    extra.unlink()
    reverted = build_json("lab_photos")
    assert reverted["dom"] == first["dom"]  # the first DOM is right again, and reused

    result = invoke("domify", "--json")
    assert_ok(result)
    dom = Path(json.loads(result.stdout)["output"])
    graph = documents.graph_of(documents.read_document(dom))
    sofa_images = [image["path"] for image in graph.nodes["sofa"]["images"]]
    assert sofa_images == ["sofa/view_1.jpg", "sofa/view_2.jpg"], (
        f"'real2sim domify' after the rebuild used {dom.name}, whose graph still holds the "
        f"removed photo; head is {index_of(photos / WORKSPACE)['revisions'][-1]['id']}"
    )


def test_ingest_command_then_build_reuses_the_capture(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    monkeypatch.chdir(tmp_path)
    result = invoke("ingest", "lab_photos", "--json")
    assert_ok(result)
    summary = json.loads(result.stdout)
    assert [entry["stage"] for entry in summary["stages"]] == ["ingest", "graph"]
    assert stage(summary, "ingest")["figures"]["decoded"] == 14
    built = build_json("lab_photos")
    assert stage(built, "ingest")["status"] == "unchanged"
    assert stage(built, "ingest")["figures"]["decoded"] == 0
    assert stage(built, "graph")["status"] == "unchanged"
    assert stage(built, "domify")["status"] == "done"
    assert Path(built["workspace"]) == Path("lab_photos", WORKSPACE)
    assert Path(built["dom"]).is_file() and photos.is_dir()


def test_a_damaged_capture_document_is_redone_to_the_same_bytes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    monkeypatch.chdir(tmp_path)
    first = build_json("lab_photos")
    capture = photos / WORKSPACE / "capture.json"
    kept = capture.read_bytes()
    capture.write_bytes(kept[: len(kept) // 2])
    again = build_json("lab_photos")
    assert stage(again, "ingest")["status"] == "done"
    assert stage(again, "ingest")["figures"]["decoded"] == 14  # nothing to reuse
    assert capture.read_bytes() == kept
    assert stage(again, "graph")["status"] == "unchanged"
    assert again["dom"] == first["dom"]


# --------------------------------------------------------------------------- SIGKILL


def _phase(workspace: Path) -> str:
    """How far a killed build had got, from what is on disk."""
    # The index is made only once ingest has succeeded, so a run killed mid-ingest has
    # working copies and no index yet.
    if not (workspace / "workspace.json").exists():
        return "mid-ingest" if any(workspace.glob("images/*/*.jpg")) else "before ingest"
    index = index_of(workspace)
    if not (workspace / "capture.json").exists():
        return "index without capture"
    if not index["revisions"]:
        return "after ingest"
    if not index["doms"]:
        return "after the graph"
    return "complete"


def _assert_consistent(workspace: Path) -> None:
    """Every document parses and validates; the index is readable by ``real2sim log``."""
    for path in workspace.rglob("*.json"):
        documents.read_document(path)  # raises on a half-written or invalid file
    result = invoke("log", "--json")
    if (workspace / "workspace.json").exists():
        assert_ok(result)
        assert Path(json.loads(result.stdout)["workspace"]) == workspace.resolve()
    else:
        assert_cli_error(result, "no real2sim workspace", "real2sim build PHOTOS")


@pytest.fixture(scope="module")
def big_capture(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, bytes]]:
    """400 generated JPEGs (enough for a kill to land mid-ingest) in a folder named "photos",
    and the documents an uninterrupted ``real2sim build photos`` makes of them. Any copy at
    ``<somewhere>/photos`` built from ``<somewhere>`` must give these very bytes."""
    root = tmp_path_factory.mktemp("big")
    photos = generated_capture(root / "photos", 400)
    completed = subprocess_real2sim("-q", "build", "photos", cwd=root)
    assert completed.returncode == 0, completed.stderr
    expected = documents_of(photos / WORKSPACE)
    assert any(name.startswith("doms/") for name in expected)
    shutil.rmtree(photos / WORKSPACE)
    return photos, expected


def _interruptible() -> None:  # pragma: no cover - runs in the child before exec
    # A test run started in the background (`cmd &`) has SIGINT ignored, and an ignored
    # signal stays ignored across exec: Python would then never raise KeyboardInterrupt.
    # The child gets the default disposition, as a program started from a terminal has.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_build(cwd: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "real2sim", "build", "photos"],
        cwd=cwd,
        env=subprocess_environment(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=_interruptible,
    )


def wait_for(condition: Callable[[], bool], process: subprocess.Popen[bytes], what: str) -> None:
    deadline = time.monotonic() + 60
    while not condition() and process.poll() is None:
        assert time.monotonic() < deadline, f"{what}: did not happen within 60 s"
        time.sleep(0.001)


def test_sigkill_during_build_then_rerun_matches_an_uninterrupted_build(
    big_capture: tuple[Path, dict[str, bytes]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    source, expected = big_capture
    photos = Path(shutil.copytree(source, tmp_path / "photos"))  # copy2: same bytes and mtimes
    before = originals(photos)
    workspace = photos / WORKSPACE
    rng = random.Random(7)
    moments: list[tuple[str, Callable[[], bool] | float]] = [
        ("first working copy", lambda: any(workspace.glob("images/*/*.jpg"))),
        ("capture written", lambda: (workspace / "capture.json").exists()),
        ("revision written", lambda: any(workspace.glob("revisions/*.json"))),
        ("DOM written", lambda: any(workspace.glob("doms/*.json"))),
        *((f"after {t:.2f} s", t) for t in sorted(rng.uniform(0.2, 1.3) for _ in range(3))),
    ]
    monkeypatch.chdir(tmp_path)
    phases = {}
    for name, moment in moments:
        shutil.rmtree(workspace, ignore_errors=True)
        process = start_build(tmp_path)
        try:
            if callable(moment):
                wait_for(moment, process, name)
            else:
                time.sleep(moment)
            process.send_signal(signal.SIGKILL)
        finally:
            process.communicate(timeout=30)
        phases[name] = _phase(workspace) if process.returncode == -signal.SIGKILL else "finished"
        _assert_consistent(workspace)

        resumed = build_json("photos")
        assert Path(resumed["dom"]).is_file()
        assert documents_of(workspace) == expected, f"killed {name} ({phases[name]})"
    assert phases["first working copy"] == "mid-ingest", phases
    assert originals(photos) == before, "originals must never be modified"


def test_ctrl_c_during_build_says_so_and_the_rerun_finishes(
    big_capture: tuple[Path, dict[str, bytes]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    source, expected = big_capture
    photos = Path(shutil.copytree(source, tmp_path / "photos"))
    workspace = photos / WORKSPACE
    process = start_build(tmp_path)
    try:
        wait_for(lambda: any(workspace.glob("images/*/*.jpg")), process, "first working copy")
        process.send_signal(signal.SIGINT)
    finally:
        _, stderr = process.communicate(timeout=30)
    message = stderr.decode("utf-8", "replace")
    assert process.returncode == 130, message
    assert "error: interrupted" in message and "Traceback" not in message, message
    assert _phase(workspace) == "mid-ingest"
    monkeypatch.chdir(tmp_path)
    _assert_consistent(workspace)
    resumed = build_json("photos")
    assert stage(resumed, "ingest")["figures"]["images"] == 400
    assert documents_of(workspace) == expected


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("command", ["build", "ingest"])
def test_a_photo_folder_that_does_not_exist_or_is_a_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, command: str
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("not photos\n", encoding="utf-8")
    listing = sorted(tmp_path.rglob("*"))
    assert_cli_error(invoke(command, "missing"), "missing: no such folder", "folder that holds")
    assert_cli_error(invoke(command, "notes.txt"), "notes.txt: not a folder", "folder that holds")
    assert sorted(tmp_path.rglob("*")) == listing, "a failed command must create nothing"


def test_a_capture_without_a_usable_image_fails_and_leaves_the_folder_as_it_was(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    photos = tmp_path / "photos"
    (photos / "kitchen").mkdir(parents=True)
    (photos / "kitchen" / "a.jpg").write_text("not really a photo\n", encoding="utf-8")
    (photos / "README.txt").write_text("notes\n", encoding="utf-8")
    before = originals(photos)
    entries = sorted(path.relative_to(photos) for path in photos.rglob("*"))
    monkeypatch.chdir(tmp_path)

    result = invoke("build", "photos")
    assert_cli_error(
        result, "photos: no usable image", "found 1 file in 1 node", "1 not an image", "subfolder"
    )
    assert originals(photos) == before
    assert sorted(path.relative_to(photos) for path in photos.rglob("*")) == entries, (
        "a build that failed on its input left a workspace behind in the photo folder"
    )


def test_bad_option_values_fail_before_any_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A value that can never work is refused before a single photo is decoded, and the photo
    folder is left as it was (on a real capture, ingest takes minutes)."""
    photos = copy_lab(tmp_path / "lab_photos")
    entries = sorted(photos.rglob("*"))
    monkeypatch.chdir(tmp_path)
    cases = {
        "--scenario": ("bogus", "'bogus' is not a scenario"),
        "--steps": ("0", "--steps must be at least 1"),
        "--episodes": ("-1", "--episodes must be at least 1"),
        "--max-size": ("0", "--max-size must be a positive number"),
    }
    left_behind = []
    for option, (value, message) in cases.items():
        assert_cli_error(invoke("build", "lab_photos", option, value), message)
        if sorted(photos.rglob("*")) != entries:
            left_behind.append(f"{option} {value}")
            shutil.rmtree(photos / WORKSPACE)
    assert not left_behind, f"refused only after making a workspace: {', '.join(left_behind)}"


def test_require_tags_fails_when_there_are_no_tags(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    monkeypatch.chdir(tmp_path)
    summary = build_json("lab_photos")
    assert_build_went_to_a_dom(summary)
    result = invoke("build", "lab_photos", "--require-tags")
    if stage(summary, "tag")["status"] == "done":
        assert_ok(result)
    else:
        assert_cli_error(result)
        assert "tag" in result.stderr.lower()
    assert photos.is_dir()


def test_require_poses_with_poses_fails_and_poses_alone_still_builds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    before = originals(photos)
    monkeypatch.chdir(tmp_path)
    summary = build_json("lab_photos", "--poses")
    assert_build_went_to_a_dom(summary)
    assert stage(summary, "poses")["status"] != "done"
    assert stage(summary, "poses")["detail"]
    assert_cli_error(invoke("build", "lab_photos", "--poses", "--require-poses"), "--require-poses")
    assert originals(photos) == before


# --------------------------------------------------------------------------- reproducible


@pytest.mark.parametrize("spelling", ["relative", "absolute"])
def test_identical_captures_in_two_folders_give_byte_identical_documents(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, spelling: str
) -> None:
    """Same photos (same bytes and mtimes), same seed, built in two different folders."""
    built = []
    for folder in ("one", "two"):
        photos = copy_lab(tmp_path / folder / "lab_photos")
        monkeypatch.chdir(tmp_path / folder)
        argument = "lab_photos" if spelling == "relative" else photos.resolve()
        summary = build_json(argument, "--seed", "5", "--scenario", "routine")
        assert_build_went_to_a_dom(summary)
        built.append(documents_of(photos / WORKSPACE))
    one, two = built
    assert sorted(one) == sorted(two)
    for name in one:
        assert one[name] == two[name], f"{name} differs between the two folders"
    dom = next(name for name in one if name.startswith("doms/"))
    written = tmp_path / "one" / "lab_photos" / WORKSPACE / dom
    assert documents.dumps(documents.read_document(written)).encode("utf-8") == one[dom]

    # The seed matters, so the equality above says something.
    other = build_json(argument, "--seed", "6", "--scenario", "routine")
    assert Path(other["dom"]).read_bytes() != one[dom]


def test_originals_are_read_only_for_build(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Builds that decode, reuse and skip: not one original changes (bytes, mtime)."""
    photos = copy_lab(tmp_path / "lab_photos")
    before = originals(photos)
    monkeypatch.chdir(tmp_path)
    build_json("lab_photos")
    build_json("lab_photos", "--max-size", "200")
    build_json("lab_photos", "--scenario", "random")
    assert originals(photos) == before
    assert os.listdir(photos / WORKSPACE)


def test_a_first_run_of_ultralytics_leaves_the_json_summary_alone(
    tmp_path: Path, yolo_model: Path
) -> None:
    """On a fresh machine, importing ultralytics writes its settings file and says so on the
    stdout of the moment: that went before --json's summary and broke it."""
    copy_lab(tmp_path / "lab_photos")
    fresh = tmp_path / "fresh-config"
    completed = subprocess.run(
        [sys.executable, "-m", "real2sim", "build", "lab_photos", "--model", yolo_model, "--json"],
        cwd=tmp_path,
        env=subprocess_environment() | {"YOLO_CONFIG_DIR": str(fresh)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert completed.returncode == 0, completed.stderr
    assert list(fresh.rglob("settings.json")), "ultralytics did not make its settings here"
    summary = json.loads(completed.stdout)
    assert stage(summary, "tag")["status"] != "skipped", summary
