"""The paper's evaluation protocol: agents x scenarios x starts x episodes, scored against the
exact optimum, aggregated into the layout of the paper's Table of navigation results.

For each graph (a group of DOMs of one scene graph, one DOM per scenario; the static scenario is
the baseline and is derived with ``domify`` when not given):

1. ``|r|`` start nodes are drawn once with ``random.Random(seed).sample(nodes, |r|)`` (nodes in
   the DOM's order), and used for every scenario and agent.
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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from real2sim import documents, domify
from real2sim.errors import GraphError, InputError
from real2sim.evaluate import metrics
from real2sim.evaluate.agents import LEARNED_AGENTS, Agent, make_agent, run_episode
from real2sim.evaluate.optimum import Alignment, EpisodeSearch, Optimum
from real2sim.evaluate.task import DomView, dom_content_sha256

RESULTS_KIND = "results"
RESULTS_VERSION = 1
DYNAMIC_SCENARIOS: tuple[str, ...] = ("random", "semi-routine", "routine")
"""The paper's column order."""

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
    """|r|, start nodes per graph (fewer if the graph is smaller)."""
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


def agent_name(agent: str | Agent) -> str:
    return agent.strip().lower() if isinstance(agent, str) else agent.name


def group_doms(
    doms: Iterable[Mapping[str, Any]], sources: Sequence[str] | None = None
) -> list[dict[str, Mapping[str, Any]]]:
    """Group DOM documents by graph (``graph_sha256``), keyed by scenario, in input order.

    The scenario of a DOM is its ``params.scenario``; two DOMs of one graph and scenario are an
    error (evaluate them separately).
    """
    groups: dict[str, dict[str, Mapping[str, Any]]] = {}
    for position, document in enumerate(doms):
        source = sources[position] if sources else f"DOM #{position + 1}"
        scenario = str(document.get("params", {}).get("scenario", ""))
        if scenario == "mixed" or not scenario:
            raise InputError(
                f"{source}: its objects follow several scenarios ({scenario or 'none recorded'});"
                " evaluate DOMs whose objects share one scenario, as the paper does."
            )
        graph = str(document.get("graph_sha256") or documents.sha256_json(document["graph"]))
        group = groups.setdefault(graph, {})
        if scenario in group:
            raise InputError(
                f"{source}: a second {scenario} DOM of the same graph; give one DOM per scenario "
                "and graph."
            )
        group[scenario] = document
    return list(groups.values())


def counterpart(
    dom: Mapping[str, Any], scenario: str, episodes: int
) -> tuple[dict[str, Any], list[str]]:
    """A DOM of another scenario on the same graph, T and seed, with the DOM's objects and their
    places (how the static baseline, or a scenario asked for with ``--scenarios``, is made when
    it is not given), and the objects left out because none of their places is in the graph.

    A random DOM's objects may have no room in the graph: they are dropped from a room-bound
    counterpart (static, semi-routine, routine) and named in the second value.
    """
    scenario = domify.normalise_scenario(scenario)
    graph = dom["graph"]
    rooms = {node.get("room") for node in graph["nodes"]} - {None}
    node_ids = {str(node["id"]) for node in graph["nodes"]}
    habits: dict[str, dict[str, Any]] = {}
    skipped: list[str] = []
    for entry in dom["objects"]:
        places = [room for room in entry.get("rooms", []) if room in rooms]
        nodes = [node for node in entry.get("nodes", []) if node in node_ids]
        if scenario != "random" and not places and not nodes:
            skipped.append(entry["name"])
            continue
        habits[entry["name"]] = {
            "label": entry.get("label", entry["name"]),
            "places": [],
            "rooms": places,
            "nodes": nodes,
        }
    if not habits:
        raise InputError(
            f"cannot derive a {scenario} DOM from the {dom['params'].get('scenario')} DOM: none "
            "of its objects has a room or node in the graph; give one made with "
            f"'real2sim domify --scenario {scenario}' on the same graph."
        )
    config = domify.DomifyConfig(
        scenario=scenario,
        habits=habits,
        steps=int(dom["steps"]),
        episodes=max(1, episodes),
        seed=int(dom.get("seed", 0)),
    )
    return domify.run(config, dom).document, skipped


def static_counterpart(dom: Mapping[str, Any], episodes: int) -> tuple[dict[str, Any], list[str]]:
    """The static DOM of the same graph, T and seed, with the DOM's objects (the RCS baseline)."""
    return counterpart(dom, "static", episodes)


