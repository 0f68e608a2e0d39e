"""Outputs of an evaluation: the paper-layout table (markdown, CSV) with what a reader needs
to read it (the definitions, the rules, the training budget, the warnings), the figures, and
the paper's four inferences checked on our numbers."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.evaluate.aggregate import average_label
from real2sim.evaluate.figures import SCENARIO_TITLES, csr_figure, rcs_figure
from real2sim.evaluate.paper import PAPER_POLICY_OF, PAPER_SCENARIOS, paper_table

__all__ = [
    "DETECTION_HEADER",
    "SCENARIO_TITLES",
    "SIDE_BY_SIDE_HEADER",
    "caption",
    "csr_figure",
    "csv_table",
    "definitions_lines",
    "detection_rows",
    "inferences_markdown",
    "markdown_table",
    "paper_inferences",
    "rcs_figure",
    "shows_paper_rows",
    "side_by_side_rows",
    "write_report",
]

TA_LINES: dict[str, str] = {
    "time": "TA = max over the optimal trajectories tau* of the share of timesteps t at which "
    "tau*(t) is the agent's node (ta_time).",
    "set": "TA = max over the optimal trajectories tau* of |nodes of tau and tau*| / |nodes of "
    "tau*|, whenever each was there (ta_set).",
}
ZERO_SHOT_AGENTS = ("random", "oracle", "tap", "llm", "tap-llm", "lgx-embed", "tap-lgx-embed")
"""The agents that are not trained, which the paper's camping inference is about."""

SR_LINE = (
    "SR = objects the agent found / the most any trajectory finds (|O*|, the exact optimum "
    "under the same moves), per episode, averaged."
)
RCS_LINE = (
    "RCS = (DOM - Static) / max(DOM, Static) x 100: 0 means the agent does as well with moving "
    "objects as with static ones."
)


def _fmt(value: float | None, signed: bool = False) -> str:
    if value is None:
        return "-"
    return f"{value:+.1f}" if signed else f"{value:.1f}"


def _cells(results: Mapping[str, Any]) -> dict[tuple[str, str, str], Mapping[str, Any]]:
    return {(row["agent"], row["metric"], row["scenario"]): row for row in results["table"]}


def _columns(results: Mapping[str, Any]) -> list[str]:
    present = {row["scenario"] for row in results["table"]}
    return [s for s in PAPER_SCENARIOS if s in present]


def _average_over(results: Mapping[str, Any]) -> list[str]:
    for row in results["table"]:
        if row["scenario"] == "average":
            return list(row.get("over", ("random", "semi-routine", "routine")))
    return []


def _title(results: Mapping[str, Any], scenario: str) -> str:
    if scenario == "average":
        return average_label(_average_over(results))
    return SCENARIO_TITLES[scenario]


def shows_paper_rows(results: Mapping[str, Any], paper_rows: bool | None = None) -> bool:
    """The paper's rows are comparable only on the paper's scans: shown when every graph is
    one (``paper_rows`` True or False forces)."""
    if paper_rows is not None:
        return paper_rows
    graphs = results.get("graphs", [])
    return bool(graphs) and all(graph.get("paper_scan") for graph in graphs)


