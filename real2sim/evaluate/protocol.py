"""The paper's evaluation protocol: agents x scenarios x starts x episodes, scored against the
exact optimum, aggregated into the layout of the paper's Table of navigation results.

First, every count is checked without any work (:func:`plan`, ``limits``) and the rules are
resolved (:mod:`~real2sim.evaluate.rules`: the paper's, or the DOMs as given). Then, for each
graph (a group of DOMs of one scene graph, one DOM per scenario; the static scenario is the
baseline and is derived with ``domify`` when not given, ``groups``):

1. The DOMs are prepared by the rules (:func:`prepare`): the paper protocol keeps the same
   object set in every scenario and, by default, one static placement for every episode.
2. ``|r|`` start nodes are drawn once with ``random.Random(seed).sample(nodes, |r|)`` (nodes in
   the DOM's order; all of them, with a warning, when the graph has fewer), and used for every
   scenario and agent.
3. For every scenario, start and episode ``e = 1..E`` (the DOM's first ``E`` episodes), the
   optimum ``|O*|`` is computed exactly (under the same move rule as the agents); every agent
   runs the episode from the start for ``T`` steps; SR, both TA readings (exact) and TTF are
   recorded (:mod:`~real2sim.evaluate.scoring`). A *trial* is the ``E`` episodes of one start:
   ``start_trial`` is called before them, so agents may remember across them. With
   ``perception`` detector (or both) the DOM is scored as the capture's detector sees it
   (:mod:`~real2sim.evaluate.perception`).
4. Learned agents (``ppo``, ``tap-ppo``, ``ppo-dist``) are trained once per DOM (MaskablePPO,
   defaults) on its training episodes and cached under ``policy_dir``
   (:mod:`~real2sim.evaluate.training`).
5. Per agent and scenario, SR and TA are averaged over every (graph, start, episode) record;
   the table gives, per dynamic scenario, ``Static`` (the static scenario's mean), ``DOM`` (the
   scenario's mean) and ``RCS``; the ``average`` column averages the DOM means of the scenarios
   run and takes the RCS of that against Static.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from real2sim import documents, domify
from real2sim.errors import GraphError, InputError
from real2sim.evaluate import executors, limits, work_plan
from real2sim.evaluate import rules as protocol_rules
from real2sim.evaluate.agents import LEARNED_AGENTS, Agent, make_agent
from real2sim.evaluate.aggregate import (
    DYNAMIC_SCENARIOS,
    merge_results,
    navigation_table,
    saturation_warnings,
    summarise,
)
from real2sim.evaluate.block_store import BlockStore
from real2sim.evaluate.groups import (
    GraphPlan,
    check_given,
    counterpart,
    derive,
    graph_label,
    group_doms,
    plan_graph,
    static_counterpart,
)
from real2sim.evaluate.paper import is_paper_scan
from real2sim.evaluate.perception import (
    GraphPerception,
    check_perception,
    perception_warnings,
    results_entry,
    scored_as,
    shared_progress,
)
from real2sim.evaluate.scoring import TA_READINGS, Scoring
from real2sim.evaluate.task import DomView, dom_content_sha256
from real2sim.evaluate.training import RUN_FACTS, AgentMaker
from real2sim.evaluate.user_agents import DEFAULT_AGENT_TIMEOUT, check_timeout, guarded
from real2sim.strict_json import cut, shown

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
    "prepare",
    "resolve_rules",
    "run",
    "static_counterpart",
    "summarise",
]

RESULTS_KIND = "results"
RESULTS_VERSION = documents.CURRENT_VERSIONS[RESULTS_KIND]
"""The results document's version (an alias of ``documents.CURRENT_VERSIONS["results"]``)."""

