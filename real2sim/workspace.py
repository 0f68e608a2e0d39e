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
document from a killed run is simply rewritten by the next run. One run writes at a time:
every command that writes holds the workspace's lock (:meth:`Workspace.locked`), and every
index update re-reads the index from disk under it, so no run writes back a stale copy.

Later commands find the workspace from the current directory: ``--workspace``, then
``$REAL2SIM_WORKSPACE``, then ``.real2sim/`` here or in a parent folder, then the one
``*/.real2sim/`` in a direct subfolder (so ``real2sim build ./lab_photos`` followed by
``real2sim domify`` from the same place just works).
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any

from real2sim import documents, writing
from real2sim.errors import InputError, WorkspaceError
from real2sim.writing import write_document

WORKSPACE_DIRNAME = ".real2sim"
INDEX_NAME = "workspace.json"
ENVIRONMENT_VARIABLE = "REAL2SIM_WORKSPACE"
OBJECTS_DIRNAME = "objects"
"""Folder (in the workspace or the photo folder) of object cutouts: objects/<name>/*.png."""
OWN_FOLDERS = (
    "images", "revisions", "doms", "composites", "policies", "results", "poses", "detections",
    "colmap", "tag", "previews", "logs", "renders",
)  # fmt: skip
"""The folders real2sim makes in a workspace (the only ones swept of dead runs' leftovers)."""
REVISION_NAME = re.compile(r"head(?:~(\d+))?|r?(\d+)(?:-[a-z-]+)?")
"""What names a revision: head, head~N, r0002, 2, r0002-tag."""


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