def _check_group(group: Mapping[str, Mapping[str, Any]], episodes: int) -> None:
    graphs = {
        str(d.get("graph_sha256") or documents.sha256_json(d["graph"])) for d in group.values()
    }
    if len(graphs) > 1:
        raise InputError(
            "the DOMs of one evaluation must share a graph; got graphs "
            + ", ".join(sorted(g[:12] for g in graphs))
        )
    steps = {int(d["steps"]) for d in group.values()}
    if len(steps) > 1:
        raise InputError(
            f"the DOMs of one graph must have the same T (steps); got {sorted(steps)}. "
            "Re-run domify with the same --steps."
        )
    for scenario, document in group.items():
        if len(document["episodes"]) < episodes:
            raise InputError(
                f"the {scenario} DOM has {len(document['episodes'])} episodes but {episodes} were "
                f"asked for; use --episodes {len(document['episodes'])} or domify more episodes."
            )


def _normalised(group: Mapping[str, Mapping[str, Any]]) -> dict[str, Mapping[str, Any]]:
    result: dict[str, Mapping[str, Any]] = {}
    for key, document in group.items():
        scenario = domify.normalise_scenario(key)
        if scenario in result:
            raise InputError(f"scenario {scenario!r} given twice for one graph.")
        result[scenario] = document
    return result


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


