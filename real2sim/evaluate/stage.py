"""``real2sim evaluate`` as a stage: which DOMs to evaluate, where the results and the trained
policies go, and writing them.

DOMs come from files (or folders of ``*.dom.json``) or, with none given, from the workspace:
the DOMs of the graph revision that was domified last, the newest one per scenario. Policies are
kept in the workspace's ``policies/`` (a DOM file inside a workspace counts), else in
``policies/`` beside the results, so a second run with the same DOMs loads instead of training.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim import workspace as workspaces
from real2sim.errors import InputError
from real2sim.evaluate import protocol, report
from real2sim.evaluate.agents import LEARNED_AGENTS

RESULTS_SUFFIX = ".results.json"


@dataclass
class EvaluationSources:
    """The DOMs to evaluate, grouped by graph, and where they came from."""

    groups: list[dict[str, Mapping[str, Any]]]
    inputs: list[dict[str, Any]]
    workspace: workspaces.Workspace | None
    label: str
    """A short name for default output files: the revision or the graph's name."""
    warnings: list[str] = field(default_factory=list)


def _workspace_of(path: Path) -> workspaces.Workspace | None:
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
            raise InputError(f"{path}: a folder without DOMs (*.dom.json); give DOM files.")
        return found
    if not path.exists():
        raise InputError(
            f"{path}: no such file. Give DOM files (made by 'real2sim domify'), or none to use "
            "the workspace's DOMs."
        )
    return [path]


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


def load_from_files(arguments: Sequence[str]) -> EvaluationSources:
    paths = [path for argument in arguments for path in _expand(argument)]
    loaded = [_read_dom(path) for path in paths]
    groups = protocol.group_doms(loaded, [str(path) for path in paths])
    owners = {ws.root.resolve() for ws in map(_workspace_of, paths) if ws is not None}
    workspace = workspaces.Workspace(next(iter(owners))) if len(owners) == 1 else None
    return EvaluationSources(
        groups=groups,
        inputs=[documents.file_input(path, "dom") for path in paths],
        workspace=workspace,
        label=_graph_label(groups),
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
    groups = protocol.group_doms([d for _, d in chosen], [str(p) for p, _ in chosen])
    return EvaluationSources(
        groups=groups,
        inputs=[
            {"path": workspace.relative(path), "sha256": documents.sha256_file(path), "kind": "dom"}
            for path, _ in chosen
        ],
        workspace=workspace,
        label=revision.split("-")[0],
        warnings=warnings,
    )


def load(arguments: Sequence[str], workspace_option: Path | None) -> EvaluationSources:
    """DOM files as given, or the workspace's DOMs when none are."""
    if arguments:
        sources = load_from_files(arguments)
        if workspace_option is not None:
            sources.workspace = workspaces.discover(workspace_option)
        return sources
    return load_from_workspace(workspaces.discover(workspace_option))


def default_output(sources: EvaluationSources, config: protocol.EvaluationConfig) -> Path:
    """``<workspace>/results/<revision>-<key>.results.json``, or ``./<graph>.results.json``."""
    if sources.workspace is None:
        return Path(f"{sources.label}{RESULTS_SUFFIX}")
    key = documents.sha256_json(
        {
            "inputs": [entry["sha256"] for entry in sources.inputs],
            "agents": [protocol.agent_name(agent) for agent in config.agents],
            "params": [config.starts, config.episodes, config.seed, config.scenarios],
            "rules": [config.no_stay, config.train_steps, config.sample_policies],
        }
    )
    return sources.workspace.results_dir / f"{sources.label}-{key[:8]}{RESULTS_SUFFIX}"


def default_policy_dir(sources: EvaluationSources, output: Path) -> Path:
    if sources.workspace is not None:
        return sources.workspace.policies_dir
    return output.parent / "policies"


def report_stem(output: Path) -> str:
    name = output.name
    for suffix in (RESULTS_SUFFIX, ".json"):
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return name


@dataclass
class EvaluationRun:
    results: dict[str, Any]
    """The in-memory results, with the run's timing."""
    written: dict[str, Path]
    """results, table.md, table.csv, rcs.png."""
    policy_dir: Path | None


def run(
    config: protocol.EvaluationConfig,
    sources: EvaluationSources,
    output: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    log: Callable[[str], None] | None = None,
    training_progress: Callable[[str], Callable[[int, int], None]] | None = None,
) -> EvaluationRun:
    """Evaluate, then write the results document and its report beside it (atomically)."""
    target = output if output is not None else default_output(sources, config)
    if target.is_dir():
        raise InputError(f"{target}: a folder; give a file for the results, e.g. results.json.")
    uses_learning = any(
        isinstance(agent, str) and protocol.agent_name(agent) in LEARNED_AGENTS
        for agent in config.agents
    )
    policy_dir = config.policy_dir
    if uses_learning and policy_dir is None:
        policy_dir = default_policy_dir(sources, target)
    if uses_learning:
        config = replace(config, policy_dir=policy_dir)
    results = protocol.run(
        config,
        sources.groups,
        inputs=sources.inputs,
        progress=progress,
        log=log,
        training_progress=training_progress,
    )
    results["warnings"] = [*sources.warnings, *results["warnings"]]
    written = {"results": documents.write_document(protocol.for_storage(results), target)}
    written.update(report.write_report(results, target.parent, report_stem(target)))
    return EvaluationRun(results, written, policy_dir if uses_learning else None)
