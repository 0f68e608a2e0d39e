"""Outputs of an evaluation: the paper-layout table (markdown, CSV), the RCS figure, and the
paper's four inferences checked on our numbers."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import documents
from real2sim.evaluate.paper import PAPER_POLICY_OF, PAPER_SCENARIOS, paper_table

if TYPE_CHECKING:
    from matplotlib.figure import Figure

SCENARIO_TITLES: dict[str, str] = {
    "static": "Static",
    "random": "Random",
    "semi-routine": "Semi-Routine",
    "routine": "Fully-Routine",
    "average": "Average",
}


def _fmt(value: float | None, signed: bool = False) -> str:
    if value is None:
        return "-"
    return f"{value:+.1f}" if signed else f"{value:.1f}"


def _cells(results: Mapping[str, Any]) -> dict[tuple[str, str, str], Mapping[str, Any]]:
    return {(row["agent"], row["metric"], row["scenario"]): row for row in results["table"]}


def _columns(results: Mapping[str, Any]) -> list[str]:
    present = {row["scenario"] for row in results["table"]}
    return [s for s in PAPER_SCENARIOS if s in present]


def markdown_table(results: Mapping[str, Any], compare_paper: bool = False) -> str:
    """The table in the paper's layout; with ``compare_paper`` the paper's row follows ours."""
    cells = _cells(results)
    columns = _columns(results)
    agents = list(results["params"]["agents"])
    header = ["Policy", "Metric (%)"]
    for scenario in columns:
        title = SCENARIO_TITLES[scenario]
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
    for row in results["table"]:
        policy = PAPER_POLICY_OF.get(row["agent"], "")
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


def rcs_figure(results: Mapping[str, Any]) -> Figure:
    """The paper's RCS figure: per agent, the RCS of SR and of TA for each scenario."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cells = _cells(results)
    columns = _columns(results)
    if len(columns) == 2:  # one scenario: its average is the same bars again
        columns = columns[:1]
    agents = list(results["params"]["agents"])
    figure = Figure(figsize=(max(6.0, 1.3 * len(agents) + 2), 6.5), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(2, 1, sharex=True)
    width = 0.8 / max(1, len(columns))
    colours = ["#d95f02", "#7570b3", "#1b9e77", "#666666"]
    for ax, metric in zip(axes, ("SR", "TA"), strict=True):
        for j, scenario in enumerate(columns):
            values = [cells.get((agent, metric, scenario), {}).get("rcs") for agent in agents]
            xs = [i + (j - (len(columns) - 1) / 2) * width for i in range(len(agents))]
            heights = [0.0 if v is None else v for v in values]
            ax.bar(xs, heights, width, label=SCENARIO_TITLES[scenario], color=colours[j % 4])
        ax.axhline(0.0, color="black", linewidth=0.8)
        ax.set_ylabel(f"RCS of {metric} (%)")
        ax.grid(axis="y", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    figure.legend(handles, labels, ncols=len(columns), fontsize="small", loc="outside lower center")
    axes[1].set_xticks(range(len(agents)), agents)
    figure.suptitle("Relative change in success, static -> DOM (0 is best)")
    return figure


def csr_figure(results: Mapping[str, Any]) -> Figure:
    """The paper's real-world figures on these runs: Cumulative Success Rate after each episode
    and the mean Time-To-Find per episode, one line per agent, one column per scenario (pooled
    over graphs and starts). Rising CSR and falling TTF mean an agent learns across episodes."""
    from collections import defaultdict

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    agents = list(results["params"]["agents"])
    scenarios = list(results["params"]["scenarios"])
    pooled = {
        (row["agent"], row["scenario"]): row["csr"]
        for row in results["summary"]
        if row["graph"] == "all"
    }
    ttf: dict[tuple[str, str, int], list[int]] = defaultdict(list)
    for record in results["records"]:
        if record["ttf"] is not None:
            ttf[(record["agent"], record["scenario"], record["episode"])].append(record["ttf"])
    figure = Figure(figsize=(3.2 * len(scenarios) + 1.5, 5.6), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(2, len(scenarios), sharex=True, squeeze=False)
    for column, scenario in enumerate(scenarios):
        top, bottom = axes[0][column], axes[1][column]
        for agent in agents:
            csr = pooled.get((agent, scenario))
            if not csr:
                continue
            episodes = list(range(1, len(csr) + 1))
            (line,) = top.plot(episodes, csr, marker=".", label=agent)
            means = [
                sum(v) / len(v) if (v := ttf.get((agent, scenario, e))) else float("nan")
                for e in episodes
            ]
            bottom.plot(episodes, means, marker=".", color=line.get_color())
        top.set_title(SCENARIO_TITLES.get(scenario, scenario.capitalize()))
        top.set_ylim(0, 105)
        top.grid(alpha=0.3)
        bottom.set_ylim(bottom=0)
        bottom.grid(alpha=0.3)
        bottom.set_xlabel("episode")
    axes[0][0].set_ylabel("CSR (%)")
    axes[1][0].set_ylabel("TTF (moves to the first object)")
    axes[0][-1].legend(fontsize="small", loc="lower right")
    figure.suptitle("Cumulative success rate and time to find, per episode")
    return figure


def _markdown_report(results: Mapping[str, Any]) -> str:
    params = results["params"]
    graphs = results["graphs"]
    lines = [
        "# Navigation results",
        "",
        f"{len(graphs)} graph(s), agents {', '.join(params['agents'])}; {params['starts']} starts "
        f"x {params['episodes']} episodes x T={graphs[0]['steps'] if graphs else '?'} per "
        f"scenario; seed {params['seed']}"
        + (f"; PPO {params['train_steps']} steps" if params.get("train_steps") else "")
        + ("; no staying" if params.get("no_stay") else "")
        + ". SR and TA in %, RCS = (DOM - Static) / max(DOM, Static) x 100; rows 'paper ...' are"
        " the paper's Table of navigation results.",
        "",
        markdown_table(results, compare_paper=True),
        "## The paper's inferences on these numbers",
        "",
        inferences_markdown(paper_inferences(results)),
    ]
    return "\n".join(lines)


def write_report(
    results: Mapping[str, Any], directory: Path, stem: str = "results"
) -> dict[str, Path]:
    """Write ``<stem>.table.md``, ``<stem>.table.csv``, ``<stem>.rcs.png`` and ``<stem>.csr.png``
    (atomically)."""
    written: dict[str, Path] = {}
    for suffix, text in (
        ("table.md", _markdown_report(results)),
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
        for tap, base in (("tap-ppo", "ppo"), ("tap", "oracle"))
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
                else "needs tap-ppo with ppo, or tap with oracle"
            ),
        }
    )

    # The paper's zero-shot agents are LLMs (not reproduced here); ours are the agents that are
    # not trained: random, oracle, tap. The paper's evidence is the signature SR RCS > 0 with
    # TA RCS < 0 (more objects in DOMs, less overlap with Pi*), seen for LLM in one scenario.
    zero_shot = [a for a in agents if a in ("random", "oracle", "tap")]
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
                f"zero-shot agents here: {', '.join(zero_shot) or 'none'} (the paper's LLM agents "
                "are not reproduced); the signature appears for "
                + ("; ".join(shown) if shown else "none of them")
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
