"""The stage interface and the one runner every stage goes through (``build`` and the commands).

A stage is an object with a ``name`` and two functions:

- ``params(config, inputs, out_dir) -> dict``: what its result depends on besides the
  inputs' bytes (cheap: no image is read, no model is loaded);
- ``run(config, inputs, out_dir, progress) -> Output``: reads the documents it is given,
  writes files only below ``out_dir``, returns its documents, figures and warnings.

:func:`run_stage` keys the work (stage, params, the inputs' sha256), returns the recorded
output *before any work* when the workspace knows the key, else runs the stage, writes the
documents it returned (atomically) and records every output in the workspace index. Key, skip,
work, record: the order of hloc's ``extract_features.main``, all of it under the workspace's
lock (one writer per workspace).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from real2sim import documents
from real2sim.errors import StageNotRun
from real2sim.workspace import stage_key
from real2sim.writing import write_document

if TYPE_CHECKING:
    from real2sim.workspace import Revision, Workspace

Progress = Callable[[int, int], None]
"""``progress(done, total)``: how a stage reports its loop (the CLI draws a bar from it)."""


class Status(StrEnum):
    """What a stage did; the same four words everywhere (tables, ``--json``, the index)."""

    DONE = "done"
    """The work was done and its outputs written."""
    UNCHANGED = "unchanged"
    """Inputs and parameters were seen before: the recorded outputs are returned, no work."""
    SKIPPED = "skipped"
    """Not asked for, or not possible here (no detector weights); the graph goes on without it."""
    FAILED = "failed"
    """Tried and failed (no pose model); the pipeline goes on where it can."""


STATUS_COLOURS: dict[Status, str] = {
    Status.DONE: "green",
    Status.UNCHANGED: "cyan",
    Status.SKIPPED: "dim",
    Status.FAILED: "yellow",
}


@dataclass(frozen=True)
class Input:
    """One thing a stage reads: a document, a file or a folder, named by its content."""

    kind: str
    """The document kind ("capture", "scene-graph", "detections", ...) or "photos", "habits",
    "cutouts" for what is not a real2sim document."""
    path: Path
    sha256: str
    """Of the file's bytes; for a folder, of its listing (names, sizes, modification times)."""
    name: str
    """How documents and keys refer to it: the path relative to the workspace, usually."""
    keyed: bool = True
    """False for what a stage only reuses (the previous capture): not part of the key."""

    def entry(self) -> dict[str, Any]:
        """As a document's ``inputs`` entry."""
        return {"path": self.name, "sha256": self.sha256, "kind": self.kind}

    def read(self, expected: str | tuple[str, ...] | None = None) -> dict[str, Any]:
        return documents.read_document(self.path, expected=expected or self.kind)


Inputs = Mapping[str, Input]
"""A stage's inputs by role ("graph", "capture", "detections", "photos", ...)."""


