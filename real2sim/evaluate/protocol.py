"""The paper's evaluation protocol: agents x scenarios x starts x episodes, scored against the
exact optimum, aggregated into the layout of the paper's Table of navigation results.

First, every count is checked without any work (:func:`plan`, ``limits``). Then, for each
graph (a group of DOMs of one scene graph, one DOM per scenario; the static scenario is the
baseline and is derived with ``domify`` when not given, ``groups``):

1. ``|r|`` start nodes are drawn once with ``random.Random(seed).sample(nodes, |r|)`` (nodes in
   the DOM's order; all of them, with a warning, when the graph has fewer), and used for every
   scenario and agent.
2. For every scenario, start and episode ``e = 1..E`` (the DOM's first ``E`` episodes), the
   optimum ``|O*|`` is computed exactly; every agent runs the episode from the start for ``T``
   steps; SR, TA (exact) and TTF are recorded. A *trial* is the ``E`` episodes of one start:
   ``start_trial`` is called before them, so agents may remember across them.
3. Learned agents (``ppo``, ``tap-ppo``) are trained once per DOM (MaskablePPO, defaults) and
   cached under ``policy_dir``.
4. Per agent and scenario, SR and TA are averaged over every (graph, start, episode) record;
   the table gives, per dynamic scenario, ``Static`` (the static scenario's mean), ``DOM`` (the
   scenario's mean) and ``RCS``; the ``average`` column averages the scenarios' DOM means and
   takes the RCS of that against Static.
"""

from __future__ import annotations

import random
import time
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from real2sim import documents, domify
from real2sim.errors import GraphError, InputError
from real2sim.evaluate import limits, metrics
from real2sim.evaluate.agents import LEARNED_AGENTS, Agent, make_agent, run_episode
from real2sim.evaluate.aggregate import (
    DYNAMIC_SCENARIOS,
    merge_results,
    navigation_table,
    per_solve_ms,
    summarise,
)
from real2sim.evaluate.groups import (
    GraphPlan,
    check_given,
    counterpart,
    derive,
    group_doms,
    plan_graph,
    static_counterpart,
)
from real2sim.evaluate.optimum import Alignment, EpisodeSearch, Optimum
from real2sim.evaluate.task import DomView, dom_content_sha256
from real2sim.evaluate.user_agents import DEFAULT_AGENT_TIMEOUT, check_timeout, guarded
from real2sim.strict_json import cut

__all__ = [
    "DEFINITIONS",
    "DYNAMIC_SCENARIOS",
    "RESULTS_KIND",
    "RESULTS_VERSION",
    "RUN_FACTS",
    "EvaluationConfig",
    "agent_name",
    "choose_starts",
    "counterpart",
    "evaluate",
    "for_storage",
    "group_doms",
    "merge_results",
    "navigation_table",
    "plan",
    "run",
    "static_counterpart",
    "summarise",
]

RESULTS_KIND = "results"
RESULTS_VERSION = documents.CURRENT_VERSIONS[RESULTS_KIND]
"""The results document's version (an alias of ``documents.CURRENT_VERSIONS["results"]``)."""

DEFINITIONS: dict[str, str] = {
    "task": "tau(1)=start; tau(t+1) is a neighbour of tau(t) or tau(t) itself (not with "
    "no_stay); objects at tau(t) at t are found, t=1 included; score |O_tau|, distinct objects",
    "SR": "|O_tau| / |O_tau*| per episode (1 when |O_tau*| = 0)",
    "TA": "max over optimal tau* of #{t: tau*(t) = tau(t)} / T per episode (exact)",
    "RCS": "(DOM - static) / max(DOM, static) * 100",
    "CSR": "sum of found / sum of |O_tau*| over episodes 1..e, pooled over starts",
    "TTF": "moves before the first object is found (0 if one is at the start); null if none",
    "units": "table, summary sr/ta and csr are percentages; records sr/ta are fractions",
}