def markdown_table(results: Mapping[str, Any], compare_paper: bool = False) -> str:
    """The table in the paper's layout; with ``compare_paper`` the paper's row follows ours."""
    cells = _cells(results)
    columns = _columns(results)
    agents = list(results["params"]["agents"])
    header = ["Policy", "Metric (%)"]
    for scenario in columns:
        title = _title(results, scenario)
        header += [f"{title} Static", f"{title} DOM", f"{title} RCS"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    paper = paper_table() if compare_paper else {}
    for agent in agents:
        for metric in ("SR", "TA"):
            row = [agent, metric]
            for scenario in columns:
                cell = cells.get((agent, metric, scenario), {})
                row += [
                    _fmt(cell.get("static")),
                    _fmt(cell.get("dom")),
                    _fmt(cell.get("rcs"), True),
                ]
            lines.append("| " + " | ".join(row) + " |")
            policy = PAPER_POLICY_OF.get(agent)
            if compare_paper and policy is not None:
                printed = [f"paper {policy}", metric]
                for scenario in columns:
                    static, dom, rcs = paper[(policy, metric, scenario)]
                    printed += [str(static), str(dom), f"{rcs:+}"]
                lines.append("| " + " | ".join(printed) + " |")
    return "\n".join(lines) + "\n"


def caption(results: Mapping[str, Any]) -> str:
    """One line under the table: what was run, by which rules, with what training."""
    params = results["params"]
    graphs = results["graphs"]
    names = ", ".join(str(graph.get("name", "?")) for graph in graphs[:4])
    names += ", ..." if len(graphs) > 4 else ""
    starts = "/".join(sorted({str(len(g["starts"])) for g in graphs})) or str(params["starts"])
    steps = "/".join(sorted({str(g["steps"]) for g in graphs}))
    parts = [
        f"{len(graphs)} graph(s) ({names})",
        f"{starts} starts x {params['episodes']} episodes x T={steps} per scenario",
        f"seed {params['seed']}",
        f"protocol {params.get('protocol', 'free')}",
        "no staying" if params.get("no_stay") else "staying allowed",
        f"static placements {params.get('static_seed', 'per-episode')}",
    ]
    if params.get("train_steps"):
        tested = params.get("train_episodes")
        on = f"{tested} other episodes" if tested else "the tested episodes"
        envs = f" ({params['n_envs']} envs each)" if params.get("n_envs", 1) != 1 else ""
        parts.append(f"learned agents: {params['train_steps']:,} MaskablePPO steps{envs} on {on}")
    parts.append(f"TA read as {params.get('ta', 'time')}")
    if "perception" in params:
        parts.append(PERCEPTION_CAPTIONS[params["perception"]])
    return "; ".join(parts) + "."


def definitions_lines(results: Mapping[str, Any]) -> list[str]:
    """SR, TA (the reading shown) and RCS, one line each; a saturated run says so."""
    lines = [SR_LINE, TA_LINES[results["params"].get("ta", "time")], RCS_LINE]
    perceived = results.get("perception")
    if perceived:
        lines.append(
            f"Perception by the detector: {perceived['rule']}. SR's optimum is "
            f"{perceived['optimum']}."
        )
    if any(graph.get("saturated") for graph in results.get("graphs", [])):
        lines.append(
            "Saturated (see the warnings): on these graphs SR, TA and RCS cannot tell the agents "
            "apart; use a larger graph, more objects or a shorter T."
        )
    return lines


PERCEPTION_CAPTIONS: dict[str, str] = {
    "detector": "perception: the capture's detector on the composite views",
    "both": "perception: perfect in this table, the detector's side by side below it",
}
DETECTION_HEADER: tuple[str, ...] = (
    "object",
    "composites detected",
    "rate (%)",
    "nodes where detected",
    "nodes without a composite",
)
SIDE_BY_SIDE_HEADER: tuple[str, ...] = (
    "agent",
    "scenario",
    "SR perfect",
    "SR detector",
    "SR detector of true |O*|",
    "TA perfect",
    "TA detector",
    "found perfect",
    "found detector",
    "|O*| perfect",
    "|O*| detector",
)


SIDE_BY_SIDE_LINE = (
    "SR and TA (%) by perception. SR detector is against the optimum seen through the detector "
    "(the table's SR); SR detector of true |O*| divides what was found through it by the "
    "optimum of the world as it is (end to end); found and |O*| are means per episode."
)


def detection_rows(results: Mapping[str, Any]) -> list[list[str]]:
    """Per object (per graph when several): its composites the detector found, and where."""
    entry = results.get("perception") or {}
    graphs = results.get("graphs", [])
    rows = []
    for row in entry.get("objects", []):
        name = row["object"]
        if len(graphs) > 1:
            name = f"{graphs[row['graph']]['name']}: {name}"
        rate = "-" if row["rate"] is None else f"{100 * row['rate']:.1f}"
        rows.append(
            [
                name,
                f"{row['detected']}/{row['composites']}",
                rate,
                f"{row['nodes_detected']}/{row['nodes']}",
                ", ".join(row["without_composite"]) or "-",
            ]
        )
    return rows


def side_by_side_rows(results: Mapping[str, Any]) -> list[list[str]]:
    """Per agent and scenario: SR, TA, found and |O*| with perfect perception and the
    detector's (a ``both`` run; empty otherwise)."""
    rows = []
    for row in (results.get("perception") or {}).get("side_by_side", []):
        values = [row["sr_perfect"], row["sr_detector"], row["sr_detector_true_optimum"]]
        values += [row[f"ta_{seen_as}"] for seen_as in ("perfect", "detector")]
        cells = [row["agent"], row["scenario"], *(_fmt(value) for value in values)]
        for name in ("found", "optimum"):
            for seen_as in ("perfect", "detector"):
                value = row[f"{name}_{seen_as}"]
                cells.append("-" if value is None else f"{value:.2f}")
        rows.append(cells)
    return rows


def _perception_markdown(results: Mapping[str, Any]) -> list[str]:
    """The report's Perception section: detection per object, and both runs side by side."""
    if not results.get("perception"):
        return []
    lines = ["", "## Perception", "", _markdown_rows(DETECTION_HEADER, detection_rows(results))]
    both = side_by_side_rows(results)
    if both:
        lines += [SIDE_BY_SIDE_LINE, "", _markdown_rows(SIDE_BY_SIDE_HEADER, both)]
    return lines


def _markdown_rows(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def csv_table(results: Mapping[str, Any]) -> str:
    """The table as CSV, one row per (agent, metric, scenario), with the paper's cell if any."""
    paper = paper_table()
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(
        [
            "agent",
            "metric",
            "scenario",
            "static",
            "dom",
            "rcs",
            "paper_policy",
            "paper_static",
            "paper_dom",
            "paper_rcs",
        ]
    )
    comparable = shows_paper_rows(results)
    for row in results["table"]:
        policy = PAPER_POLICY_OF.get(row["agent"], "") if comparable else ""
        printed = paper.get((policy, row["metric"], row["scenario"])) if policy else None
        writer.writerow(
            [
                row["agent"],
                row["metric"],
                row["scenario"],
                *(
                    "" if row[key] is None else f"{row[key]:.3f}"
                    for key in ("static", "dom", "rcs")
                ),
                policy,
                *((str(x) for x in printed) if printed else ("", "", "")),
            ]
        )
    return buffer.getvalue()


def _markdown_report(results: Mapping[str, Any], paper_rows: bool | None = None) -> str:
    compare = shows_paper_rows(results, paper_rows)
    lines = ["# Navigation results", "", caption(results), ""]
    lines += [markdown_table(results, compare_paper=compare)]
    lines += [f"- {line}" for line in definitions_lines(results)]
    if compare:
        lines.append(
            "- Rows 'paper ...' are the paper's Table of navigation results (its ten "
            "Matterport3D scans)."
        )
    lines += _perception_markdown(results)
    warnings = results.get("warnings", [])
    if warnings:
        lines += ["", "## Warnings", "", *(f"- {warning}" for warning in warnings)]
    lines += [
        "",
        "## The paper's inferences on these numbers",
        "",
        inferences_markdown(paper_inferences(results)),
    ]
    return "\n".join(lines)


def write_report(
    results: Mapping[str, Any],
    directory: Path,
    stem: str = "results",
    paper_rows: bool | None = None,
) -> dict[str, Path]:
    """Write ``<stem>.table.md``, ``<stem>.table.csv``, ``<stem>.rcs.png`` and ``<stem>.csr.png``
    (atomically); ``paper_rows`` forces the paper's rows on or off (default: on the paper's
    scans only)."""
    written: dict[str, Path] = {}
    for suffix, text in (
        ("table.md", _markdown_report(results, paper_rows)),
        ("table.csv", csv_table(results)),
    ):
        path = directory / f"{stem}.{suffix}"
        with documents.atomic_writer(path) as handle:
            handle.write(text)
        written[suffix] = path
    from real2sim.show.save import save_figure

    # The figures lay themselves out (constrained layout): no tight bounding box.
    written["rcs.png"] = save_figure(
        rcs_figure(results), directory / f"{stem}.rcs.png", dpi=120, tight=False
    )
    written["csr.png"] = save_figure(
        csr_figure(results), directory / f"{stem}.csr.png", dpi=110, tight=False
    )
    return written


# ---------------------------------------------------------------------- the paper's inferences


def _rcs(cells: Mapping[tuple[str, str, str], Mapping[str, Any]], *key: str) -> float | None:
    value = cells.get((key[0], key[1], key[2]), {}).get("rcs")
    return None if value is None else float(value)


def paper_inferences(results: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The paper's four inferences ("Navigation Inference"), each checked on ``results``.

    Each entry: ``claim``, ``holds`` (True, False, or None when it cannot be tested here) and
    ``evidence`` (the numbers it was decided on).
    """
    cells = _cells(results)
    agents = list(results["params"]["agents"])
    dynamic = [s for s in _columns(results) if s != "average"]
    inferences: list[dict[str, Any]] = []

    def spread(agent: str) -> float | None:
        values = [_rcs(cells, agent, metric, "average") for metric in ("SR", "TA")]
        known = [abs(v) for v in values if v is not None]
        return sum(known) / len(known) if known else None

    pairs = [
        (tap, base)
        for tap, base in (
            ("tap-ppo", "ppo"),
            ("tap", "oracle"),
            ("tap-llm", "llm"),
            ("tap-lgx-embed", "lgx-embed"),
        )
        if tap in agents and base in agents
    ]
    verdicts = []
    evidence = []
    for tap, base in pairs:
        a, b = spread(tap), spread(base)
        if a is not None and b is not None:
            verdicts.append(a < b)
            evidence.append(
                f"{tap} {a:.1f} vs {base} {b:.1f} ({'closer to 0' if a < b else 'not closer'})"
            )
    inferences.append(
        {
            "claim": "1) TAP improves generalisability: TAP agents' RCS is closer to 0",
            "holds": all(verdicts) if verdicts else None,
            "evidence": (
                "mean |RCS| of SR and TA, average column: " + "; ".join(evidence)
                if evidence
                else "needs a TAP agent with its base: tap-ppo with ppo, tap with oracle, tap-llm "
                "with llm or tap-lgx-embed with lgx-embed"
            ),
        }
    )

    # The paper's zero-shot agents are its LLM agents (llm, tap-llm here, given an endpoint);
    # the offline stand-ins and the other untrained agents count too. The paper's evidence is
    # the signature SR RCS > 0 with TA RCS < 0 (more objects in DOMs, less overlap with Pi*),
    # seen for LLM in one scenario.
    zero_shot = [a for a in agents if a in ZERO_SHOT_AGENTS]
    if any(a in ("llm", "tap-llm") for a in zero_shot):
        llm_note = ""
    elif any(a in ("lgx-embed", "tap-lgx-embed") for a in zero_shot):
        llm_note = " (lgx-embed stands in for the paper's LLM agents offline)"
    else:
        llm_note = " (the paper's LLM agents are not in this run)"
    signatures: dict[str, list[str]] = {}
    for agent in zero_shot:
        for scenario in dynamic:
            sr, ta = _rcs(cells, agent, "SR", scenario), _rcs(cells, agent, "TA", scenario)
            if sr is not None and ta is not None and sr > 0 > ta:
                signatures.setdefault(agent, []).append(f"{scenario} (SR {sr:+.1f}, TA {ta:+.1f})")
    shown = [f"{agent}: {', '.join(found)}" for agent, found in signatures.items()]
    inferences.append(
        {
            "claim": "2) Zero-shot methods camp: more objects in DOMs than static (SR RCS > 0) "
            "but less overlap with Pi* (TA RCS < 0)",
            "holds": (len(signatures) > len(zero_shot) / 2) if zero_shot and dynamic else None,
            "evidence": (
                f"zero-shot agents here: {', '.join(zero_shot) or 'none'}{llm_note}; the "
                "signature appears for " + ("; ".join(shown) if shown else "none of them")
            ),
        }
    )

    if "oracle" in agents:
        values = {s: _rcs(cells, "oracle", "SR", s) for s in dynamic}
        known = {s: v for s, v in values.items() if v is not None}
        inferences.append(
            {
                "claim": "3) Greedy Oracle struggles on DOMs: its SR drops from static (RCS < 0)",
                "holds": all(v < 0 for v in known.values()) if known else None,
                "evidence": ", ".join(f"{s} {v:+.1f}" for s, v in known.items()),
            }
        )
    else:
        inferences.append(
            {"claim": "3) Greedy Oracle struggles on DOMs", "holds": None, "evidence": "no oracle"}
        )

    per_agent = []
    verdicts = []
    if {"routine", "semi-routine", "random"} <= set(dynamic):
        for agent in agents:
            if agent == "random":
                continue
            dom_sr = {s: cells.get((agent, "SR", s), {}).get("dom") for s in dynamic}
            if any(v is None for v in dom_sr.values()):
                continue
            means = {s: float(v) for s, v in dom_sr.items() if v is not None}
            lowest = means["routine"] <= min(means["semi-routine"], means["random"])
            verdicts.append(lowest)
            per_agent.append(
                f"{agent}: routine {means['routine']:.1f}, semi {means['semi-routine']:.1f}, "
                f"random {means['random']:.1f}" + (" (routine lowest)" if lowest else "")
            )
    inferences.append(
        {
            "claim": "4) Lower entropy is harder: SR on routine DOMs is the lowest (non-random "
            "agents)",
            "holds": (sum(verdicts) > len(verdicts) / 2) if verdicts else None,
            "evidence": "; ".join(per_agent) or "needs all three dynamic scenarios",
        }
    )
    return inferences


def inferences_markdown(inferences: Sequence[Mapping[str, Any]]) -> str:
    lines = []
    for item in inferences:
        verdict = {True: "holds", False: "does not hold", None: "not tested"}[item["holds"]]
        lines.append(f"- **{item['claim']}**: {verdict}. {item['evidence']}")
    return "\n".join(lines) + "\n"