@dataclass
class Output:
    """What a stage returns; the runner writes ``documents`` and records everything."""

    documents: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Documents by kind, for the runner to write: the primary one ("scene-graph", "capture",
    "dom", "results") last; each other one is written first and added to its ``inputs``."""
    written: dict[str, Path] = field(default_factory=dict)
    """Documents the stage wrote itself below ``out_dir`` (composites.json), by kind."""
    figures: dict[str, Any] = field(default_factory=dict)
    """Counts for the summary table and ``--json``."""
    warnings: list[str] = field(default_factory=list)
    status: Status = Status.DONE
    """A stage may end SKIPPED or FAILED (with the reason in ``detail`` and ``warnings``)."""
    detail: str = ""
    unchanged_detail: str = ""
    """The note when the work made exactly the documents already there ("nothing changed")."""


class Stage(Protocol):
    """What :func:`run_stage` needs of a stage (see the module docstring).

    ``name`` is the stage's name in keys and revision ids ("tag" -> r0002-tag); ``folder``
    its folder in the workspace, the ``out_dir`` it may write in. A stage may also have a
    ``label`` (its name in reports when that differs), an ``up_to_date`` note, a
    ``figures_when_unchanged`` method and a ``run_folder(config, out_dir, key)`` method: the
    folder of one run below ``out_dir`` (composites/<object>/<key>), so that a run with other
    parameters never overwrites the files an older revision records. ``params`` or ``run``
    raise StageNotRun when the stage cannot run and is not required.
    """

    @property
    def name(self) -> str: ...

    @property
    def folder(self) -> str: ...

    def params(self, config: Any, inputs: Inputs, out_dir: Path) -> dict[str, Any]: ...

    def run(
        self, config: Any, inputs: Inputs, out_dir: Path, progress: Progress | None
    ) -> Output: ...


@dataclass
class StageReport:
    """What one stage did, for the summary table and ``--json``."""

    stage: str
    status: Status
    detail: str = ""
    figures: dict[str, Any] = field(default_factory=dict)
    output: str | None = None
    """The main file written or found, relative to the workspace."""
    warnings: list[str] = field(default_factory=list)
    files: dict[str, str] = field(default_factory=dict)
    """Every document recorded for this run, by kind, relative to the workspace."""

    def as_json(self) -> dict[str, Any]:
        return {
            "stage": self.stage,
            "status": str(self.status),
            "detail": self.detail,
            # Warnings sit with the figures, as in the table; only where there are some.
            "figures": {**self.figures, **({"warnings": self.warnings} if self.warnings else {})},
            "output": self.output,
        }


@dataclass
class StageResult:
    """The report and where the results are: the revision the next stage starts from."""

    report: StageReport
    revision: Revision | None
    """The scene-graph revision this stage made or found (its parent when it made none)."""
    paths: dict[str, Path] = field(default_factory=dict)
    """Every recorded document by kind, absolute."""


def workspace_input(workspace: Workspace, path: Path, kind: str) -> Input:
    """A file in (or outside) the workspace as an input; paths inside it are recorded relative
    to it, so documents do not depend on where the workspace lives."""
    return Input(kind, path, documents.sha256_file(path), workspace.relative(path))


def revision_input(workspace: Workspace, revision: Revision) -> Input:
    return Input("scene-graph", workspace.revision_path(revision), revision.sha256, revision.file)


def folder_fingerprint(folder: Path, skip: tuple[Path, ...] = ()) -> str:
    """A digest of what a folder holds (relative names, sizes, modification times), without
    reading any file: a cheap key for "did the photos change"."""
    skipped = {os.path.normcase(os.path.abspath(path)) for path in skip}
    listing: list[tuple[str, int, int]] = []
    root = os.path.abspath(folder)
    for current, folders, files in os.walk(root, followlinks=False):
        folders[:] = sorted(
            name for name in folders if os.path.normcase(os.path.join(current, name)) not in skipped
        )
        for name in sorted(files):
            path = os.path.join(current, name)
            try:
                status = os.stat(path)
            except OSError:
                status = None
            relative = os.path.relpath(path, root).replace(os.sep, "/")
            listing.append(
                (relative, status.st_size, status.st_mtime_ns) if status else (relative, -1, -1)
            )
    return documents.sha256_json(listing)


def run_stage(
    workspace: Workspace,
    stage: Stage,
    config: Any,
    inputs: Inputs,
    *,
    parent: Revision | None = None,
    output: Path | None = None,
    force: bool = False,
    progress: Progress | None = None,
) -> StageResult:
    """Key, then the recorded output if the key is known (no work at all), else run and record.

    ``parent`` is the revision a new scene-graph revision descends from. ``output`` (an
    explicit ``-o``) is where the primary document goes instead; it is then not recorded.
    Holds the workspace's lock throughout: the index read to skip is the one recorded to.
    """
    with workspace.locked():
        return _run_locked(workspace, stage, config, inputs, parent, output, force, progress)


def _run_locked(
    workspace: Workspace,
    stage: Stage,
    config: Any,
    inputs: Inputs,
    parent: Revision | None,
    output: Path | None,
    force: bool,
    progress: Progress | None,
) -> StageResult:
    record = output is None
    out_dir = workspace.root / stage.folder
    try:
        params = stage.params(config, inputs, out_dir)
    except StageNotRun as reason:
        report = StageReport(
            report_name(stage), Status(reason.status), reason.detail, warnings=[str(reason)]
        )
        return StageResult(report, parent)
    key = stage_key(
        stage.name,
        params,
        {entry.name: entry.sha256 for entry in inputs.values() if entry.keyed},
    )
    if not force and record:
        found = workspace.find_run(stage.name, key)
        if found is not None:
            return _recorded(workspace, stage, found, parent)
    run_folder = getattr(stage, "run_folder", None)
    if run_folder is not None:
        out_dir = run_folder(config, out_dir, key)
    try:
        made = stage.run(config, inputs, out_dir, progress)
    except StageNotRun as reason:
        report = StageReport(
            report_name(stage), Status(reason.status), reason.detail, warnings=[str(reason)]
        )
        return StageResult(report, parent)
    return _record(workspace, stage, key, made, parent, output)


def report_name(stage: Stage) -> str:
    """The stage's name in tables ("graph" for the revision that the ingest stage names)."""
    return getattr(stage, "label", stage.name)


def _recorded(
    workspace: Workspace, stage: Stage, run: Mapping[str, Any], parent: Revision | None
) -> StageResult:
    revision = workspace.revision_by_id(run["revision"]) if run.get("revision") else parent
    files = {entry["kind"]: entry["file"] for entry in run["files"]}
    if run.get("revision") and revision is not None:
        detail = f"revision {revision.id} is up to date"
    else:
        detail = getattr(stage, "up_to_date", "up to date")
    figures = dict(run.get("figures", {}))
    # What this run did (no work), where the stage can say it: "decoded 0, reused 14".
    adjust = getattr(stage, "figures_when_unchanged", None)
    if adjust is not None:
        figures = adjust(figures)
    report = StageReport(
        report_name(stage),
        Status.UNCHANGED,
        detail,
        figures,
        run.get("output"),
        list(run.get("warnings", [])),
        files,
    )
    paths = {kind: workspace.root / file for kind, file in files.items()}
    return StageResult(report, revision, paths)


