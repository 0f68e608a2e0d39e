"""``real2sim evaluate`` as a stage: where the results and the trained policies go, and, in a
workspace, the run through the one runner (``pipeline.run_stage``), which keys it, returns the
recorded results of an identical earlier run without any work, and records the results and
their report in the index (kind "results"); each stored policy is recorded too (stage "train",
kind "policy", keyed by its policy key, parent the DOMs' revision).

Outside a workspace the stage runs directly and records nothing. A run with a user's own agent
(``module:Class``) is never answered from the record: the agent's code may have changed since.
Policies are kept in the workspace's ``policies/``, else in ``policies/`` beside the results,
so a second run with the same DOMs loads instead of training.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from real2sim import documents, pipeline
from real2sim import workspace as workspaces
from real2sim.errors import InputError
from real2sim.evaluate import perception, policies, protocol, report
from real2sim.evaluate.agents import LEARNED_AGENTS
from real2sim.evaluate.block_store import BlockStore
from real2sim.evaluate.sources import (
    EvaluationSources,
    load,
    load_from_files,
    load_from_workspace,
)

__all__ = [
    "POLICY_STAGE",
    "RESULTS_SUFFIX",
    "EvaluateStage",
    "EvaluationRun",
    "EvaluationSources",
    "default_output",
    "default_policy_dir",
    "load",
    "load_from_files",
    "load_from_workspace",
    "report_stem",
    "run",
]

RESULTS_SUFFIX = ".results.json"
POLICY_STAGE = "train"
"""The stage name stored policies are recorded under in the workspace index."""


def default_output(sources: EvaluationSources, config: protocol.EvaluationConfig) -> Path:
    """``<workspace>/results/<revision>-<key>.results.json``, or ``./<graph>.results.json``."""
    if sources.workspace is None:
        return Path(f"{sources.label}{RESULTS_SUFFIX}")
    keyed: dict[str, Any] = {
        "inputs": [entry["sha256"] for entry in sources.inputs],
        "agents": [protocol.agent_name(agent) for agent in config.agents],
        "params": [config.starts, config.episodes, config.seed, config.scenarios],
        "rules": [config.no_stay, config.train_steps, config.sample_policies],
        "protocol": [config.protocol, config.static_seed, config.train_episodes, config.ta],
    }
    if config.perception != "perfect":  # perfect runs keep the names they always had
        keyed["perception"] = config.perception
    if config.n_envs != 1:  # so do one-env runs
        keyed["n_envs"] = config.n_envs
    if not config.ta_set:  # and runs with both TA readings
        keyed["ta_set"] = False
    key = documents.sha256_json(keyed)
    return sources.workspace.results_dir / f"{sources.label}-{key[:8]}{RESULTS_SUFFIX}"


def default_policy_dir(sources: EvaluationSources, output: Path) -> Path:
    if sources.workspace is not None:
        return sources.workspace.policies_dir
    return output.parent / "policies"


def blocks_dir(output: Path) -> Path:
    """Where a run keeps its finished blocks until its results are written:
    ``<results stem>.blocks/`` beside the results."""
    return output.parent / f"{report_stem(output)}.blocks"


def report_stem(output: Path) -> str:
    name = output.name
    for suffix in (RESULTS_SUFFIX, ".json"):
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return name


@dataclass
class EvaluationRun:
    results: dict[str, Any]
    """The in-memory results, with the run's timing (zeros when the recorded ones were
    returned)."""
    written: dict[str, Path]
    """results, table.md, table.csv, rcs.png, csr.png."""
    policy_dir: Path | None
    status: pipeline.Status = pipeline.Status.DONE
    """UNCHANGED when an identical earlier run's results were returned without any work."""
    warnings: list[str] = field(default_factory=list)
    """What this run noticed that is not a result (a stored policy that was not used)."""


def _uses_learning(config: protocol.EvaluationConfig) -> bool:
    return any(
        isinstance(agent, str) and protocol.agent_name(agent) in LEARNED_AGENTS
        for agent in config.agents
    )


