"""Which DOMs ``real2sim evaluate`` scores, and the workspace they belong to.

DOMs come from files (or folders of ``*.dom.json``) or, with none given, from the workspace:
the DOMs of the graph revision that was domified last, the newest one per scenario. A DOM file
inside a workspace (``.../.real2sim/doms/x.dom.json``) makes that the run's workspace, so its
results and policies are kept and recorded there.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim import workspace as workspaces
from real2sim.errors import InputError
from real2sim.evaluate.groups import group_doms
from real2sim.strict_json import cut


@dataclass
class EvaluationSources:
    """The DOMs to evaluate, grouped by graph, and where they came from."""

    groups: list[dict[str, Mapping[str, Any]]]
    inputs: list[dict[str, Any]]
    """The results document's ``inputs``: path (relative to the workspace when in one), sha256
    and kind of each DOM file."""
    workspace: workspaces.Workspace | None
    label: str
    """A short name for default output files: the revision or the graph's name."""
    warnings: list[str] = field(default_factory=list)
    paths: list[Path] = field(default_factory=list)
    """The DOM files, in the order of ``inputs``."""
    revision: str | None = None
    """The scene-graph revision the DOMs were made from, when the workspace records it."""
    names: list[str | None] = field(default_factory=list)
    """Per group, the file name of its first DOM (how a graph without a name is called)."""
    group_paths: list[list[Path]] = field(default_factory=list)
    """Per group, its DOM files (in the group's scenario order): where perception looks."""


def workspace_of(path: Path) -> workspaces.Workspace | None:
    """The workspace a file lies in, if any (``.../.real2sim/doms/x.dom.json``)."""
    for folder in path.resolve().parents:
        if (
            folder.name == workspaces.WORKSPACE_DIRNAME
            and (folder / workspaces.INDEX_NAME).exists()
        ):
            return workspaces.Workspace(folder)
    return None


def _expand(argument: str) -> list[Path]:
    path = Path(argument)
    if path.is_dir():
        found = sorted(path.glob("*.dom.json"))
        if not found:
            raise InputError(
                f"{cut(str(path))}: a folder without DOMs (*.dom.json); give DOM files."
            )
        return found
    if not path.exists():
        raise InputError(
            f"{cut(str(path))}: no such file. Give DOM files (made by 'real2sim domify'), or "
            "none to use the workspace's DOMs."
        )
    return [path]


def _group_paths(
    groups: Sequence[Mapping[str, Mapping[str, Any]]],
    documents_read: Sequence[Mapping[str, Any]],
    paths: Sequence[Path],
) -> list[list[Path]]:
    """Each group's DOM files, in the group's order (its documents are the ones read)."""
    found: list[list[Path]] = []
    for group in groups:
        mine = [
            paths[i]
            for document in group.values()
            for i, read in enumerate(documents_read)
            if read is document
        ]
        found.append(mine)
    return found


def _group_names(group_paths: Sequence[Sequence[Path]]) -> list[str | None]:
    """The file name of each group's first DOM."""
    return [paths[0].name if paths else None for paths in group_paths]


def _graph_label(groups: Sequence[Mapping[str, Mapping[str, Any]]]) -> str:
    if len(groups) != 1:
        return "evaluation"
    any_dom = next(iter(groups[0].values()))
    name = str(any_dom["graph"].get("graph", {}).get("name") or "evaluation")
    return re.sub(r"[^\w.-]+", "_", name).strip("._") or "evaluation"


def _read_dom(path: Path) -> dict[str, Any]:
    document = documents.read_document(path)
    kind = documents.kind_of(document)
    if kind == "scene-graph":
        raise InputError(
            f"{path}: a scene graph, not a DOM. Make DOMs from it first, e.g. 'real2sim domify "
            f"{path} --scenario semi-routine', and evaluate those."
        )
    if kind != "dom":
        raise InputError(f"{path}: a real2sim/{kind} document, not a DOM (real2sim/dom).")
    return document