class _InWorkspace:
    """A fixed place in a workspace, read as an attribute: ``workspace.images_dir``."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __get__(self, workspace: Workspace | None, owner: type | None = None) -> Path:
        if workspace is None:
            raise AttributeError(f"{self.name}: a place in a workspace, not in the class")
        return workspace.root / self.name


class Workspace:
    """A workspace folder and its index."""

    def __init__(self, root: Path, photos: Path | None = None) -> None:
        self.root = root
        self.index_path = root / INDEX_NAME
        self._index: dict[str, Any] | None = None
        self._new_for = photos
        """The photos a workspace that does not exist yet is for: its index is made on the
        first write (a stage's first output), never before."""
        self.made_by_this_run = False
        """Whether this run's lock made the folder (a failed first ingest removes it again)."""

    # ----------------------------------------------------------------- locations

    images_dir = _InWorkspace("images")
    capture_path = _InWorkspace("capture.json")
    revisions_dir = _InWorkspace("revisions")
    doms_dir = _InWorkspace("doms")
    composites_dir = _InWorkspace("composites")
    policies_dir = _InWorkspace("policies")
    """Trained evaluation policies (real2sim evaluate), named by what they were trained on."""
    results_dir = _InWorkspace("results")
    logs_dir = _InWorkspace("logs")

    def relative(self, path: Path) -> str:
        return Path(os.path.relpath(path, self.root)).as_posix()

    # ----------------------------------------------------------------- index

    @classmethod
    def open_for(cls, root: Path, photos: Path) -> Workspace:
        """The workspace at ``root`` for ``photos``; nothing is created until :meth:`ensure`.

        A workspace made for other photos is refused, so two captures never mix.
        """
        workspace = cls(root, photos)
        if workspace.exists:
            recorded = workspace.photos
            if recorded is not None and recorded.resolve() != photos.resolve():
                raise WorkspaceError(
                    f"{writing.shown(root)}: this workspace belongs to the photos in "
                    f"{writing.shown(recorded)}, not {writing.shown(photos)}. "
                    "Pass another --workspace for this capture."
                )
        return workspace

    @property
    def exists(self) -> bool:
        # os.path.exists, not Path.exists: a name too long to exist is simply not there.
        return os.path.exists(self.index_path)

    @contextlib.contextmanager
    def locked(
        self, *, wait: bool | None = None, on_wait: Callable[[str], None] | None = None
    ) -> Iterator[Workspace]:
        """Hold the workspace's lock while writing it: one writer per workspace.

        Re-entrant in one process; makes the folder if it is missing. Another run holding it
        is waited for (``on_wait`` is told whom for), or, with ``wait=False`` or
        ``$REAL2SIM_NO_WAIT=1``, refused at once with a WorkspaceError. The index is read again
        inside the lock: a copy read before it may be stale.
        """
        with writing.exclusive(self.root, wait=wait, on_wait=on_wait) as made:
            self.made_by_this_run = self.made_by_this_run or made
            self._index = None
            yield self

    @contextlib.contextmanager
    def _editing(self) -> Iterator[dict[str, Any]]:
        """The index as it is on disk now, to change in place; written back on the way out.
        Read, change and write all happen under the lock, so no other run's entry is lost."""
        with self.locked():  # (which drops the cached copy: this one is read from disk)
            index = self.index
            yield index
            # This very dict: a lock taken inside the block has dropped the cached copy.
            self._index = index
            write_document(index, self.index_path)

    def ensure(self, photos: Path) -> None:
        """Make the folder and its index (for ``photos``) if they do not exist yet."""
        with self.locked():
            if self.exists:
                return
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
        """Remove the temporary files that runs no longer alive left: only real2sim's own
        (``.real2sim-<pid>-*.tmp`` of a dead pid), only in the workspace and its own folders
        (--workspace may name a folder that holds the user's files too)."""
        leftovers = writing.dead_temporaries(self.root, recursive=False)
        for name in OWN_FOLDERS:
            leftovers.extend(writing.dead_temporaries(self.root / name))
        removed = 0
        for path in leftovers:
            with contextlib.suppress(OSError):
                path.unlink()
                removed += 1
        return removed

    @property
    def index(self) -> dict[str, Any]:
        if self._index is None and not self.exists and self._new_for is not None:
            self.ensure(self._new_for)
        if self._index is None:  # (another run may have made it while ensure waited)
            index = documents.read_document(self.index_path, expected="workspace")
            check_confined(index, self.index_path)
            self._index = index
        return self._index

    def save(self) -> None:
        write_document(self.index, self.index_path)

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
        with self.locked():
            if self.index.get("head") == revision.id:
                return
            with self._editing() as index:
                index["head"] = revision.id

    def descends_from(self, revision: Revision, ancestor: Revision) -> bool:
        """Whether ``revision`` is ``ancestor`` or was made on top of it (parent by parent)."""
        by_id = {entry.id: entry for entry in self.revisions()}
        current: Revision | None = revision
        seen: set[str] = set()
        while current is not None and current.id not in seen:  # (a damaged index may loop)
            if current.id == ancestor.id:
                return True
            seen.add(current.id)
            current = by_id.get(current.parent) if current.parent is not None else None
        return False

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
        with self._editing() as index:
            numbers = (int(str(entry["id"])[1:5]) for entry in index["revisions"])
            revision_id = f"r{max(numbers, default=0) + 1:04d}-{stage}"
            document["revision"] = revision_id
            document["parent"] = (
                {"revision": parent.id, "sha256": parent.sha256} if parent is not None else None
            )
            path = self.revisions_dir / f"{revision_id}.scene-graph.json"
            write_document(document, path)
            revision = Revision(
                id=revision_id,
                stage=stage,
                file=self.relative(path),
                parent=parent.id if parent is not None else None,
                key=key,
                sha256=documents.sha256_file(path),
            )
            index["revisions"].append(revision.__dict__)
            index["head"] = revision.id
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
                raise InputError(
                    f"{writing.shown(name)}: the workspace has only {len(revisions)} revisions."
                )
            return revisions[position - back]
        number = re.fullmatch(r"r?(\d+)(?:-[a-z-]+)?", name)
        for revision in revisions:
            if revision.id == name or (number and int(revision.id[1:5]) == int(number.group(1))):
                return revision
        known = ", ".join(revision.id for revision in revisions)
        raise InputError(
            f"{writing.shown(name)}: no such revision in {self.root} (revisions: {known})."
        )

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
        with self._editing() as index:
            index["doms"] = [e for e in index["doms"] if e["file"] != entry["file"]]
            index["doms"].append(entry)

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
        with self._editing() as index:
            runs = index.setdefault("outputs", [])
            runs[:] = [r for r in runs if not (r["stage"] == stage and r["key"] == key)]
            runs.append(entry)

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


def is_revision_name(name: str) -> bool:
    """Whether ``name`` is how a revision is named (head, head~1, r0002, 2, r0002-tag): such
    an argument means the revision even when a file of that name is in the current folder."""
    return REVISION_NAME.fullmatch(name) is not None


def check_confined(index: Mapping[str, Any], index_path: Path) -> None:
    """Refuse an index whose entries name files outside the workspace (absolute, or with
    ``..``): nothing real2sim reads or writes through the index may lie outside it."""
    for where, file in _index_files(index):
        posix, windows = PurePosixPath(file), PureWindowsPath(file)
        if posix.is_absolute() or windows.drive or windows.root or ".." in windows.parts:
            raise WorkspaceError(
                f"{writing.shown(index_path)}: entry {where} names the file "
                f"{writing.shown(file)!r}, outside the workspace (absolute, or with '..'). "
                "real2sim only writes paths inside it: restore the index from a backup, or "
                "build the workspace again."
            )


def _index_files(index: Mapping[str, Any]) -> Iterator[tuple[str, str]]:
    """(where, file) for every file the index names: revisions, DOMs, every run's files."""
    for section in ("revisions", "doms"):
        for position, entry in enumerate(index.get(section) or []):
            yield f"{section}[{position}]", str(entry.get("file", ""))
    for position, run in enumerate(index.get("outputs") or []):
        for number, entry in enumerate(run.get("files") or []):
            yield f"outputs[{position}].files[{number}]", str(entry.get("file", ""))


def stage_key(stage: str, params: Mapping[str, Any], inputs: Mapping[str, str]) -> str:
    """What a stage's result depends on; equal keys mean the stored result is still right."""
    return documents.sha256_json({"stage": stage, "params": dict(params), "inputs": dict(inputs)})


def default_root(photos: Path) -> Path:
    return photos / WORKSPACE_DIRNAME


def discover(explicit: Path | None = None, start: Path | None = None) -> Workspace:
    """Find the workspace a command should use (see the module docstring for the order)."""
    if explicit is not None:
        # os.path.exists: a name too long to exist is not a workspace, not an OSError.
        candidate = (
            explicit / WORKSPACE_DIRNAME
            if os.path.exists(explicit / WORKSPACE_DIRNAME / INDEX_NAME)
            else explicit
        )
        if not os.path.exists(candidate / INDEX_NAME):
            raise WorkspaceError(
                f"{writing.shown(explicit)}: not a real2sim workspace (no {INDEX_NAME}). "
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
