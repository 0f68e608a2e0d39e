"""The evaluation's figures: SR and TA (Static and each scenario) beside their RCS, and the
cumulative success rate and time to find per episode."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from real2sim.evaluate.aggregate import average_label

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

SCENARIO_TITLES: dict[str, str] = {
    "static": "Static",
    "random": "Random",
    "semi-routine": "Semi-Routine",
    "routine": "Fully-Routine",
    "average": "Average",
}
COLOURS: dict[str, str] = {
    "static": "#999999",
    "random": "#d95f02",
    "semi-routine": "#7570b3",
    "routine": "#1b9e77",
    "average": "#444444",
}


def _cells(results: Mapping[str, Any]) -> dict[tuple[str, str, str], Mapping[str, Any]]:
    return {(row["agent"], row["metric"], row["scenario"]): row for row in results["table"]}


def _dynamic(results: Mapping[str, Any]) -> list[str]:
    present = {row["scenario"] for row in results["table"]}
    return [s for s in ("random", "semi-routine", "routine") if s in present]


def _average_over(results: Mapping[str, Any], dynamic: list[str]) -> list[str]:
    """The scenarios the table's Average column averages."""
    for row in results["table"]:
        if row["scenario"] == "average":
            return list(row.get("over", dynamic))
    return dynamic


def _bars(
    ax: Axes, agents: Sequence[str], series: Sequence[tuple[str, list[float | None]]], fmt: str
) -> None:
    """Grouped bars, one group per agent; every bar labelled with its value, so a bar of
    height 0 is seen (a tick at 0 and its label) rather than missing."""
    width = 0.8 / max(1, len(series))
    for j, (scenario, values) in enumerate(series):
        xs = [i + (j - (len(series) - 1) / 2) * width for i in range(len(agents))]
        heights = [0.0 if v is None else v for v in values]
        title = SCENARIO_TITLES.get(scenario, scenario)
        bars = ax.bar(xs, heights, width, label=title, color=COLOURS.get(scenario, "#666666"))
        labels = ["n/a" if v is None else format(v, fmt) for v in values]
        ax.bar_label(bars, labels=labels, fontsize=6, padding=1, rotation=90)
        zeros = [x for x, v in zip(xs, values, strict=True) if v is not None and v == 0]
        ax.plot(zeros, [0.0] * len(zeros), "_", color="black", markersize=8)
    ax.axhline(0.0, color="black", linewidth=0.8)
    ax.grid(axis="y", alpha=0.3)


def rcs_figure(results: Mapping[str, Any]) -> Figure:
    """Per agent: SR and TA, Static and each scenario (left), and their RCS (right)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cells = _cells(results)
    dynamic = _dynamic(results)
    rcs_columns = dynamic + (["average"] if len(dynamic) > 1 else [])
    agents = list(results["params"]["agents"])
    figure = Figure(figsize=(max(9.0, 2.2 * len(agents) + 3), 7.0), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(2, 2, sharex=True)
    for row, metric in enumerate(("SR", "TA")):
        first = dynamic[0] if dynamic else "average"
        static = [cells.get((a, metric, first), {}).get("static") for a in agents]
        absolute = [("static", static)] + [
            (s, [cells.get((a, metric, s), {}).get("dom") for a in agents]) for s in dynamic
        ]
        _bars(axes[row][0], agents, absolute, ".0f")
        axes[row][0].set_ylim(0, 115)
        axes[row][0].set_ylabel(f"{metric} (%)")
        rcs = [(s, [cells.get((a, metric, s), {}).get("rcs") for a in agents]) for s in rcs_columns]
        _bars(axes[row][1], agents, rcs, "+.0f")
        axes[row][1].set_ylabel(f"RCS of {metric} (%)")
    for ax in axes[1]:
        ax.set_xticks(range(len(agents)), agents)
    over = _average_over(results, dynamic)
    handles, labels = axes[0][0].get_legend_handles_labels()
    extra, extra_labels = axes[0][1].get_legend_handles_labels()
    for handle, label in zip(extra, extra_labels, strict=True):
        if label not in labels:
            handles.append(handle)
            labels.append(average_label(over) if label == "Average" else label)
    figure.legend(handles, labels, ncols=len(labels), fontsize="small", loc="outside lower center")
    axes[0][0].set_title("SR and TA, Static and in DOMs")
    axes[0][1].set_title("RCS = (DOM - Static) / max(DOM, Static): 0 is best")
    figure.suptitle(f"Navigation results: TA read as {results['params'].get('ta', 'time')}")
    return figure


def csr_figure(results: Mapping[str, Any]) -> Figure:
    """The paper's real-world figures on these runs: Cumulative Success Rate after each episode
    and the mean Time-To-Find per episode, one line per agent, one column per scenario (pooled
    over graphs and starts). Rising CSR and falling TTF mean an agent learns across episodes."""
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