@dataclass(frozen=True)
class EvaluationConfig:
    """What ``real2sim evaluate`` was asked to do."""

    agents: tuple[str | Agent, ...] = ("random", "oracle", "tap", "ppo", "tap-ppo")
    """Built-in agent names (random, oracle, tap, ppo, tap-ppo) or Agent instances."""
    starts: int = 10
    """|r|, start nodes per graph (fewer if the graph is smaller: the results record how many
    were used, with a warning)."""
    episodes: int = 20
    """E, episodes per start (the DOMs' first E)."""
    seed: int = 0
    """Seed of the start nodes, of the random agents and of RL training."""
    scenarios: tuple[str, ...] | None = None
    """Dynamic scenarios to evaluate; None: every one given. The static baseline is always run."""
    no_stay: bool = False
    """Forbid staying at a node: every move goes to a neighbour."""
    train_steps: int = 50_000
    """MaskablePPO environment steps per learned agent and DOM."""
    policy_dir: Path | None = None
    """Where trained policies are saved and found again; None: train every time, keep nothing."""
    keep_trajectories: bool = False
    """Store every agent trajectory (and an aligned optimal one) in the records."""
    threads: int = 1
    """torch threads for training and acting."""
    sample_policies: bool = False
    """Learned agents draw their moves from the policy (seeded) instead of taking the most
    probable one."""
    agent_timeout: float = DEFAULT_AGENT_TIMEOUT
    """Seconds one call of a user's agent (act, reset, ...) may take before the run stops with
    an error naming it; 0: no limit. The built-in agents are not limited."""


def agent_name(agent: str | Agent) -> str:
    return agent.strip().lower() if isinstance(agent, str) else agent.name


def choose_starts(dom: DomView, count: int, seed: int, no_stay: bool = False) -> list[str]:
    """``random.Random(seed).sample`` of the DOM's nodes (nodes with a neighbour if no_stay)."""
    nodes = [node for node in dom.node_ids if not no_stay or dom.neighbours[dom.index[node]]]
    if not nodes:
        raise GraphError("no node to start from: with --no-stay every start needs a neighbour.")
    return random.Random(seed).sample(nodes, min(count, len(nodes)))


def evaluate(
    dom_documents_by_scenario: Mapping[str, Mapping[str, Any]]
    | Sequence[Mapping[str, Mapping[str, Any]]],
    agents: Sequence[str | Agent] = ("random", "oracle", "tap", "ppo", "tap-ppo"),
    starts: int = 10,
    episodes: int = 20,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    **options: Any,
) -> dict[str, Any]:
    """Run the protocol on one graph's DOMs (scenario -> DOM) or a list of such mappings.

    ``options`` are the other :class:`EvaluationConfig` fields (``no_stay``, ``train_steps``,
    ``policy_dir``, ``scenarios``, ...) and ``inputs`` / ``log`` of :func:`run`.
    """
    inputs = options.pop("inputs", ())
    log = options.pop("log", None)
    config = EvaluationConfig(
        agents=tuple(agents), starts=starts, episodes=episodes, seed=seed, **options
    )
    groups = (
        [dom_documents_by_scenario]
        if isinstance(dom_documents_by_scenario, Mapping)
        else list(dom_documents_by_scenario)
    )
    return run(config, groups, inputs=inputs, progress=progress, log=log)


def plan(
    config: EvaluationConfig, groups: Sequence[Mapping[str, Mapping[str, Any]]]
) -> list[GraphPlan]:
    """Every check that needs no work, in order: the options, the agents, each graph's
    scenarios, the size of the run against :mod:`~real2sim.evaluate.limits` and the given
    DOMs' T and episodes. Cheap: nothing is derived, trained or scored."""
    limits.check_options(
        starts=config.starts,
        episodes=config.episodes,
        train_steps=config.train_steps,
        learning=_uses_learning(config),
    )
    if not config.agents:
        raise InputError("no agents to evaluate; give --agents, e.g. random,oracle,tap.")
    if not groups:
        raise InputError("no DOMs to evaluate.")
    names = [agent_name(agent) for agent in config.agents]
    if len(set(names)) != len(names):
        raise InputError(f"agents named twice: {', '.join(names)}.")
    for agent in config.agents:
        if isinstance(agent, str) and agent_name(agent) not in LEARNED_AGENTS:
            make_agent(agent)  # unknown names fail before any work
    check_timeout(config.agent_timeout)
    wanted = (
        tuple(domify.normalise_scenario(s) for s in config.scenarios)
        if config.scenarios is not None
        else None
    )
    plans = [plan_graph(group, wanted) for group in groups]
    limits.check_work(
        [(p.scenarios, p.nodes) for p in plans],
        agents=len(config.agents),
        starts=config.starts,
        episodes=config.episodes,
    )
    for graph_plan in plans:
        check_given(graph_plan, config.episodes)
    return plans


