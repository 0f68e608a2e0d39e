"""Aggregating an evaluation's records: the paper's table (per agent, metric and scenario), the
per-graph summary (SR, TA, found, |O*|, TTF, CSR) and pooling results run separately."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from real2sim.errors import InputError
from real2sim.evaluate import metrics

DYNAMIC_SCENARIOS: tuple[str, ...] = ("random", "semi-routine", "routine")
"""The paper's column order."""


def per_solve_ms(seconds: float, count: int) -> float | None:
    """Milliseconds per solve, or None when there was none."""
    return round(seconds * 1000 / count, 3) if count else None


def _mean_percent(values: Iterable[float | None]) -> float | None:
    """The mean in percent; None when a value is missing (a reading the run did not compute)."""
    items = list(values)
    if any(item is None for item in items):
        return None
    value = metrics.mean(item for item in items if item is not None)
    return None if value is None else value * 100.0


def navigation_table(
    records: Sequence[Mapping[str, Any]],
    agents: Sequence[str],
    scenarios: Sequence[str],
    ta_field: str = "ta",
) -> list[dict[str, Any]]:
    """Rows of the paper's table: per agent, metric (SR, TA) and scenario (and ``average``);
    TA from the records' ``ta_field`` (``ta``: the run's reading, or ``ta_time``/``ta_set``)."""
    by_key: dict[tuple[str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for record in records:
        by_key[(record["agent"], record["scenario"])].append(record)
    dynamic = [s for s in scenarios if s != "static"]
    rows: list[dict[str, Any]] = []
    for agent in agents:
        for metric, field in (("SR", "sr"), ("TA", ta_field)):
            static = _mean_percent(r[field] for r in by_key[(agent, "static")])
            dom_means: list[float] = []
            for scenario in dynamic:
                dom = _mean_percent(r[field] for r in by_key[(agent, scenario)])
                if dom is not None:
                    dom_means.append(dom)
                rows.append(_cell(agent, metric, scenario, static, dom))
            average = sum(dom_means) / len(dom_means) if dom_means else None
            rows.append({**_cell(agent, metric, "average", static, average), "over": dynamic})
    return rows


def average_label(over: Sequence[str]) -> str:
    """The Average column's title: which scenarios it averages, when not the paper's three."""
    if len(over) == len(DYNAMIC_SCENARIOS):
        return "Average"
    return f"Average of {len(over)} ({', '.join(over)})" if over else "Average"


SATURATED_SHARE = 0.5
"""A graph is saturated when in more than this share of its episodes the optimum is every
object (or the Oracle finds everything in every scenario)."""


def saturation_warnings(
    records: Sequence[Mapping[str, Any]], graphs: Sequence[Mapping[str, Any]]
) -> list[str]:
    """Warnings that a graph cannot tell the agents apart: ``|O*|`` equals every object in most
    episodes, or the Oracle scores 100 in every one."""
    warnings = []
    for index, graph in enumerate(graphs):
        mine = [r for r in records if r["graph"] == index]
        episodes = {(r["scenario"], r["start"], r["episode"]): r["optimum"] for r in mine}
        objects = graph.get("objects", 0)
        everything = sum(1 for value in episodes.values() if value >= objects)
        oracle = [r["sr"] for r in mine if r["agent"] == "oracle"]
        perfect = bool(oracle) and min(oracle) == 1.0
        if episodes and (everything > SATURATED_SHARE * len(episodes) or perfect):
            share = round(100 * everything / len(episodes))
            warnings.append(
                f"{graph['name']}: saturated: |O*| is every object ({objects}) in {share}% of "
                "the episodes"
                + (", the Oracle finds all of them" if perfect else "")
                + ", so SR, TA and RCS cannot tell the agents apart; use a larger graph, more "
                "objects or a shorter T."
            )
    return warnings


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
                        "ta_time": _mean_percent(r.get("ta_time", r["ta"]) for r in chosen),
                        "ta_set": _mean_percent(r.get("ta_set", r["ta"]) for r in chosen),
                        "found": metrics.mean(r["found"] for r in chosen),
                        "optimum": metrics.mean(r["optimum"] for r in chosen),
                        "ttf": metrics.mean(found_ttf),
                        "never_found": len(chosen) - len(found_ttf),
                        "csr": [round(value * 100.0, 3) for value in csr],
                    }
                )
    return rows