@dataclass
class EvaluateStage:
    """Score the DOMs of ``sources`` and write the results and report at ``target``
    (pipeline.Stage). Its inputs are the DOM files; its config an EvaluationConfig."""

    sources: EvaluationSources
    target: Path
    log: Callable[[str], None] | None = None
    training_progress: Callable[[str], Callable[[int, int], None]] | None = None
    paper_rows: bool | None = None
    """Show the paper's rows in the report: None on the paper's scans only."""
    name: str = "evaluate"
    folder: str = "results"
    up_to_date: str = "the results are up to date"
    results: dict[str, Any] = field(default_factory=dict)
    """After :meth:`run`: the in-memory results, with the run's timing."""

    def params(
        self, config: protocol.EvaluationConfig, inputs: pipeline.Inputs, out_dir: Path
    ) -> dict[str, Any]:
        """What the results depend on besides the DOMs; every count is checked first."""
        protocol.plan(config, self.sources.groups)
        rules = protocol.resolve_rules(config, self.sources.groups)
        learning = _uses_learning(config)
        seen_as = perception.check_perception(config.perception)
        if seen_as != "perfect":
            perception.check_sources(self.sources)
        params = {
            "agents": [protocol.agent_name(agent) for agent in config.agents],
            "starts": config.starts,
            "episodes": config.episodes,
            "seed": config.seed,
            "scenarios": list(config.scenarios) if config.scenarios is not None else None,
            "no_stay": rules.no_stay,
            "trajectories": config.keep_trajectories,
            "learning": [config.train_steps, config.sample_policies, config.threads]
            + ([config.n_envs] if config.n_envs != 1 else [])  # one env: the key it had
            if learning
            else None,
            "protocol": rules.protocol,
            "same_objects": rules.same_objects,
            "static_seed": rules.static_seed,
            "train_episodes": rules.train_episodes if learning else None,
            "ta": config.ta,
            "paper_rows": self.paper_rows,
        }
        if not config.ta_set:  # runs with both TA readings keep their key
            params["ta_set"] = False
        if seen_as != "perfect":  # perfect runs keep the key they always had
            params["perception"] = seen_as
        return params

    def run(
        self,
        config: protocol.EvaluationConfig,
        inputs: pipeline.Inputs,
        out_dir: Path,
        progress: pipeline.Progress | None,
    ) -> pipeline.Output:
        detected, began = None, time.perf_counter()
        if config.perception != "perfect":
            if self.log is not None:
                self.log("perception: the detector on every composite (cached per view)")
            detected = perception.detect(self.sources, config.perception_model)
        seconds = time.perf_counter() - began
        # Each finished block is kept as it finishes, so an interrupted run resumes.
        store = BlockStore(blocks_dir(self.target))
        results = protocol.run(
            config,
            self.sources.groups,
            inputs=self.sources.inputs,
            progress=progress,
            log=self.log,
            training_progress=self.training_progress,
            names=self.sources.names,
            perception=detected,
            store=store,
        )
        if detected is not None:
            results["timing"]["perception_seconds"] = round(seconds, 3)
        results["warnings"] = [*self.sources.warnings, *results["warnings"]]
        self.results = results
        written = {"results": documents.write_document(protocol.for_storage(results), self.target)}
        stem = report_stem(self.target)
        written.update(report.write_report(results, self.target.parent, stem, self.paper_rows))
        store.clear()  # the results document holds the blocks now
        params = results["params"]
        figures = {
            "agents": params["agents"],
            "scenarios": params["scenarios"],
            "starts": params["starts"],
            "episodes": params["episodes"],
            "records": len(results["records"]),
        }
        if "perception" in params:
            figures["perception"] = params["perception"]
        return pipeline.Output(written=written, figures=figures, warnings=results["warnings"])