def run(
    config: EvaluationConfig,
    groups: Sequence[Mapping[str, Mapping[str, Any]]],
    inputs: Iterable[Mapping[str, Any]] = (),
    progress: Callable[[int, int], None] | None = None,
    log: Callable[[str], None] | None = None,
    training_progress: Callable[[str], Callable[[int, int], None]] | None = None,
) -> dict[str, Any]:
    """The protocol (module docstring) on every graph of ``groups``; returns a results document
    (with the run's ``timing``; :func:`for_storage` is what to write).

    ``progress(done, total)`` counts agent episodes; ``training_progress(description)`` gives a
    ``(steps done, steps)`` callback for each policy trained. A user's agent (an Agent
    instance) runs guarded (:mod:`~real2sim.evaluate.user_agents`): its failure, exit or
    time-out is an AgentError naming it."""
    plans = plan(config, groups)
    warnings: list[str] = []
    prepared = [derive(graph_plan, config.episodes, warnings) for graph_plan in plans]
    views = [DomView(group["static"], source="static DOM") for group in prepared]
    start_nodes = [choose_starts(v, config.starts, config.seed, config.no_stay) for v in views]
    warnings.extend(_fewer_starts(config, views, start_nodes))
    guards = [guarded(a, config.agent_timeout) for a in config.agents if not isinstance(a, str)]
    config = replace(config, agents=tuple(_with_guards(config.agents, guards)))
    total = sum(
        len(group) * len(starts) * config.episodes * len(config.agents)
        for group, starts in zip(prepared, start_nodes, strict=True)
    )
    scoring = _Scoring(config, total, progress)
    graphs: list[dict[str, Any]] = []
    try:
        for graph_index, (group, static_view, starts) in enumerate(
            zip(prepared, views, start_nodes, strict=True)
        ):
            graphs.append(_graph_entry(group, static_view, starts))
            for scenario, document in group.items():
                view = static_view if scenario == "static" else DomView(document, f"{scenario} DOM")
                agents = _instantiate(
                    config, view, scenario, graph_index, scoring.training, log, training_progress
                )
                scoring.scenario(graph_index, scenario, view, starts, agents)
            if log is not None:
                nodes = len(static_view.node_ids)
                log(f"graph {graph_index + 1}/{len(prepared)} done ({nodes} nodes)")
    finally:
        for guard in guards:
            guard.close()
    used_starts = max(len(starts) for starts in start_nodes)
    return _results_document(config, prepared, graphs, inputs, scoring, warnings, used_starts)


def _with_guards(agents: Sequence[str | Agent], guards: Sequence[Agent]) -> list[str | Agent]:
    """``agents`` with each Agent instance replaced by its guard, in order."""
    replaced = iter(guards)
    return [agent if isinstance(agent, str) else next(replaced) for agent in agents]


def _uses_learning(config: EvaluationConfig) -> bool:
    return any(isinstance(a, str) and agent_name(a) in LEARNED_AGENTS for a in config.agents)


def _fewer_starts(
    config: EvaluationConfig, views: Sequence[DomView], start_nodes: Sequence[Sequence[str]]
) -> list[str]:
    """A warning per graph with fewer possible start nodes than --starts asked for."""
    return [
        f"graph {view.graph_sha256[:12]}: {len(starts)} start nodes used, not "
        f"{cut(str(config.starts))} (--starts): the graph has only {len(starts)} nodes"
        + (" with a neighbour" if config.no_stay else "")
        + " to start from."
        for view, starts in zip(views, start_nodes, strict=True)
        if len(starts) < config.starts
    ]


def _graph_entry(
    group: Mapping[str, Mapping[str, Any]], static_view: DomView, starts: list[str]
) -> dict[str, Any]:
    return {
        "graph_sha256": static_view.graph_sha256,
        "nodes": len(static_view.node_ids),
        "edges": len(group["static"]["graph"]["edges"]),
        "steps": static_view.steps,
        "objects": len(static_view.objects),
        "starts": starts,
        "doms": {s: dom_content_sha256(d) for s, d in group.items()},
    }


