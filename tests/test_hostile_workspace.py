"""Hostile cases against the workspace (issue 12): a user's own files in the folder, outputs
an older revision records, index entries that point outside, and writes that cannot succeed.

Each case builds the bundled example in a temporary folder with the real pipeline; write
errors run ``python -m real2sim`` as a real subprocess (which, when the tests run as root,
drops root's right to write where the modes forbid it).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers_build import (
    UNSET_VARIABLES,
    WORKSPACE,
    assert_ok,
    build_json,
    copy_lab,
    index_of,
    invoke,
)
from helpers_graphs import assert_cli_error

from real2sim import documents

FAST = ("-T", "5", "-E", "2")


@pytest.fixture(autouse=True)
def clean_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in (*UNSET_VARIABLES, "REAL2SIM_NO_WAIT"):
        monkeypatch.delenv(name, raising=False)


def dead_pid() -> int:
    """The pid of a process that has just ended."""
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


# --------------------------------------------------------------------------- temporary files


def test_a_users_own_tmp_files_survive_a_build_in_their_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    mine = tmp_path / "mine"
    mine.mkdir()
    users = [mine / ".notes.tmp", mine / ".draft.json.abc123.tmp", mine / "images" / ".x.tmp"]
    for path in users:
        path.parent.mkdir(exist_ok=True)
        path.write_text("the user's own\n", encoding="utf-8")
    # Leftovers of a real2sim run that died, and of one that still runs (this process).
    gone = dead_pid()
    dead = [mine / f".real2sim-{gone}-abc_1234.tmp", mine / "doms" / f".real2sim-{gone}-z.tmp"]
    alive = mine / "images" / f".real2sim-{os.getpid()}-inflight.tmp"
    for path in (*dead, alive):
        path.parent.mkdir(exist_ok=True)
        path.write_bytes(b"")
    monkeypatch.chdir(mine)

    build_json(photos, "--workspace", ".", *FAST)
    for path in users:
        assert path.read_text(encoding="utf-8") == "the user's own\n", path
    assert alive.exists(), "a live run's temporary file must not be swept"
    assert not any(path.exists() for path in dead), "a dead run's leftovers are swept"


@pytest.mark.parametrize("length", [240, 250])
def test_a_long_valid_output_name_is_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, length: int
) -> None:
    copy_lab(tmp_path / "lab_photos")
    monkeypatch.chdir(tmp_path)
    build_json("lab_photos", *FAST)
    name = "d" * (length - len(".dom.json")) + ".dom.json"
    assert len(name) == length
    result = invoke("domify", "-s", "random", *FAST, "-o", tmp_path / name, "--json")
    assert_ok(result)
    documents.read_document(tmp_path / name, expected="dom")
    assert not [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


# --------------------------------------------------------------------------- recorded outputs


def _assert_every_record_true(workspace: Path) -> None:
    """Every file the index records, every composite a composites record lists and every
    synthetic view a revision names still has the sha256 recorded for it."""
    index = index_of(workspace)
    for run in index["outputs"]:
        for entry in run["files"]:
            path = workspace / entry["file"]
            assert documents.sha256_file(path) == entry["sha256"], entry["file"]
    for entry in documents_of_kind(index, "composites"):
        record = documents.read_document(workspace / entry["file"])
        for composite in record["composites"]:
            image = (workspace / entry["file"]).parent / composite["image"]
            assert documents.sha256_file(image) == composite["sha256"], image
    for revision in index["revisions"]:
        graph = documents.read_document(workspace / revision["file"], expected="scene-graph")
        for node in graph["graph"]["nodes"]:
            for view in node.get("images") or []:
                if view.get("synthetic"):
                    image = workspace / "images" / view["working_copy"]
                    assert documents.sha256_file(image) == view["sha256"], (revision, image)


def documents_of_kind(index: dict[str, Any], kind: str) -> list[dict[str, Any]]:
    return [entry for run in index["outputs"] for entry in run["files"] if entry["kind"] == kind]


def test_composite_again_with_other_options_keeps_older_records_true(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    workspace = photos / WORKSPACE
    monkeypatch.chdir(tmp_path)
    build_json("lab_photos", *FAST)
    first = ("composite", "--object", "toothbrush", "--per-node", "1", "--json")
    assert_ok(invoke(*first))
    assert_ok(invoke("composite", "--object", "toothbrush", "--per-node", "2", "--seed", "3"))
    assert len(documents_of_kind(index_of(workspace), "composites")) == 2
    _assert_every_record_true(workspace)
    # The first options again: its run is intact, so nothing is redone or rewritten.
    again = json.loads(invoke(*first).stdout)
    assert again["stages"][0]["status"] == "unchanged"
    _assert_every_record_true(workspace)


# --------------------------------------------------------------------------- index paths


def _plant(workspace: Path, section: str, file: str) -> None:
    index = index_of(workspace)
    index[section][-1]["file"] = file
    (workspace / "workspace.json").write_text(json.dumps(index), encoding="utf-8")


@pytest.mark.parametrize("spelling", ["absolute", "dotdot"])
@pytest.mark.parametrize("command", ["info", "export", "domify"])
def test_an_index_entry_outside_the_workspace_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, spelling: str, command: str
) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    workspace = photos / WORKSPACE
    monkeypatch.chdir(tmp_path)
    build_json("lab_photos", *FAST)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    index = index_of(workspace)
    section = "revisions" if command == "domify" else "doms"
    source = workspace / index[section][-1]["file"]
    outside = elsewhere / source.name
    shutil.copy2(source, outside)
    planted = str(outside) if spelling == "absolute" else f"../../elsewhere/{source.name}"
    _plant(workspace, section, planted)
    before = sorted(p.name for p in elsewhere.iterdir())

    arguments = {"info": ["info"], "export": ["export"], "domify": ["domify", "head", *FAST]}
    result = invoke(*arguments[command])
    assert_cli_error(result, "workspace.json", f"entry {section}[", "outside the workspace")
    assert sorted(p.name for p in elsewhere.iterdir()) == before, "nothing written outside"


def test_a_run_file_outside_the_workspace_is_refused_even_by_log(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    monkeypatch.chdir(tmp_path)
    build_json("lab_photos", *FAST)
    index = index_of(photos / WORKSPACE)
    index["outputs"][0]["files"][0]["file"] = "images/../../../../etc/passwd"
    (photos / WORKSPACE / "workspace.json").write_text(json.dumps(index), encoding="utf-8")
    assert_cli_error(invoke("log"), "entry outputs[0].files[0]", "'images/../../../../etc/passwd'")


def test_revision_names_are_told_from_file_names() -> None:
    from real2sim.workspace import is_revision_name

    for name in ("head", "head~2", "r0001", "1", "r0002-tag", "r0003-composite"):
        assert is_revision_name(name), name
    for name in ("head.json", "r0001.scene-graph.json", "graph", "./head", "headx", "~1"):
        assert not is_revision_name(name), name


@pytest.mark.parametrize("name", ["head", "r0001"])
def test_a_file_named_like_a_revision_does_not_hide_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str
) -> None:
    copy_lab(tmp_path / "lab_photos")
    monkeypatch.chdir(tmp_path)
    build_json("lab_photos", *FAST)
    (tmp_path / name).write_text("my own notes\n", encoding="utf-8")
    result = invoke("domify", name, "-s", "random", *FAST, "--json")
    assert_ok(result)
    assert json.loads(result.stdout)["output"].endswith(".dom.json")
    assert "read as the workspace revision" in result.stderr


# --------------------------------------------------------------------------- write errors


_NO_OVERRIDE = (1, 2, 3)  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH, CAP_FOWNER
_PR_CAPBSET_DROP = 24


def _without_override() -> None:  # pragma: no cover - runs in the child before exec
    """Drop root's right to ignore file modes, so a read-only folder is read-only to it too."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    for capability in _NO_OVERRIDE:
        if libc.prctl(_PR_CAPBSET_DROP, capability, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


@pytest.fixture
def read_only() -> Iterator[Callable[[Path], None]]:
    """Makes a folder and all below it read-only (as root: for runs of :func:`real2sim_run`,
    which drop root's override); gives the modes back afterwards."""
    if os.geteuid() == 0 and not sys.platform.startswith("linux"):
        pytest.skip("needs Linux to run a root process that honours file modes")
    changed: list[tuple[Path, int]] = []

    def make(folder: Path) -> None:
        for path in (folder, *folder.rglob("*")):
            mode = path.stat().st_mode
            changed.append((path, mode))
            path.chmod(mode & ~0o222)

    yield make
    for path, mode in reversed(changed):
        path.chmod(mode)


def real2sim_run(*args: Any, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``python -m real2sim ARGS`` as a user runs it, for whom read-only means read-only."""
    environment = {k: v for k, v in os.environ.items() if k not in UNSET_VARIABLES}
    return subprocess.run(
        [sys.executable, "-m", "real2sim", *map(str, args)],
        cwd=cwd,
        env=environment,
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=_without_override if os.geteuid() == 0 else None,
    )


def assert_one_line_error(completed: subprocess.CompletedProcess[str], *fragments: str) -> None:
    assert completed.returncode == 1, (completed.returncode, completed.stderr)
    assert "Traceback" not in completed.stderr, completed.stderr
    assert "internal error" not in completed.stderr, completed.stderr
    errors = [line for line in completed.stderr.splitlines() if line.startswith("error: ")]
    assert errors, completed.stderr
    text = " ".join(completed.stderr.split())
    for fragment in fragments:
        assert fragment in text, (fragment, completed.stderr)


def test_a_read_only_workspace_with_force_is_one_line_and_nothing_half_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, read_only: Callable[[Path], None]
) -> None:
    photos = copy_lab(tmp_path / "lab_photos")
    workspace = photos / WORKSPACE
    monkeypatch.chdir(tmp_path)
    build_json("lab_photos", *FAST)
    index = (workspace / "workspace.json").read_bytes()
    read_only(workspace)

    completed = real2sim_run("build", "lab_photos", "--force", *FAST, cwd=tmp_path)
    assert_one_line_error(completed, str(WORKSPACE), "cannot", "read-only")
    assert (workspace / "workspace.json").read_bytes() == index
    assert not list(workspace.rglob("*.tmp"))


@pytest.mark.parametrize("where", ["default", "here"])
def test_a_read_only_current_folder_is_one_line(
    tmp_path: Path, read_only: Callable[[Path], None], where: str
) -> None:
    folder = tmp_path / "readonly"
    copy_lab(folder / "lab_photos")
    read_only(folder)
    listing = sorted(folder.rglob("*"))
    arguments = ["--workspace", "."] if where == "here" else []
    completed = real2sim_run("build", "lab_photos", *arguments, cwd=folder)
    # The first write names its path: the workspace folder, or the first working copy in it.
    named = "lab_photos/.real2sim: cannot create" if where == "default" else "readonly/images/"
    assert_one_line_error(completed, named, "Permission denied", "--workspace")
    assert sorted(folder.rglob("*")) == listing, "nothing may be left behind"


def test_a_300_character_workspace_name_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    copy_lab(tmp_path / "lab_photos")
    monkeypatch.chdir(tmp_path)
    listing = sorted(tmp_path.rglob("*"))
    name = "w" * 300
    for command in ("build", "ingest"):
        result = invoke(command, "lab_photos", "--workspace", name)
        assert_cli_error(result, "w" * 200 + "...", "name too long", "shorter")
        assert name not in result.stderr, "a user's value is cut, never shown in full"
    assert_cli_error(invoke("log", "--workspace", name), "w" * 200 + "...", "not a real2sim")
    assert sorted(tmp_path.rglob("*")) == listing
