"""Where a capture's state lives: the workspace folder, its scene-graph revisions and DOMs.

A workspace is a folder (by default ``.real2sim/`` inside the photo folder) holding::

    workspace.json            the index: photo folder, revisions, DOMs (real2sim/workspace)
    capture.json              the capture document of the last ingest
    images/                   downscaled working copies, named by the original's sha256
    revisions/r0001-ingest.scene-graph.json, r0002-tag.scene-graph.json, ...
    doms/semi-routine-r0001-<key>.dom.json, ...
    policies/ppo-<key>.zip    policies real2sim evaluate trained (reused while the DOM is the same)
    results/r0001-<key>.results.json   real2sim evaluate's results, with .table.md/.csv, .rcs.png

Each stage writes its document atomically first and then the index atomically, so a kill at
any moment leaves either the old or the new state, never a half-written one; an orphaned
document from a killed run is simply rewritten by the next run.

Later commands find the workspace from the current directory: ``--workspace``, then
``$REAL2SIM_WORKSPACE``, then ``.real2sim/`` here or in a parent folder, then the one
``*/.real2sim/`` in a direct subfolder (so ``real2sim build ./lab_photos`` followed by
``real2sim domify`` from the same place just works).
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.errors import InputError, WorkspaceError

WORKSPACE_DIRNAME = ".real2sim"
INDEX_NAME = "workspace.json"
ENVIRONMENT_VARIABLE = "REAL2SIM_WORKSPACE"
OBJECTS_DIRNAME = "objects"
"""Folder (in the workspace or the photo folder) of object cutouts: objects/<name>/*.png."""


@dataclass(frozen=True)
class Revision:
    id: str
    """"r0002-tag": a running number and the stage that wrote it."""
    stage: str
    file: str
    """Path relative to the workspace."""
    parent: str | None
    key: str
    """Hash of the stage, its parameters and its inputs: equal keys mean nothing to redo."""
    sha256: str


class Workspace:
    """A workspace folder and its index."""

    def __init__(self, root: Path, photos: Path | None = None) -> None:
        self.root = root
        self.index_path = root / INDEX_NAME
        self._index: dict[str, Any] | None = None
        self._new_for = photos
        """The photos a workspace that does not exist yet is for: its index is made on the
        first write (a stage's first output), never before."""

    # ----------------------------------------------------------------- locations

    @property
    def images_dir(self) -> Path:
        return self.root / "images"

    @property
    def capture_path(self) -> Path:
        return self.root / "capture.json"

    @property
    def revisions_dir(self) -> Path:
        return self.root / "revisions"

    @property
    def doms_dir(self) -> Path:
        return self.root / "doms"

    @property
    def composites_dir(self) -> Path:
        return self.root / "composites"

    @property
    def policies_dir(self) -> Path:
        """Trained evaluation policies (real2sim evaluate), named by what they were trained on."""
        return self.root / "policies"

    @property
    def results_dir(self) -> Path:
        return self.root / "results"

    @property
    def logs_dir(self) -> Path:
        return self.root / "logs"

    def relative(self, path: Path) -> str:
        return Path(os.path.relpath(path, self.root)).as_posix()

    # ----------------------------------------------------------------- index

    @classmethod
    def open_for(cls, root: Path, photos: Path) -> Workspace:
        """The workspace at ``root`` for ``photos``; nothing is created until :meth:`ensure`.

        A workspace made for other photos is refused, so two captures never mix.
        """
        workspace = cls(root, photos)
        if workspace.index_path.exists():
            recorded = workspace.photos
            if recorded is not None and recorded.resolve() != photos.resolve():
                raise WorkspaceError(
                    f"{root}: this workspace belongs to the photos in {recorded}, not {photos}. "
                    "Pass another --workspace for this capture."
                )
        return workspace

    @property
    def exists(self) -> bool:
        return self.index_path.exists()

    def ensure(self, photos: Path) -> None:
        """Make the folder and its index (for ``photos``) if they do not exist yet."""
        if self.exists:
            return
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise WorkspaceError(
                f"{self.root}: cannot create the workspace ({error.strerror}). "
                "Pass --workspace DIR somewhere writable."
            ) from None
        photos_entry = os.path.relpath(photos.resolve(), self.root.resolve())
        self._index = documents.new_document(
            "workspace",
            params={},
            photos=Path(photos_entry).as_posix(),
            head=None,
            revisions=[],
            doms=[],
            outputs=[],
        )
        self.save()

    def sweep_temporary_files(self) -> int:
        """Remove the temporary files a killed run left (one run per workspace at a time)."""
        removed = 0
        if not self.root.is_dir():
            return removed
        # Only real2sim's own folders: --workspace may name a folder that holds other files.
        candidates = [*self.root.glob(".*.tmp")]
        folders = (
            self.images_dir,
            self.revisions_dir,
            self.doms_dir,
            self.composites_dir,
            self.policies_dir,
            self.results_dir,
        )
        for folder in folders:
            candidates.extend(folder.rglob(".*.tmp"))
        for path in candidates:
            with contextlib.suppress(OSError):
                path.unlink()
                removed += 1
        return removed

    @property
    def index(self) -> dict[str, Any]:
        if self._index is None:
            if not self.index_path.exists() and self._new_for is not None:
                self.ensure(self._new_for)
            else:
                self._index = documents.read_document(self.index_path, expected="workspace")
        assert self._index is not None
        return self._index

    def save(self) -> None:
        documents.write_document(self.index, self.index_path)

    @property
    def photos(self) -> Path | None:
        entry = self.index.get("photos")
        if entry is None:
            return None
        path = Path(entry)
        return path if path.is_absolute() else (self.root / path)

    # ----------------------------------------------------------------- revisions

    def revisions(self) -> list[Revision]:
        return [Revision(**entry) for entry in self.index["revisions"]]

    def head(self) -> Revision | None:
        """The revision later commands use: the one the last build or ingest ended on."""
        revisions = self.revisions()
        pointer = self.index.get("head")
        for revision in revisions:
            if revision.id == pointer:
                return revision
        return revisions[-1] if revisions else None

    def set_head(self, revision: Revision) -> None:
        """Point ``head`` at ``revision``; writes the index only when it changes."""
        if self.index.get("head") != revision.id:
            self.index["head"] = revision.id
            self.save()

    def find_revision(self, stage: str, key: str) -> Revision | None:
        """The newest revision that ``stage`` wrote with exactly ``key``, if its file is intact."""
        for revision in reversed(self.revisions()):
            if revision.stage == stage and revision.key == key:
                path = self.root / revision.file
                if path.exists() and documents.sha256_file(path) == revision.sha256:
                    return revision
        return None

    def add_revision(
        self, stage: str, document: dict[str, Any], key: str, parent: Revision | None
    ) -> Revision:
        """Write ``document`` as the next scene-graph revision and record it in the index."""
        revisions = self.revisions()
        number = max((int(r.id[1:5]) for r in revisions), default=0) + 1
        revision_id = f"r{number:04d}-{stage}"
        document["revision"] = revision_id
        document["parent"] = (
            {"revision": parent.id, "sha256": parent.sha256} if parent is not None else None
        )
        path = self.revisions_dir / f"{revision_id}.scene-graph.json"
        documents.write_document(document, path)
        revision = Revision(
            id=revision_id,
            stage=stage,
            file=self.relative(path),
            parent=parent.id if parent is not None else None,
            key=key,
            sha256=documents.sha256_file(path),
        )
        self.index["revisions"].append(revision.__dict__)
        self.index["head"] = revision.id
        self.save()
        return revision

    def resolve_revision(self, name: str) -> Revision:
        """ "head", "head~1", "r0002", "r0002-tag" or "2" -> the revision."""
        revisions = self.revisions()
        if not revisions:
            raise WorkspaceError(
                f"{self.root}: no scene-graph revisions yet; run 'real2sim build'."
            )
        match = re.fullmatch(r"head(?:~(\d+))?", name)
        if match:
            # head~N counts back from head in the order the revisions were written.
            head = self.head()
            position = revisions.index(head) if head is not None else len(revisions) - 1
            back = int(match.group(1) or 0)
            if back > position:
                raise InputError(f"{name}: the workspace has only {len(revisions)} revisions.")
            return revisions[position - back]
        number = re.fullmatch(r"r?(\d+)(?:-[a-z-]+)?", name)
        for revision in revisions:
            if revision.id == name or (number and int(revision.id[1:5]) == int(number.group(1))):
                return revision
        known = ", ".join(revision.id for revision in revisions)
        raise InputError(f"{name}: no such revision in {self.root} (revisions: {known}).")

    def revision_path(self, revision: Revision) -> Path:
        return self.root / revision.file

    # ----------------------------------------------------------------- DOMs

    def dom_path(self, scenario: str, revision: Revision, key: str) -> Path:
        return self.doms_dir / f"{scenario}-{revision.id.split('-')[0]}-{key[:8]}.dom.json"

    def find_dom(self, key: str) -> Path | None:
        for entry in reversed(self.index["doms"]):
            path = self.root / entry["file"]
            if (
                entry["key"] == key
                and path.exists()
                and documents.sha256_file(path) == entry["sha256"]
            ):
                return path
        return None

    def add_dom(self, path: Path, key: str, revision: Revision, scenario: str) -> None:
        entry = {
            "file": self.relative(path),
            "key": key,
            "revision": revision.id,
            "scenario": scenario,
            "sha256": documents.sha256_file(path),
        }
        self.index["doms"] = [e for e in self.index["doms"] if e["file"] != entry["file"]]
        self.index["doms"].append(entry)
        self.save()

    # ----------------------------------------------------------------- every output

    def revision_by_id(self, revision_id: str) -> Revision | None:
        return next((r for r in self.revisions() if r.id == revision_id), None)

    def runs(self) -> list[dict[str, Any]]:
        """Every recorded stage run, oldest first: stage, key, parent, the revision it made,
        its files (kind, path, sha256), figures and warnings."""
        if not self.exists and self._index is None:
            return []
        return list(self.index.get("outputs", []))

    def find_run(self, stage: str, key: str) -> dict[str, Any] | None:
        """The newest run of ``stage`` with exactly ``key`` whose files are all intact."""
        for run in reversed(self.runs()):
            if run["stage"] == stage and run["key"] == key and self._intact(run):
                return run
        return None

    def _intact(self, run: Mapping[str, Any]) -> bool:
        for entry in run["files"]:
            path = self.root / entry["file"]
            if not path.is_file() or documents.sha256_file(path) != entry["sha256"]:
                return False
        return True

    def record_run(
        self,
        *,
        stage: str,
        key: str,
        parent: str | None,
        revision: str | None,
        files: Mapping[str, Path],
        figures: Mapping[str, Any],
        warnings: list[str],
        output: str | None,
    ) -> None:
        """Register one stage run and every file it wrote (written before: a kill between the
        two leaves an orphan file that the next run rewrites, never an entry without a file)."""
        entry = {
            "stage": stage,
            "key": key,
            "parent": parent,
            "revision": revision,
            "output": output,
            "files": [
                {"kind": kind, "file": self.relative(path), "sha256": documents.sha256_file(path)}
                for kind, path in files.items()
            ],
            "figures": {k: v for k, v in figures.items() if k != "warnings"},
            "warnings": list(warnings),
        }
        runs = self.index.setdefault("outputs", [])
        runs[:] = [r for r in runs if not (r["stage"] == stage and r["key"] == key)]
        runs.append(entry)
        self.save()

    def output_of(self, revision: Revision, kind: str) -> Path | None:
        """The ``kind`` document (detections, poses, ...) recorded with the run that made
        ``revision``, if any."""
        for run in reversed(self.runs()):
            if run.get("revision") == revision.id:
                for entry in run["files"]:
                    if entry["kind"] == kind:
                        return self.root / entry["file"]
        return None

    def output_in_chain(self, revision: Revision, kind: str) -> Path | None:
        """The ``kind`` document of the newest revision at or above ``revision``."""
        current: Revision | None = revision
        while current is not None:
            found = self.output_of(current, kind)
            if found is not None:
                return found
            current = self.revision_by_id(current.parent) if current.parent else None
        return None

    def outputs_of_kind(self, kind: str) -> list[dict[str, Any]]:
        """Every recorded file of ``kind``, oldest first, each with its run's stage and key."""
        found = []
        for run in self.runs():
            for entry in run["files"]:
                if entry["kind"] == kind:
                    found.append({**entry, "stage": run["stage"], "key": run["key"], "run": run})
        return found

    def output_path(
        self,
        kind: str,
        key: str,
        document: Mapping[str, Any] | None = None,
        parent: Revision | None = None,
    ) -> Path:
        """Where a stage's ``kind`` document goes in the workspace."""
        if kind == "capture":
            return self.capture_path
        if kind == "dom":
            assert document is not None and parent is not None
            return self.dom_path(str(document["params"]["scenario"]), parent, key)
        folder = {"poses": "poses", "detections": "detections", "results": "results"}.get(
            kind, kind
        )
        return self.root / folder / f"{key[:16]}.{kind}.json"


def stage_key(stage: str, params: Mapping[str, Any], inputs: Mapping[str, str]) -> str:
    """What a stage's result depends on; equal keys mean the stored result is still right."""
    return documents.sha256_json({"stage": stage, "params": dict(params), "inputs": dict(inputs)})


def default_root(photos: Path) -> Path:
    return photos / WORKSPACE_DIRNAME


def discover(explicit: Path | None = None, start: Path | None = None) -> Workspace:
    """Find the workspace a command should use (see the module docstring for the order)."""
    if explicit is not None:
        candidate = (
            explicit / WORKSPACE_DIRNAME
            if (explicit / WORKSPACE_DIRNAME / INDEX_NAME).exists()
            else explicit
        )
        if not (candidate / INDEX_NAME).exists():
            raise WorkspaceError(
                f"{explicit}: not a real2sim workspace (no {INDEX_NAME}). "
                "Run 'real2sim build PHOTOS' (or 'real2sim ingest PHOTOS') first."
            )
        return Workspace(candidate)
    from_environment = os.environ.get(ENVIRONMENT_VARIABLE)
    if from_environment:
        return discover(Path(from_environment))
    here = (start or Path.cwd()).resolve()
    for folder in (here, *here.parents):
        if (folder / INDEX_NAME).exists() and folder.name == WORKSPACE_DIRNAME:
            return Workspace(folder)
        if (folder / WORKSPACE_DIRNAME / INDEX_NAME).exists():
            return Workspace(folder / WORKSPACE_DIRNAME)
    try:
        children = sorted(
            child / WORKSPACE_DIRNAME
            for child in here.iterdir()
            if child.is_dir() and (child / WORKSPACE_DIRNAME / INDEX_NAME).exists()
        )
    except OSError:
        children = []
    if len(children) == 1:
        return Workspace(children[0])
    if len(children) > 1:
        listed = ", ".join(str(child.parent.relative_to(here)) for child in children)
        raise WorkspaceError(
            f"several workspaces here ({listed}); choose one with --workspace DIR."
        )
    raise WorkspaceError(
        f"no real2sim workspace in {here}, its parents or its subfolders. Run "
        "'real2sim build PHOTOS' first, or pass --workspace DIR (or a document file)."
    )