@dataclass
class _Timing:
    optimum_seconds: float = 0.0
    optimum_solves: int = 0
    alignment_seconds: float = 0.0
    alignment_solves: int = 0


class _Scoring:
    """The records of one run, its training entries and what the scoring cost."""

    def __init__(
        self, config: EvaluationConfig, total: int, progress: Callable[[int, int], None] | None
    ) -> None:
        self.config = config
        self.names = [agent_name(agent) for agent in config.agents]
        self.total = total
        self.progress = progress
        self.done = 0
        self.timing = _Timing()
        self.agent_seconds: dict[str, float] = defaultdict(float)
        self.records: list[dict[str, Any]] = []
        self.training: list[dict[str, Any]] = []

    def scenario(
        self, graph: int, scenario: str, view: DomView, starts: Sequence[str], agents: list[Agent]
    ) -> None:
        """Every agent on every (start, episode) of one DOM, scored against the optimum."""
        config = self.config
        searches = [EpisodeSearch(view.episode(e), config.no_stay) for e in range(config.episodes)]
        optimum_cache: dict[tuple[Any, str], Optimum] = {}
        self.alignment_cache: dict[tuple[Any, str, tuple[str, ...]], Alignment] = {}
        for start in starts:
            for agent in agents:
                agent.start_trial(view, start)
            for search in searches:
                key = (search.episode.positions, start)
                optimum = optimum_cache.get(key)
                if optimum is None:
                    began = time.perf_counter()
                    optimum = search.optimum(start)
                    self.timing.optimum_seconds += time.perf_counter() - began
                    self.timing.optimum_solves += 1
                    optimum_cache[key] = optimum
                for name, agent in zip(self.names, agents, strict=True):
                    self._episode(graph, scenario, search, start, optimum, name, agent)
            for search in searches:
                search.clear_cache()

    def _episode(
        self, graph: int, scenario: str, search: EpisodeSearch, start: str, optimum: Optimum,
        name: str, agent: Agent,
    ) -> None:  # fmt: skip
        episode = search.episode
        began = time.perf_counter()
        outcome = run_episode(agent, episode, start, self.config.no_stay)
        self.agent_seconds[name] += time.perf_counter() - began
        align_key = (episode.positions, start, outcome.trajectory)
        alignment = self.alignment_cache.get(align_key)
        if alignment is None:
            began = time.perf_counter()
            alignment = search.alignment(optimum, outcome.trajectory)
            self.timing.alignment_seconds += time.perf_counter() - began
            self.timing.alignment_solves += 1
            self.alignment_cache[align_key] = alignment
        record: dict[str, Any] = {
            "graph": graph,
            "scenario": scenario,
            "agent": name,
            "start": start,
            "episode": episode.number,
            "found": outcome.found,
            "optimum": optimum.value,
            "agreement": alignment.agreement,
            "sr": metrics.success_rate(outcome.found, optimum.value),
            "ta": alignment.agreement / episode.steps,
            "ttf": metrics.time_to_find(outcome.found_per_step),
        }
        if self.config.keep_trajectories:
            record["trajectory"] = list(outcome.trajectory)
            record["aligned_optimal"] = list(alignment.trajectory)
        self.records.append(record)
        self.done += 1
        if self.progress is not None:
            self.progress(self.done, self.total)

    def timing_entry(self) -> dict[str, Any]:
        timing = self.timing
        return {
            "optimum_solves": timing.optimum_solves,
            "optimum_seconds": round(timing.optimum_seconds, 3),
            "optimum_ms_per_solve": per_solve_ms(timing.optimum_seconds, timing.optimum_solves),
            "alignment_solves": timing.alignment_solves,
            "alignment_seconds": round(timing.alignment_seconds, 3),
            "alignment_ms_per_solve": per_solve_ms(
                timing.alignment_seconds, timing.alignment_solves
            ),
            "agent_seconds": {name: round(self.agent_seconds[name], 3) for name in self.names},
        }