def _record(
    workspace: Workspace,
    stage: Stage,
    key: str,
    output: Output,
    parent: Revision | None,
    explicit: Path | None,
) -> StageResult:
    record = explicit is None
    status = Status.DONE
    written: dict[str, Path] = dict(output.written)
    kinds = list(output.documents)
    primary_kind = kinds[-1] if kinds else None
    for kind in kinds[:-1]:
        path = workspace.output_path(kind, key)
        write_document(output.documents[kind], path)
        written[kind] = path
    revision: Revision | None = parent
    main: Path | None = None
    if primary_kind is not None:
        document = output.documents[primary_kind]
        extra = [
            {"path": workspace.relative(path), "sha256": documents.sha256_file(path), "kind": kind}
            for kind, path in written.items()
            if kind in kinds[:-1]
        ]
        if extra:
            document["inputs"] = [*document.get("inputs", []), *extra]
        if primary_kind == "scene-graph" and record:
            revision = workspace.add_revision(stage.name, document, key, parent=parent)
            main = workspace.revision_path(revision)
        else:
            main = explicit or workspace.output_path(primary_kind, key, document, parent)
            same = not _write_if_changed(document, main)
            if same and not output.written and len(kinds) == 1:
                status = Status.UNCHANGED
            if primary_kind == "dom" and record and parent is not None:
                workspace.add_dom(main, key, parent, str(document["params"]["scenario"]))
        written[primary_kind] = main
    elif output.written:
        main = next(iter(output.written.values()))
    files = {
        kind: str(path) if path == explicit else workspace.relative(path)
        for kind, path in written.items()
    }
    shown = (str(main) if explicit else workspace.relative(main)) if main is not None else None
    made = f"revision {revision.id}" if revision is not None and revision is not parent else ""
    detail = "; ".join(part for part in (made, output.detail) if part)
    if status is Status.UNCHANGED:
        detail = output.unchanged_detail or detail
    report = StageReport(
        report_name(stage), status, detail, output.figures, shown, output.warnings, files
    )
    if record:
        # Recorded as a run that found everything done, so the index does not depend on how
        # much of the work an earlier, interrupted run had already left behind.
        adjust = getattr(stage, "figures_when_unchanged", None)
        workspace.record_run(
            stage=stage.name,
            key=key,
            parent=parent.id if parent is not None else None,
            revision=revision.id if revision is not None and revision is not parent else None,
            files={kind: path for kind, path in written.items()},
            figures=adjust(output.figures) if adjust else output.figures,
            warnings=output.warnings,
            output=shown,
        )
    return StageResult(report, revision, written)


def _write_if_changed(document: Mapping[str, Any], path: Path) -> bool:
    """Write ``document`` unless ``path`` already holds exactly these bytes (so a re-run that
    made the same document rewrites no file); True when it wrote."""
    try:
        if path.read_text(encoding="utf-8") == documents.dumps(document):
            return False
    except (OSError, UnicodeDecodeError):
        pass
    write_document(document, path)
    return True


# --------------------------------------------------------------------------- configs


def field_docs(config_class: type) -> dict[str, str]:
    """The docstring under each field of a Config dataclass: the one description of each
    option, which the command line's ``--help`` shows too."""
    return dict(_field_docs(config_class))


@functools.cache
def _field_docs(config_class: type) -> tuple[tuple[str, str], ...]:
    import ast
    import inspect
    import itertools
    import textwrap

    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(config_class)))
    except (OSError, TypeError):  # no source (a frozen build): no help text, not an error
        return ()
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    found: list[tuple[str, str]] = []
    for statement, following in itertools.pairwise(body):
        if (
            isinstance(statement, ast.AnnAssign)
            and isinstance(statement.target, ast.Name)
            and isinstance(following, ast.Expr)
            and isinstance(following.value, ast.Constant)
            and isinstance(following.value.value, str)
        ):
            text = " ".join(following.value.value.split())
            found.append((statement.target.id, text))
    return tuple(found)


def option_help(config_class: type, name: str, extra: str = "") -> str:
    """A field's docstring as ``--help`` text (rich markup escaped), plus ``extra``."""
    text = field_docs(config_class).get(name, "")
    text = text.replace("[", "\\[")
    return f"{text} {extra}".strip()


def default_of(config_class: type, name: str) -> Any:
    """A field's default, so the command line writes no default a second time."""
    import dataclasses

    for entry in dataclasses.fields(config_class):
        if entry.name == name:
            if entry.default is not dataclasses.MISSING:
                return entry.default
            if entry.default_factory is not dataclasses.MISSING:
                return entry.default_factory()
    raise KeyError(f"{config_class.__name__} has no field {name!r} with a default")
