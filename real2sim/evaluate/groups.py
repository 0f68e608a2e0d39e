"""The DOMs of one evaluation, per graph: grouped by graph and keyed by scenario, checked, and
the scenarios that were not given (the static baseline, those named with ``--scenarios``) made
with domify from a given one. Planning comes first and reads only the given DOMs, so every
count is checked (:mod:`real2sim.evaluate.limits`) before anything is derived.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from real2sim import documents, domify
from real2sim.errors import InputError
from real2sim.evaluate.aggregate import DYNAMIC_SCENARIOS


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
    dom: Mapping[str, Any], scenario: str, episodes: int, seed: int | None = None
) -> tuple[dict[str, Any], list[str]]:
    """A DOM of another scenario on the same graph, T and seed (or ``seed``), with the DOM's
    objects and their places (how the static baseline, or a scenario asked for with
    ``--scenarios``, is made when it is not given, and the episodes learned agents train on),
    and the objects left out because none of their places is in the graph.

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
        seed=int(dom.get("seed", 0)) if seed is None else seed,
    )
    return domify.run(config, dom).document, skipped


def static_counterpart(dom: Mapping[str, Any], episodes: int) -> tuple[dict[str, Any], list[str]]:
    """The static DOM of the same graph, T and seed, with the DOM's objects (the RCS baseline)."""
    return counterpart(dom, "static", episodes)


def check_group(group: Mapping[str, Mapping[str, Any]], episodes: int) -> None:
    """One graph, one T, and at least ``episodes`` episodes in every DOM of ``group``."""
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


def normalised(group: Mapping[str, Mapping[str, Any]]) -> dict[str, Mapping[str, Any]]:
    """``group`` keyed by canonical scenario names ("fully-routine" -> "routine")."""
    result: dict[str, Mapping[str, Any]] = {}
    for key, document in group.items():
        scenario = domify.normalise_scenario(key)
        if scenario in result:
            raise InputError(f"scenario {scenario!r} given twice for one graph.")
        result[scenario] = document
    return result


@dataclass
class GraphPlan:
    """What one graph's evaluation needs, known from the given DOMs alone."""

    given: dict[str, Mapping[str, Any]]
    """The given DOMs by (normalised) scenario."""
    dynamic: list[str]
    """The dynamic scenarios to evaluate, in the paper's order."""
    missing: list[str]
    """Scenarios to derive: the static baseline and those asked for but not given."""
    base_scenario: str
    """The given DOM the missing ones are derived from (room-bound ones first)."""

    @property
    def scenarios(self) -> int:
        """How many scenarios are scored: the static baseline and the dynamic ones."""
        return 1 + len(self.dynamic)

    @property
    def nodes(self) -> int:
        return len(self.given[self.base_scenario]["graph"]["nodes"])


def plan_graph(group: Mapping[str, Mapping[str, Any]], wanted: Sequence[str] | None) -> GraphPlan:
    """The plan for one group of DOMs (scenario -> DOM); ``wanted`` the --scenarios, if any."""
    given = normalised(group)
    if not any(s in given for s in DYNAMIC_SCENARIOS) and wanted is None:
        raise InputError(
            "no dynamic DOM (random, semi-routine or routine) to evaluate against the static "
            "baseline; give one, or name the scenarios to derive with --scenarios."
        )
    # Room-bound objects first, since a random DOM's objects may have no room.
    base_scenario = next(s for s in ("semi-routine", "routine", "static", "random") if s in given)
    missing = list(dict.fromkeys(s for s in ("static", *(wanted or ())) if s not in given))
    dynamic = [
        s
        for s in DYNAMIC_SCENARIOS
        if (s in given or s in missing) and (wanted is None or s in wanted)
    ]
    if not dynamic:
        listed = ", ".join(s for s in (*DYNAMIC_SCENARIOS, "static") if s in given)
        raise InputError(
            f"no dynamic scenario to evaluate (given: {listed}); name one with "
            "--scenarios random,semi-routine,routine."
        )
    return GraphPlan(given, dynamic, missing, base_scenario)


def check_given(plan: GraphPlan, episodes: int) -> None:
    """The given DOMs that will be scored share a graph and T and have ``episodes`` episodes."""
    scored = ("static", *plan.dynamic)
    check_group({s: d for s, d in plan.given.items() if s in scored}, episodes)


def graph_label(document: Mapping[str, Any], name: str | None = None) -> str:
    """How warnings and tables name a graph: its scan id (``graph.name``), else ``name`` (the
    DOM file it came from), else the start of its sha256."""
    own = document["graph"].get("graph", {}).get("name")
    if own:
        return str(own)[:80]
    if name:
        return name[:80]
    sha = str(document.get("graph_sha256") or documents.sha256_json(document["graph"]))
    return f"graph {sha[:12]}"


def derive(
    plan: GraphPlan, episodes: int, warnings: list[str], label: str | None = None
) -> dict[str, Mapping[str, Any]]:
    """The graph's DOMs to score, static first: the given ones and the missing ones made with
    domify from the base DOM (each with a warning saying so)."""
    group = dict(plan.given)
    base = group[plan.base_scenario]
    label = label or graph_label(base)
    for scenario in plan.missing:
        group[scenario], skipped = counterpart(base, scenario, max(episodes, 1))
        warnings.append(
            f"{label}: no {scenario} DOM given; derived "
            f"one with domify from the {plan.base_scenario} DOM (scenario {scenario}, seed "
            f"{base.get('seed', 0)}, the same T, objects and places"
            + (f"; without {', '.join(skipped)}: no place in the graph)." if skipped else ").")
        )
    selected = {"static": group["static"], **{s: group[s] for s in plan.dynamic}}
    check_group(selected, episodes)
    return selected