def _results_document(
    config: EvaluationConfig, prepared: Sequence[Mapping[str, Any]],
    graphs: list[dict[str, Any]], inputs: Iterable[Mapping[str, Any]], scoring: _Scoring,
    warnings: list[str], used_starts: int,
) -> dict[str, Any]:  # fmt: skip
    """The results document: ``params`` record the starts really used (at most the nodes)."""
    names = scoring.names
    scenarios_run = [s for s in ("static", *DYNAMIC_SCENARIOS) if any(s in g for g in prepared)]
    input_entries = [dict(entry) for entry in inputs] or [
        {"path": f"<{scenario} DOM {graph['graph_sha256'][:12]}>", "sha256": sha, "kind": "dom"}
        for graph in graphs
        for scenario, sha in graph["doms"].items()
    ]
    learning = _uses_learning(config)
    records = scoring.records
    return documents.new_document(
        RESULTS_KIND,
        params={
            "agents": names,
            "starts": used_starts,
            "episodes": config.episodes,
            "seed": config.seed,
            "scenarios": scenarios_run,
            "no_stay": config.no_stay,
            "train_steps": config.train_steps if learning else None,
            "sample_policies": config.sample_policies if learning else None,
        },
        inputs=input_entries,
        producer_info=documents.producer(**(_learning_versions() if learning else {})),
        definitions=dict(DEFINITIONS),
        graphs=graphs,
        table=navigation_table(records, names, scenarios_run),
        summary=summarise(records, names, scenarios_run, len(graphs)),
        training=scoring.training,
        timing=scoring.timing_entry(),
        warnings=warnings,
        records=records,
    )


RUN_FACTS: tuple[str, ...] = ("seconds", "reused", "policy_path", "notes")
"""Training entries' fields that describe this run (how long, from the cache or not, where,
why a stored policy was not used), not its results."""


def for_storage(results: Mapping[str, Any]) -> dict[str, Any]:
    """The results document as written: without ``timing`` and the training entries' run facts,
    so the same DOMs, agents and seed give a byte-identical file whether policies were trained
    now or loaded, and however busy the machine was."""
    stored = {key: value for key, value in results.items() if key != "timing"}
    stored["training"] = [
        {key: value for key, value in entry.items() if key not in RUN_FACTS}
        for entry in results.get("training", [])
    ]
    return stored


def _learning_versions() -> dict[str, str]:
    import gymnasium
    import sb3_contrib
    import stable_baselines3
    import torch

    return {
        "torch": torch.__version__,
        "gymnasium": gymnasium.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "sb3_contrib": sb3_contrib.__version__,
    }


def _instantiate(
    config: EvaluationConfig,
    dom: DomView,
    scenario: str,
    graph_index: int,
    training: list[dict[str, Any]],
    log: Callable[[str], None] | None,
    training_progress: Callable[[str], Callable[[int, int], None]] | None = None,
) -> list[Agent]:
    """The agents for one DOM: built-ins made fresh, learned ones trained (or loaded)."""
    agents: list[Agent] = []
    for spec in config.agents:
        if not isinstance(spec, str):
            agents.append(spec)
            continue
        name = agent_name(spec)
        if name not in LEARNED_AGENTS:
            agents.append(make_agent(name, seed=config.seed))
            continue
        from real2sim.evaluate import env

        description = f"{name} on the {scenario} DOM of graph {graph_index + 1}"
        if log is not None:
            log(f"policy for {description}")
        policy = env.train_policy(
            dom,
            env.TrainingConfig(
                agent=name,
                steps=config.train_steps,
                seed=config.seed,
                no_stay=config.no_stay,
                threads=config.threads,
            ),
            directory=config.policy_dir,
            progress=training_progress(f"training {description}") if training_progress else None,
        )
        training.append(
            {
                "graph": graph_index,
                "scenario": scenario,
                "agent": name,
                "steps": policy.steps,
                "key": policy.key,
                "policy": policy.path.name if policy.path is not None else None,
                # Run facts, not results: for_storage() leaves them out of the document.
                "seconds": round(policy.seconds, 3),
                "reused": policy.reused,
                "policy_path": str(policy.path) if policy.path is not None else None,
                "notes": list(policy.notes),
            }
        )
        agents.append(
            env.PolicyAgent(
                policy,
                deterministic=not config.sample_policies,
                threads=config.threads,
                seed=config.seed,
            )
        )
    return agents