DEFINITIONS: dict[str, str] = {
    "task": "tau(1)=start; tau(t+1) is a neighbour of tau(t) or, unless no_stay, tau(t) itself; "
    "objects at tau(t) at t are found, t=1 included; score |O_tau|, distinct objects",
    "SR": "|O_tau| / |O_tau*| per episode (1 when |O_tau*| = 0); |O_tau*| the exact optimum "
    "under the same move rule",
    "TA": "the reading params.ta names (ta_time or ta_set)",
    "ta_time": "max over optimal tau* of #{t: tau*(t) = tau(t)} / T per episode (exact)",
    "ta_set": "max over optimal tau* of |set(tau) & set(tau*)| / |set(tau*)| per episode (exact "
    "unless a warning says a solve reached its budget)",
    "RCS": "(DOM - static) / max(DOM, static) * 100",
    "average": "the mean of the DOM means of the scenarios run (its 'over' lists them)",
    "CSR": "sum of found / sum of |O_tau*| over episodes 1..e, pooled over starts",
    "TTF": "moves before the first object is found (0 if one is at the start); null if none",
    "units": "table, summary sr/ta and csr are percentages; records sr/ta are fractions",
}


@dataclass(frozen=True)
class EvaluationConfig:
    """What ``real2sim evaluate`` was asked to do."""

    agents: tuple[str | Agent, ...] = ("random", "oracle", "tap", "ppo", "tap-ppo")
    """Built-in agent names (random, oracle, tap, ppo, tap-ppo, ppo-dist) or Agent instances."""
    starts: int = 10
    """|r|, start nodes per graph (fewer if the graph is smaller: the results record how many
    were used, with a warning)."""
    episodes: int = 20
    """E, episodes per start (the DOMs' first E)."""
    seed: int = 0
    """Seed of the start nodes, of the random agents and of RL training."""
    scenarios: tuple[str, ...] | None = None
    """Dynamic scenarios to evaluate; None: every one given. The static baseline is always run."""
    protocol: str = "auto"
    """paper, free, or auto (paper for Matterport3D scans): see :mod:`~real2sim.evaluate.rules`."""
    no_stay: bool | None = None
    """Forbid staying at a node (every move goes to a neighbour); None: as the protocol says
    (paper: forbidden)."""
    static_seed: str | None = None
    """Static placements: ``fixed`` (episode 1's in every episode) or ``per-episode``; None: as
    the protocol says (paper: fixed)."""
    train_episodes: int | None = None
    """Episodes learned agents train on, on other seeds than the tested ones; 0: the tested
    episodes; None: as the protocol says (paper: E, free: 0)."""
    ta: str = "time"
    """The TA reading the table shows: ``time`` (timestep agreement) or ``set`` (node sets)."""
    ta_set: bool = True
    """Also compute the node-set reading when the table shows the timestep one (False: the
    records' ``ta_set`` is null; it can cost a minute per (start, episode) on the largest
    scans, where ``ta_time`` costs a tenth of a second)."""
    train_steps: int = 50_000
    """MaskablePPO environment steps per learned agent and DOM."""
    policy_dir: Path | None = None
    """Where trained policies are saved and found again; None: train every time, keep nothing."""
    keep_trajectories: bool = False
    """Store every agent trajectory (and optimal ones) in the records."""
    threads: int = 1
    """torch threads for training and acting."""
    n_envs: int = 1
    """Environments each learned agent trains on at once (1, 2, 4, ..., 64; 1 is SB3's own
    loop over one env). A policy trained with another ``n_envs`` is another policy."""
    sample_policies: bool = False
    """Learned agents draw their moves from the policy (seeded) instead of taking the most
    probable one."""
    agent_timeout: float = DEFAULT_AGENT_TIMEOUT
    """Seconds one call of a user's agent (act, reset, ...) may take before the run stops with
    an error naming it; 0: no limit. The built-in agents are not limited."""
    perception: str = "perfect"
    """perfect (an agent finds every object at its node), detector (only those the capture's
    YOLO detects in the node's composite views) or both (both runs, side by side); see
    :mod:`~real2sim.evaluate.perception`."""
    perception_model: str | None = None
    """The detector of ``perception``: the model the capture was tagged with; None: as
    ``real2sim tag`` finds one."""
    workers: int = 1
    """Processes (or, with ``executor`` ray, the local Ray instance's CPUs) the work plan's
    units run on; 1: all in this process. Never changes a result."""
    executor: str = "local"
    """local (this machine) or ray (:mod:`~real2sim.evaluate.executors`)."""
    ray_address: str | None = None
    """The Ray cluster to run on (``ray start --head`` prints it); None: a local instance."""