def _revision_of(workspace: workspaces.Workspace, paths: Sequence[Path]) -> str | None:
    """The revision the workspace records for these DOM files, when it is one and the same."""
    wanted = {path.resolve() for path in paths}
    revisions = {
        str(entry["revision"])
        for entry in workspace.index.get("doms", [])
        if (workspace.root / entry["file"]).resolve() in wanted
    }
    return next(iter(revisions)) if len(revisions) == 1 else None


def load_from_files(arguments: Sequence[str]) -> EvaluationSources:
    paths = [path for argument in arguments for path in _expand(argument)]
    loaded = [_read_dom(path) for path in paths]
    groups = group_doms(loaded, [str(path) for path in paths])
    owners = {ws.root.resolve() for ws in map(workspace_of, paths) if ws is not None}
    workspace = workspaces.Workspace(next(iter(owners))) if len(owners) == 1 else None
    group_paths = _group_paths(groups, loaded, paths)
    return EvaluationSources(
        groups=groups,
        inputs=[documents.file_input(path, "dom") for path in paths],
        workspace=workspace,
        label=_graph_label(groups),
        paths=paths,
        revision=_revision_of(workspace, paths) if workspace is not None else None,
        names=_group_names(group_paths),
        group_paths=group_paths,
    )


def load_from_workspace(workspace: workspaces.Workspace) -> EvaluationSources:
    """The DOMs of the revision domified last, the newest per scenario, of one T."""
    entries = list(workspace.index.get("doms", []))
    if not entries:
        raise InputError(
            f"{workspace.root}: no DOMs yet. Make one with 'real2sim domify --scenario "
            "semi-routine' (or 'real2sim build'), or give DOM files."
        )
    revision = entries[-1]["revision"]
    newest: dict[str, dict[str, Any]] = {}
    for entry in entries:
        if entry["revision"] == revision:
            newest[entry["scenario"]] = entry  # later entries are newer
    warnings: list[str] = []
    chosen: list[tuple[Path, dict[str, Any]]] = []
    for scenario, entry in newest.items():
        path = workspace.root / entry["file"]
        if not path.is_file():
            warnings.append(f"{path}: listed in the workspace but missing; left out.")
            continue
        if scenario == "mixed":
            warnings.append(
                f"{path}: its objects follow several scenarios; left out (evaluate one scenario "
                "per DOM)."
            )
            continue
        chosen.append((path, documents.read_document(path, expected="dom")))
    if not chosen:
        raise InputError(
            f"{workspace.root}: none of the DOMs of revision {revision} can be evaluated; run "
            "'real2sim domify --scenario semi-routine' again."
        )
    # One T per graph: keep the DOMs with the T of the newest one.
    steps = int(chosen[-1][1]["steps"])
    for path, document in chosen:
        if int(document["steps"]) != steps:
            warnings.append(f"{path}: T={document['steps']}, not {steps}; left out.")
    chosen = [(path, document) for path, document in chosen if int(document["steps"]) == steps]
    groups = group_doms([d for _, d in chosen], [str(p) for p, _ in chosen])
    group_paths = _group_paths(groups, [d for _, d in chosen], [p for p, _ in chosen])
    return EvaluationSources(
        groups=groups,
        inputs=[
            {"path": workspace.relative(path), "sha256": documents.sha256_file(path), "kind": "dom"}
            for path, _ in chosen
        ],
        workspace=workspace,
        label=revision.split("-")[0],
        warnings=warnings,
        paths=[path for path, _ in chosen],
        revision=str(revision),
        names=_group_names(group_paths),
        group_paths=group_paths,
    )


def load(arguments: Sequence[str], workspace_option: Path | None) -> EvaluationSources:
    """DOM files as given, or the workspace's DOMs when none are."""
    if arguments:
        sources = load_from_files(arguments)
        if workspace_option is not None:
            sources.workspace = workspaces.discover(workspace_option)
            sources.revision = _revision_of(sources.workspace, sources.paths)
        return sources
    return load_from_workspace(workspaces.discover(workspace_option))