@dataclass
class _Timing:
    optimum_seconds: float = 0.0
    optimum_solves: int = 0
    alignment_seconds: float = 0.0
    alignment_solves: int = 0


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
    ``(steps done, steps)`` callback for each policy trained."""
    if config.starts < 1:
        raise InputError(f"--starts must be at least 1, got {config.starts}.")
    if config.episodes < 1:
        raise InputError(f"--episodes must be at least 1, got {config.episodes}.")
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
    wanted = (
        tuple(domify.normalise_scenario(s) for s in config.scenarios)
        if config.scenarios is not None
        else None
    )
    warnings: list[str] = []
    prepared: list[dict[str, Mapping[str, Any]]] = []
    for group in groups:
        group = _normalised(group)
        given = [s for s in (*DYNAMIC_SCENARIOS, "static") if s in group]
        if not any(s in group for s in DYNAMIC_SCENARIOS) and wanted is None:
            raise InputError(
                "no dynamic DOM (random, semi-routine or routine) to evaluate against the static "
                "baseline; give one, or name the scenarios to derive with --scenarios."
            )
        # Scenarios asked for but not given, and the static baseline, are made with domify from
        # a given DOM: room-bound objects first, since a random DOM's objects may have no room.
        missing = [s for s in ("static", *(wanted or ())) if s not in group]
        base_scenario = next(
            s for s in ("semi-routine", "routine", "static", "random") if s in group
        )
        base = group[base_scenario]
        for scenario in dict.fromkeys(missing):
            group[scenario], skipped = counterpart(base, scenario, max(config.episodes, 1))
            warnings.append(
                f"graph {str(base.get('graph_sha256', ''))[:12]}: no {scenario} DOM given; derived "
                f"one with domify from the {base_scenario} DOM (scenario {scenario}, seed "
                f"{base.get('seed', 0)}, the same T, objects and places"
                + (f"; without {', '.join(skipped)}: no place in the graph)." if skipped else ").")
            )
        dynamic = [s for s in DYNAMIC_SCENARIOS if s in group and (wanted is None or s in wanted)]
        if not dynamic:
            raise InputError(
                f"no dynamic scenario to evaluate (given: {', '.join(given)}); name one with "
                "--scenarios random,semi-routine,routine."
            )
        selected = {"static": group["static"], **{s: group[s] for s in dynamic}}
        _check_group(selected, config.episodes)
        prepared.append(selected)

    views = [DomView(group["static"], source="static DOM") for group in prepared]
    start_nodes = [choose_starts(v, config.starts, config.seed, config.no_stay) for v in views]
    total = sum(
        len(group) * len(starts) * config.episodes * len(config.agents)
        for group, starts in zip(prepared, start_nodes, strict=True)
    )
    done = 0
    timing = _Timing()
    agent_seconds: dict[str, float] = defaultdict(float)
    records: list[dict[str, Any]] = []
    graphs: list[dict[str, Any]] = []
    training: list[dict[str, Any]] = []
    input_entries = [dict(entry) for entry in inputs]
    uses_learning = any(
        isinstance(a, str) and agent_name(a) in LEARNED_AGENTS for a in config.agents
    )

    for graph_index, (group, static_view, starts) in enumerate(
        zip(prepared, views, start_nodes, strict=True)
    ):
        graphs.append(
            {
                "graph_sha256": static_view.graph_sha256,
                "nodes": len(static_view.node_ids),
                "edges": len(group["static"]["graph"]["edges"]),
                "steps": static_view.steps,
                "objects": len(static_view.objects),
                "starts": starts,
                "doms": {s: dom_content_sha256(d) for s, d in group.items()},
            }
        )
        for scenario, document in group.items():
            view = static_view if scenario == "static" else DomView(document, f"{scenario} DOM")
            agents = _instantiate(
                config, view, scenario, graph_index, training, log, training_progress
            )
            searches = [
                EpisodeSearch(view.episode(e), config.no_stay) for e in range(config.episodes)
            ]
            optimum_cache: dict[tuple[Any, str], Optimum] = {}
            alignment_cache: dict[tuple[Any, str, tuple[str, ...]], Alignment] = {}
            for start in starts:
                for agent in agents:
                    agent.start_trial(view, start)
                for search in searches:
                    episode = search.episode
                    key = (episode.positions, start)
                    optimum = optimum_cache.get(key)
                    if optimum is None:
                        began = time.perf_counter()
                        optimum = search.optimum(start)
                        timing.optimum_seconds += time.perf_counter() - began
                        timing.optimum_solves += 1
                        optimum_cache[key] = optimum
                    for name, agent in zip(names, agents, strict=True):
                        began = time.perf_counter()
                        outcome = run_episode(agent, episode, start, config.no_stay)
                        agent_seconds[name] += time.perf_counter() - began
                        align_key = (episode.positions, start, outcome.trajectory)
                        alignment = alignment_cache.get(align_key)
                        if alignment is None:
                            began = time.perf_counter()
                            alignment = search.alignment(optimum, outcome.trajectory)
                            timing.alignment_seconds += time.perf_counter() - began
                            timing.alignment_solves += 1
                            alignment_cache[align_key] = alignment
                        record: dict[str, Any] = {
                            "graph": graph_index,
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
                        if config.keep_trajectories:
                            record["trajectory"] = list(outcome.trajectory)
                            record["aligned_optimal"] = list(alignment.trajectory)
                        records.append(record)
                        done += 1
                        if progress is not None:
                            progress(done, total)
                for search in searches:
                    search.clear_cache()
        if log is not None:
            log(f"graph {graph_index + 1}/{len(prepared)} done ({len(static_view.node_ids)} nodes)")

    scenarios_run = [s for s in ("static", *DYNAMIC_SCENARIOS) if any(s in g for g in prepared)]
    if not input_entries:
        for graph in graphs:
            for scenario, sha in graph["doms"].items():
                input_entries.append(
                    {
                        "path": f"<{scenario} DOM {graph['graph_sha256'][:12]}>",
                        "sha256": sha,
                        "kind": "dom",
                    }
                )
    libraries: dict[str, str] = {}
    if uses_learning:
        libraries = _learning_versions()
    document = {
        "format": documents.FORMAT_PREFIX + RESULTS_KIND,
        "version": RESULTS_VERSION,
        "producer": documents.producer(**libraries),
        "params": {
            "agents": names,
            "starts": config.starts,
            "episodes": config.episodes,
            "seed": config.seed,
            "scenarios": scenarios_run,
            "no_stay": config.no_stay,
            "train_steps": config.train_steps if uses_learning else None,
            "sample_policies": config.sample_policies if uses_learning else None,
        },
        "inputs": input_entries,
        "definitions": dict(DEFINITIONS),
        "graphs": graphs,
        "table": navigation_table(records, names, scenarios_run),
        "summary": summarise(records, names, scenarios_run, len(graphs)),
        "training": training,
        "timing": {
            "optimum_solves": timing.optimum_solves,
            "optimum_seconds": round(timing.optimum_seconds, 3),
            "optimum_ms_per_solve": _per(timing.optimum_seconds, timing.optimum_solves),
            "alignment_solves": timing.alignment_solves,
            "alignment_seconds": round(timing.alignment_seconds, 3),
            "alignment_ms_per_solve": _per(timing.alignment_seconds, timing.alignment_solves),
            "agent_seconds": {name: round(agent_seconds[name], 3) for name in names},
        },
        "warnings": warnings,
        "records": records,
    }
    return document


RUN_FACTS: tuple[str, ...] = ("seconds", "reused", "policy_path")
"""Training entries' fields that describe this run (how long, from the cache or not, where),
not its results."""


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


def _per(seconds: float, count: int) -> float | None:
    return round(seconds * 1000 / count, 3) if count else None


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


# ---------------------------------------------------------------------- aggregation


def _mean_percent(values: Iterable[float]) -> float | None:
    value = metrics.mean(values)
    return None if value is None else value * 100.0


def navigation_table(
    records: Sequence[Mapping[str, Any]], agents: Sequence[str], scenarios: Sequence[str]
) -> list[dict[str, Any]]:
    """Rows of the paper's table: per agent, metric (SR, TA) and scenario (and ``average``)."""
    by_key: dict[tuple[str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for record in records:
        by_key[(record["agent"], record["scenario"])].append(record)
    dynamic = [s for s in scenarios if s != "static"]
    rows: list[dict[str, Any]] = []
    for agent in agents:
        for metric, field in (("SR", "sr"), ("TA", "ta")):
            static = _mean_percent(r[field] for r in by_key[(agent, "static")])
            dom_means: list[float] = []
            for scenario in dynamic:
                dom = _mean_percent(r[field] for r in by_key[(agent, scenario)])
                if dom is not None:
                    dom_means.append(dom)
                rows.append(_cell(agent, metric, scenario, static, dom))
            average = sum(dom_means) / len(dom_means) if dom_means else None
            rows.append(_cell(agent, metric, "average", static, average))
    return rows


def _cell(
    agent: str, metric: str, scenario: str, static: float | None, dom: float | None
) -> dict[str, Any]:
    rcs = None if static is None or dom is None else metrics.relative_change(static, dom)
    return {
        "agent": agent,
        "metric": metric,
        "scenario": scenario,
        "static": static,
        "dom": dom,
        "rcs": rcs,
    }


def summarise(
    records: Sequence[Mapping[str, Any]],
    agents: Sequence[str],
    scenarios: Sequence[str],
    graphs: int,
) -> list[dict[str, Any]]:
    """Per (graph or all, agent, scenario): means of SR, TA, found, optimum, TTF, and CSR."""
    rows: list[dict[str, Any]] = []
    scopes: list[int | str] = ["all", *range(graphs)] if graphs > 1 else ["all"]
    for scope in scopes:
        for agent in agents:
            for scenario in scenarios:
                chosen = [
                    r
                    for r in records
                    if r["agent"] == agent
                    and r["scenario"] == scenario
                    and (scope == "all" or r["graph"] == scope)
                ]
                if not chosen:
                    continue
                per_episode: dict[int, list[Mapping[str, Any]]] = defaultdict(list)
                for record in chosen:
                    per_episode[record["episode"]].append(record)
                order = sorted(per_episode)
                csr = metrics.cumulative_success_rate(
                    [sum(r["found"] for r in per_episode[e]) for e in order],
                    [sum(r["optimum"] for r in per_episode[e]) for e in order],
                )
                found_ttf = [r["ttf"] for r in chosen if r["ttf"] is not None]
                rows.append(
                    {
                        "graph": scope,
                        "agent": agent,
                        "scenario": scenario,
                        "records": len(chosen),
                        "sr": _mean_percent(r["sr"] for r in chosen),
                        "ta": _mean_percent(r["ta"] for r in chosen),
                        "found": metrics.mean(r["found"] for r in chosen),
                        "optimum": metrics.mean(r["optimum"] for r in chosen),
                        "ttf": metrics.mean(found_ttf),
                        "never_found": len(chosen) - len(found_ttf),
                        "csr": [round(value * 100.0, 3) for value in csr],
                    }
                )
    return rows


def merge_results(results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Pool several results documents (e.g. one per graph, run separately) into one."""
    if not results:
        raise InputError("nothing to merge.")
    first = results[0]
    names = list(first["params"]["agents"])
    records: list[dict[str, Any]] = []
    graphs: list[dict[str, Any]] = []
    training: list[dict[str, Any]] = []
    scenarios: list[str] = []
    for result in results:
        if list(result["params"]["agents"]) != names:
            raise InputError("results to merge must have the same agents in the same order.")
        offset = len(graphs)
        graphs.extend(result["graphs"])
        records.extend({**r, "graph": r["graph"] + offset} for r in result["records"])
        training.extend({**t, "graph": t["graph"] + offset} for t in result["training"])
        scenarios.extend(s for s in result["params"]["scenarios"] if s not in scenarios)
    order = [s for s in ("static", *DYNAMIC_SCENARIOS) if s in scenarios]
    timing: dict[str, Any] = {}
    for key in ("optimum_solves", "optimum_seconds", "alignment_solves", "alignment_seconds"):
        timing[key] = sum(r.get("timing", {}).get(key, 0) for r in results)
    timing["optimum_ms_per_solve"] = _per(timing["optimum_seconds"], timing["optimum_solves"])
    timing["alignment_ms_per_solve"] = _per(timing["alignment_seconds"], timing["alignment_solves"])
    timing["agent_seconds"] = {
        name: round(
            sum(r.get("timing", {}).get("agent_seconds", {}).get(name, 0.0) for r in results), 3
        )
        for name in names
    }
    return {
        **{k: first[k] for k in ("format", "version", "producer", "definitions")},
        "params": {**first["params"], "scenarios": order},
        "inputs": [entry for r in results for entry in r["inputs"]],
        "graphs": graphs,
        "table": navigation_table(records, names, order),
        "summary": summarise(records, names, order, len(graphs)),
        "training": training,
        "timing": timing,
        "warnings": [w for r in results for w in r["warnings"]],
        "records": records,
    }