def agent_name(agent: str | Agent) -> str:
    return agent.strip().lower() if isinstance(agent, str) else agent.name


def choose_starts(dom: DomView, count: int, seed: int, no_stay: bool = False) -> list[str]:
    """``random.Random(seed).sample`` of the DOM's nodes (nodes with a neighbour if no_stay)."""
    nodes = [node for node in dom.node_ids if not no_stay or dom.neighbours[dom.index[node]]]
    if not nodes:
        raise GraphError(
            f"{dom.source}: no node to start from: without staying every start needs a "
            "neighbour; allow staying (--stay or --protocol free)."
        )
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

    ``options`` are the other :class:`EvaluationConfig` fields (``protocol``, ``no_stay``,
    ``train_steps``, ``policy_dir``, ``scenarios``, ...) and ``inputs`` / ``log`` / ``names``
    of :func:`run`.
    """
    inputs = options.pop("inputs", ())
    log = options.pop("log", None)
    names = options.pop("names", None)
    config = EvaluationConfig(
        agents=tuple(agents), starts=starts, episodes=episodes, seed=seed, **options
    )
    groups = (
        [dom_documents_by_scenario]
        if isinstance(dom_documents_by_scenario, Mapping)
        else list(dom_documents_by_scenario)
    )
    return run(config, groups, inputs=inputs, progress=progress, log=log, names=names)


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
    protocol_rules.check_options(config.protocol, config.static_seed, config.train_episodes)
    if config.ta not in TA_READINGS:
        raise InputError(f"--ta {shown(config.ta)}: use one of {', '.join(TA_READINGS)}.")
    if config.ta == "set" and not config.ta_set:
        raise InputError("--skip-ta-set: the table shows the node-set TA (--ta set); drop one.")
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
    check_perception(config.perception)
    executors.check(config.executor, config.workers, config.ray_address)
    if _uses_learning(config):
        from real2sim.evaluate.env import check_n_envs

        check_n_envs(config.n_envs)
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


def resolve_rules(
    config: EvaluationConfig, groups: Sequence[Mapping[str, Mapping[str, Any]]]
) -> protocol_rules.Rules:
    """The rules ``config`` asks for on these DOMs (auto: paper for Matterport3D scans)."""
    return protocol_rules.resolve(
        config.protocol,
        groups,
        config.episodes,
        no_stay=config.no_stay,
        static_seed=config.static_seed,
        train_episodes=config.train_episodes,
    )


def prepare(
    config: EvaluationConfig,
    groups: Sequence[Mapping[str, Mapping[str, Any]]],
    warnings: list[str],
    names: Sequence[str | None] | None = None,
) -> tuple[protocol_rules.Rules, list[dict[str, Mapping[str, Any]]], list[str]]:
    """The rules, each graph's DOMs as they are scored (static first: derived where missing,
    then the protocol's object set and static placements) and each graph's label."""
    plans = plan(config, groups)
    rules = resolve_rules(config, groups)
    labels = [
        graph_label(p.given[p.base_scenario], names[i] if names else None)
        for i, p in enumerate(plans)
    ]
    prepared = []
    for graph_plan, label in zip(plans, labels, strict=True):
        group = derive(graph_plan, config.episodes, warnings, label)
        if rules.same_objects:
            group = protocol_rules.common_objects(group, label, warnings)
        if rules.static_seed == "fixed":
            group = {**group, "static": protocol_rules.fix_static(group["static"])}
        prepared.append(group)
    return rules, prepared, labels


def run(
    config: EvaluationConfig,
    groups: Sequence[Mapping[str, Mapping[str, Any]]],
    inputs: Iterable[Mapping[str, Any]] = (),
    progress: Callable[[int, int], None] | None = None,
    log: Callable[[str], None] | None = None,
    training_progress: Callable[[str], Callable[[int, int], None]] | None = None,
    names: Sequence[str | None] | None = None,
    perception: Sequence[GraphPerception] | None = None,
    store: BlockStore | None = None,
) -> dict[str, Any]:
    """The protocol (module docstring) on every graph of ``groups``; returns a results document
    (with the run's ``timing``; :func:`for_storage` is what to write).

    With ``config.perception`` detector or both, ``perception`` gives per graph what the
    detector finds at each node (:func:`real2sim.evaluate.perception.detect`): each DOM is
    scored as it sees it (both: also as it is), with the same agents and trained policies.

    ``progress(done, total)`` counts agent episodes; ``training_progress(description)`` gives a
    ``(steps done, steps)`` callback for each policy trained; ``names`` name the graphs in
    warnings where the graph has no name of its own (e.g. the DOM files). A user's agent (an
    Agent instance) runs guarded (:mod:`~real2sim.evaluate.user_agents`): its failure, exit or
    time-out is an AgentError naming it."""
    warnings: list[str] = []
    rules, prepared, labels = prepare(config, groups, warnings, names)
    config = replace(config, no_stay=rules.no_stay)
    views = [DomView(group["static"], source=f"{label} static DOM")
             for group, label in zip(prepared, labels, strict=True)]  # fmt: skip
    start_nodes = [choose_starts(v, config.starts, config.seed, rules.no_stay) for v in views]
    warnings.extend(_fewer_starts(config, labels, start_nodes, rules.no_stay))
    guards = [guarded(a, config.agent_timeout) for a in config.agents if not isinstance(a, str)]
    config = replace(config, agents=tuple(_with_guards(config.agents, guards)))
    perceptions = scored_as(config.perception)
    if perceptions != ("perfect",) and perception is None:
        raise InputError(
            f"--perception {config.perception} needs what the detector finds at each node: "
            "give perception= (real2sim.evaluate.perception.detect), or run it through "
            "real2sim.evaluate.stage.run."
        )
    total = len(perceptions) * sum(
        len(group) * len(starts) * config.episodes * len(config.agents)
        for group, starts in zip(prepared, start_nodes, strict=True)
    )
    progress_of = shared_progress(progress, total, perceptions)
    detectors: Sequence[GraphPerception] = perception or ()
    scorings = {
        seen_as: work_plan.new_scoring(config, rules, total, progress_of(seen_as))
        for seen_as in perceptions
    }
    maker = AgentMaker(config, rules, log, training_progress)
    graphs = [
        _graph_entry(group, static_view, starts, label, config.episodes)
        for group, static_view, starts, label in zip(
            prepared, views, start_nodes, labels, strict=True
        )
    ]
    executor, plain = _executor(config)
    driver = work_plan.Driver(
        config, rules, maker, scorings, executor, detectors, store, log, training_progress
    )
    blocks = work_plan.blocks_of(prepared, start_nodes, labels)
    try:
        driver.run(blocks)
    finally:
        executor.close()
        for guard in guards:
            guard.close()
    scoring = scorings[perceptions[0]]
    scoring.training = maker.entries
    work = {  # how the run went, not a result: in the timing, which is not stored
        "executor": executor.name,
        "workers": 1 if plain else config.workers,
        "blocks": len(blocks) * len(scorings),
        "resumed_blocks": driver.resumed,
        "note": "--workers/--executor ignored: your own agents and the llm agents run in this "
        "process only, so everything ran here."
        if plain and (config.workers > 1 or config.executor != "local")
        else None,
    }
    for each in scorings.values():
        warnings.extend(each.inexact_warning())
    perceived = None
    if perception is not None and config.perception != "perfect":
        records = {seen_as: each.records for seen_as, each in scorings.items()}
        perceived = results_entry(
            config.perception, perception, prepared, config.episodes, records,
            scoring.names, _scenarios_run(prepared),
        )  # fmt: skip
        warnings.extend(perception_warnings(perceived, labels))
    used_starts = max(len(starts) for starts in start_nodes)
    document = _results_document(
        config, rules, prepared, graphs, inputs, scoring, warnings, used_starts, perceived
    )
    document["timing"]["work"] = work
    return document


def _executor(config: EvaluationConfig) -> tuple[executors.Executor, bool]:
    """Where the work plan runs, and whether it was brought back into this process (your own
    agents and the endpoint LLM agents live in this process only)."""
    wants_workers = config.workers > 1 or config.executor != "local"
    if wants_workers and any(not isinstance(agent, str) for agent in config.agents):
        return executors.InProcess(), True
    return executors.make_executor(config.executor, config.workers, config.ray_address), False


def _with_guards(agents: Sequence[str | Agent], guards: Sequence[Agent]) -> list[str | Agent]:
    """``agents`` with each Agent instance replaced by its guard, in order."""
    replaced = iter(guards)
    return [agent if isinstance(agent, str) else next(replaced) for agent in agents]


def _uses_learning(config: EvaluationConfig) -> bool:
    return any(isinstance(a, str) and agent_name(a) in LEARNED_AGENTS for a in config.agents)


def _fewer_starts(
    config: EvaluationConfig,
    labels: Sequence[str],
    start_nodes: Sequence[Sequence[str]],
    no_stay: bool,
) -> list[str]:
    """A warning per graph with fewer possible start nodes than --starts asked for."""
    return [
        f"{label}: {len(starts)} start nodes used, not {cut(str(config.starts))} (--starts): "
        f"the graph has only {len(starts)} nodes"
        + (" with a neighbour" if no_stay else "")
        + " to start from."
        for label, starts in zip(labels, start_nodes, strict=True)
        if len(starts) < config.starts
    ]


def _graph_entry(
    group: Mapping[str, Mapping[str, Any]],
    static_view: DomView,
    starts: list[str],
    label: str,
    episodes: int,
) -> dict[str, Any]:
    static = group["static"]
    return {
        "graph_sha256": static_view.graph_sha256,
        "name": label,
        "matterport": protocol_rules.is_matterport(static),
        "paper_scan": protocol_rules.is_matterport(static) and is_paper_scan(label),
        "nodes": len(static_view.node_ids),
        "edges": len(static["graph"]["edges"]),
        "steps": static_view.steps,
        "objects": len(static_view.objects),
        "object_names": list(static_view.objects),
        "starts": starts,
        "doms": {s: dom_content_sha256(d) for s, d in group.items()},
        "test_seeds": {s: protocol_rules.episode_seeds(d, episodes) for s, d in group.items()},
    }


def _scenarios_run(prepared: Sequence[Mapping[str, Any]]) -> list[str]:
    return [s for s in ("static", *DYNAMIC_SCENARIOS) if any(s in g for g in prepared)]


def _results_document(
    config: EvaluationConfig, rules: protocol_rules.Rules, prepared: Sequence[Mapping[str, Any]],
    graphs: list[dict[str, Any]], inputs: Iterable[Mapping[str, Any]], scoring: Scoring,
    warnings: list[str], used_starts: int, perceived: dict[str, Any] | None = None,
) -> dict[str, Any]:  # fmt: skip
    """The results document: ``params`` record the starts really used (at most the nodes);
    a run with a detector adds ``params.perception`` and its ``perception`` entry."""
    names = scoring.names
    scenarios_run = _scenarios_run(prepared)
    input_entries = [dict(entry) for entry in inputs] or [
        {"path": f"<{scenario} DOM {graph['graph_sha256'][:12]}>", "sha256": sha, "kind": "dom"}
        for graph in graphs
        for scenario, sha in graph["doms"].items()
    ]
    learning = _uses_learning(config)
    records = scoring.records
    warnings.extend(saturation_warnings(records, graphs))
    for graph in graphs:
        graph["saturated"] = any(w.startswith(f"{graph['name']}: saturated") for w in warnings)
    document = documents.new_document(
        RESULTS_KIND,
        params={
            "agents": names,
            "starts": used_starts,
            "episodes": config.episodes,
            "seed": config.seed,
            "scenarios": scenarios_run,
            "protocol": rules.protocol,
            "no_stay": rules.no_stay,
            "same_objects": rules.same_objects,
            "static_seed": rules.static_seed,
            "train_episodes": rules.train_episodes if learning else None,
            "ta": config.ta,
            **({} if config.ta_set else {"ta_set": False}),  # computed: the params it had
            "train_steps": config.train_steps if learning else None,
            "sample_policies": config.sample_policies if learning else None,
            # Only when not 1, so a one-env run's document is as it always was.
            **({"n_envs": config.n_envs} if learning and config.n_envs != 1 else {}),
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
    if perceived is not None:  # a perfect run's document is as it always was
        document["params"]["perception"] = perceived["mode"]
        document["perception"] = perceived
    return document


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