PERCEIVED_FIELDS: tuple[str, ...] = ("sr", "ta", "found", "optimum")
"""What the perception comparison puts side by side (summary means, SR and TA in %)."""


def perception_side_by_side(
    perfect: Sequence[Mapping[str, Any]],
    detector: Sequence[Mapping[str, Any]],
    end_to_end: Mapping[tuple[str, str], float | None],
) -> list[dict[str, Any]]:
    """Per agent and scenario (all graphs pooled), each of :data:`PERCEIVED_FIELDS` from two
    summaries: ``sr_perfect``, ``sr_detector``, ``ta_perfect``, ...; missing cells are None;
    and ``sr_detector_true_optimum`` from ``end_to_end`` (:func:`end_to_end_sr`)."""
    by_key = {(row["agent"], row["scenario"]): row for row in detector if row["graph"] == "all"}
    rows = []
    for row in perfect:
        if row["graph"] != "all":
            continue
        key = (row["agent"], row["scenario"])
        other = by_key.get(key, {})
        cells = {"agent": row["agent"], "scenario": row["scenario"]}
        for name in PERCEIVED_FIELDS:
            cells[f"{name}_perfect"] = row[name]
            cells[f"{name}_detector"] = other.get(name)
        cells["sr_detector_true_optimum"] = end_to_end.get(key)
        rows.append(cells)
    return rows


def end_to_end_sr(
    perfect: Sequence[Mapping[str, Any]], detector: Sequence[Mapping[str, Any]]
) -> dict[tuple[str, str], float | None]:
    """Per agent and scenario, the mean of found through the detector / ``|O*|`` of the world
    as it is (the perfect run's optimum of the same episode), in percent."""
    optimum = {
        (r["graph"], r["scenario"], r["agent"], r["start"], r["episode"]): r["optimum"]
        for r in perfect
    }
    values: dict[tuple[str, str], list[float]] = defaultdict(list)
    for r in detector:
        true = optimum[(r["graph"], r["scenario"], r["agent"], r["start"], r["episode"])]
        values[(r["agent"], r["scenario"])].append(metrics.success_rate(r["found"], true))
    return {key: _mean_percent(found) for key, found in values.items()}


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
        if "perception" in result:
            raise InputError(
                f"results of --perception {result['perception']['mode']} cannot be merged (the "
                "detector's tables are per run); evaluate the graphs in one run instead."
            )
        offset = len(graphs)
        graphs.extend(result["graphs"])
        records.extend({**r, "graph": r["graph"] + offset} for r in result["records"])
        training.extend({**t, "graph": t["graph"] + offset} for t in result["training"])
        scenarios.extend(s for s in result["params"]["scenarios"] if s not in scenarios)
    order = [s for s in ("static", *DYNAMIC_SCENARIOS) if s in scenarios]
    timing: dict[str, Any] = {}
    for key in (
        "optimum_solves",
        "optimum_seconds",
        "alignment_solves",
        "alignment_seconds",
        "set_alignment_solves",
        "set_alignment_seconds",
    ):
        timing[key] = sum(r.get("timing", {}).get(key, 0) for r in results)
    timing["optimum_ms_per_solve"] = per_solve_ms(
        timing["optimum_seconds"], timing["optimum_solves"]
    )
    timing["alignment_ms_per_solve"] = per_solve_ms(
        timing["alignment_seconds"], timing["alignment_solves"]
    )
    timing["set_alignment_ms_per_solve"] = per_solve_ms(
        timing["set_alignment_seconds"], timing["set_alignment_solves"]
    )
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