def run(
    config: protocol.EvaluationConfig,
    sources: EvaluationSources,
    output: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    log: Callable[[str], None] | None = None,
    training_progress: Callable[[str], Callable[[int, int], None]] | None = None,
    paper_rows: bool | None = None,
) -> EvaluationRun:
    """Evaluate, then write the results document and its report beside it (atomically); in a
    workspace through ``pipeline.run_stage`` (module docstring)."""
    target = output if output is not None else default_output(sources, config)
    if target.is_dir():
        raise InputError(f"{target}: a folder; give a file for the results, e.g. results.json.")
    learning = _uses_learning(config)
    if learning and config.policy_dir is None:
        config = replace(config, policy_dir=default_policy_dir(sources, target))
    policy_dir = config.policy_dir if learning else None
    stage = EvaluateStage(sources, target, log, training_progress, paper_rows)
    workspace = sources.workspace
    if workspace is None:
        stage.params(config, {}, target.parent)
        made = stage.run(config, {}, target.parent, progress)
        return EvaluationRun(stage.results, made.written, policy_dir, warnings=_notes(stage))
    parent = workspace.revision_by_id(sources.revision) if sources.revision else None
    step = pipeline.run_stage(
        workspace,
        stage,
        config,
        _stage_inputs(workspace, sources),
        parent=parent,
        output=output,
        force=any(not isinstance(agent, str) for agent in config.agents),
        progress=progress,
    )
    if step.report.status is pipeline.Status.UNCHANGED:
        return _recorded(step, policy_dir)
    if policy_dir is not None:
        _record_policies(workspace, stage.results["training"], policy_dir, parent)
    return EvaluationRun(stage.results, step.paths, policy_dir, warnings=_notes(stage))


def _stage_inputs(
    workspace: workspaces.Workspace, sources: EvaluationSources
) -> dict[str, pipeline.Input]:
    """The DOM files as the runner's inputs, named relative to the workspace (the key)."""
    return {
        f"dom{number}": pipeline.Input(
            "dom", path, entry["sha256"], workspace.relative(path.resolve())
        )
        for number, (path, entry) in enumerate(zip(sources.paths, sources.inputs, strict=True))
    }


def _notes(stage: EvaluateStage) -> list[str]:
    return [note for entry in stage.results.get("training", []) for note in entry["notes"]]


def _recorded(step: pipeline.StageResult, policy_dir: Path | None) -> EvaluationRun:
    """The recorded run's results as the CLI shows them: no time spent, nothing trained."""
    results = documents.read_document(step.paths["results"], expected="results")
    results["timing"] = {
        "optimum_solves": 0,
        "optimum_seconds": 0.0,
        "optimum_ms_per_solve": None,
        "alignment_solves": 0,
        "alignment_seconds": 0.0,
        "alignment_ms_per_solve": None,
        "agent_seconds": {name: 0.0 for name in results["params"]["agents"]},
    }
    for entry in results["training"]:
        stored = policy_dir / entry["policy"] if policy_dir and entry.get("policy") else None
        entry.update(seconds=0.0, reused=True, policy_path=str(stored) if stored else None)
        entry["notes"] = []
    return EvaluationRun(results, step.paths, policy_dir, status=pipeline.Status.UNCHANGED)


def _record_policies(
    workspace: workspaces.Workspace,
    training: list[dict[str, Any]],
    policy_dir: Path,
    parent: workspaces.Revision | None,
) -> None:
    """Each stored policy inside the workspace as an output of kind "policy" (its document)
    and "policy-weights", keyed by its policy key; already recorded ones are left alone."""
    root = workspace.root.resolve()
    for entry in training:
        files = policies.PolicyFiles.of(policy_dir, entry["agent"], entry["key"])
        if not (files.params.is_file() and files.weights.is_file()):
            continue
        if not files.params.resolve().is_relative_to(root):
            continue  # --policies outside the workspace: not the workspace's to record
        if workspace.find_run(POLICY_STAGE, entry["key"]) is not None:
            continue
        workspace.record_run(
            stage=POLICY_STAGE,
            key=entry["key"],
            parent=parent.id if parent is not None else None,
            revision=None,
            files={"policy": files.params, "policy-weights": files.weights},
            figures={
                "agent": entry["agent"],
                "scenario": entry["scenario"],
                "steps": entry["steps"],
            },
            warnings=list(entry.get("notes", [])),
            output=workspace.relative(files.params),
        )
