"""What the commands print: summary tables and warnings on stderr, the one ``--json`` shape on
stdout (so stdout stays pipeable)."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim.console import console, info, verbosity, warn

if TYPE_CHECKING:
    from real2sim.evaluate.stage import EvaluationRun
    from real2sim.pipeline import StageReport
    from real2sim.workspace import Revision, Workspace


def print_json(
    *,
    workspace: Path | None,
    outputs: Iterable[Path | str],
    warnings: Iterable[str],
    **fields: Any,
) -> None:
    """Every command's ``--json``: ``{"workspace", "outputs", "warnings", ...its own keys}``.

    ``workspace`` is the workspace used (None for a command on files alone), ``outputs`` the
    files this run wrote and ``warnings`` the warnings it printed.
    """
    data = {
        "workspace": None if workspace is None else str(workspace),
        "outputs": [str(path) for path in outputs],
        "warnings": list(warnings),
        **fields,
    }
    sys.stdout.write(json.dumps(data, indent=2, ensure_ascii=False) + "\n")
    sys.stdout.flush()


def print_warnings(warnings: Iterable[str]) -> None:
    for message in warnings:
        warn(message)


def shown_path(path: Path) -> str:
    """A path as the user would type it from here: relative when it lies below the cwd."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


# --------------------------------------------------------------------------- stages


def stage_warnings(reports: Sequence[StageReport]) -> list[str]:
    return [message for report in reports for message in report.warnings]


def show_stages(reports: Sequence[StageReport], title: str) -> None:
    """The stages' warnings, then their table."""
    print_warnings(stage_warnings(reports))
    stage_table(reports, title)


def stage_table(reports: Sequence[StageReport], title: str) -> None:
    from rich.table import Table

    from real2sim.pipeline import STATUS_COLOURS

    if verbosity.level < 0:
        return
    table = Table(title=title)
    for column in ("stage", "status", "figures", "output / note"):
        table.add_column(column)
    for report in reports:
        figures = ", ".join(
            f"{key} {value}" for key, value in report.figures.items() if key != "warnings"
        )
        note = report.output or report.detail
        if report.output and report.detail:
            note = f"{report.output} ({report.detail})"
        colour = STATUS_COLOURS[report.status]
        table.add_row(report.stage, f"[{colour}]{report.status}[/]", figures, note)
    console.print(table)


def print_stages_json(workspace: Path, reports: Sequence[StageReport], **fields: Any) -> None:
    """``--json`` of a command that ran workspace stages: their reports under ``stages``."""
    print_json(
        workspace=workspace,
        outputs=[
            workspace / report.output
            for report in reports
            if report.status == "done" and report.output
        ],
        warnings=stage_warnings(reports),
        **fields,
        stages=[_stage_json(report) for report in reports],
    )


def _stage_json(report: StageReport) -> dict[str, Any]:
    return report.as_json()


# --------------------------------------------------------------------------- domify


def dom_table(document: Mapping[str, Any], written: Path) -> None:
    from rich.table import Table

    if verbosity.level < 0:
        return
    rooms_present = {node["room"] for node in document["graph"]["nodes"]}
    table = Table(title=f"DOM written to {written}")
    for column in ("object", "scenario", "places in this graph", "destinations"):
        table.add_column(column)
    for entry in document["objects"]:
        places = [room for room in entry["rooms"] if room in rooms_present] + entry["nodes"]
        if entry["scenario"] == "random":
            places = ["any node"]
        table.add_row(
            entry["name"], entry["scenario"], ", ".join(places), str(entry["destinations"])
        )
    console.print(table)


def print_dom_json(
    workspace: Path | None,
    status: str,
    written: Path,
    document: Mapping[str, Any],
    **params: int,
) -> None:
    """``domify --json``: the DOM written (or found unchanged) and its objects; ``params`` are
    steps, episodes and seed."""
    print_json(
        workspace=workspace,
        outputs=[written] if status == "done" else [],
        warnings=document.get("warnings", []),
        status=status,
        output=str(written),
        objects=[entry["name"] for entry in document["objects"]],
        skipped=list(document.get("skipped_objects", [])),
        **params,
    )


# --------------------------------------------------------------------------- evaluate


def navigation_table(results: Mapping[str, Any], paper_rows: bool | None = None) -> None:
    """The paper's Table of navigation results: SR and TA, Static vs DOM, and their RCS, with
    the definitions and the rules under it, and the paper's rows on the paper's scans."""
    from rich.markup import escape
    from rich.table import Table

    from real2sim.evaluate import report
    from real2sim.evaluate.paper import PAPER_POLICY_OF, paper_table

    if verbosity.level < 0:
        return
    cells = {(r["agent"], r["metric"], r["scenario"]): r for r in results["table"]}
    present = {key[2] for key in cells}
    columns = [s for s in ("random", "semi-routine", "routine") if s in present]
    if len(columns) > 1:  # with one scenario the average repeats it
        columns.append("average")
    params = results["params"]
    lines = [report.caption(results), *report.definitions_lines(results)]
    table = Table(title="Navigation results (%)", caption=escape("\n".join(lines)))
    table.add_column("agent", no_wrap=True)
    table.add_column("scenario", no_wrap=True)
    for metric in ("SR", "TA"):
        for part in ("Static", "DOM", "RCS"):
            table.add_column(f"{metric}\n{part}", justify="right", no_wrap=True)
    paper = paper_table() if report.shows_paper_rows(results, paper_rows) else {}
    over: list[str] = next(
        (list(r.get("over", [])) for r in results["table"] if r["scenario"] == "average"), []
    )
    for agent in params["agents"]:
        policy = PAPER_POLICY_OF.get(agent) if paper else None
        for scenario in columns:
            label = average_label(over) if scenario == "average" else scenario
            table.add_row(agent, label, *_navigation_cells(cells, agent, scenario))
            if policy is not None:
                printed = [
                    str(value) if i < 2 else f"{value:+}"
                    for metric in ("SR", "TA")
                    for i, value in enumerate(paper[(policy, metric, scenario)])
                ]
                table.add_row(f"[dim]paper {policy}[/]", "", *(f"[dim]{v}[/]" for v in printed))
        table.rows[-1].end_section = True
    console.print(table)


def perception_tables(results: Mapping[str, Any]) -> None:
    """After a run with a detector: what it found per object, and with ``both`` SR and TA by
    perception side by side."""
    from rich.markup import escape
    from rich.table import Table

    from real2sim.evaluate import report

    if verbosity.level < 0 or not results.get("perception"):
        return
    shown = (
        ("Detection by the capture's YOLO", report.DETECTION_HEADER, report.detection_rows, 1),
        ("SR and TA by perception", report.SIDE_BY_SIDE_HEADER, report.side_by_side_rows, 2),
    )
    for title, header, rows_of, labels in shown:
        rows = rows_of(results)
        if not rows:
            continue
        table = Table(title=title)
        for index, column in enumerate(header):
            table.add_column(column, justify="left" if index < labels else "right")
        for row in rows:
            table.add_row(*(escape(cell) for cell in row))
        console.print(table)
    if report.side_by_side_rows(results):
        info(escape(report.SIDE_BY_SIDE_LINE))


def average_label(over: Sequence[str]) -> str:
    from real2sim.evaluate.aggregate import average_label as label

    return label(over)


def _navigation_cells(
    cells: Mapping[tuple[str, str, str], Mapping[str, Any]], agent: str, scenario: str
) -> list[str]:
    row: list[str] = []
    for metric in ("SR", "TA"):
        cell = cells.get((agent, metric, scenario))
        if cell is None or cell["static"] is None or cell["dom"] is None:
            row += ["-", "-", "-"]
            continue
        colour = "green" if abs(cell["rcs"]) < 10 else "yellow"
        row += [f"{cell['static']:.1f}", f"{cell['dom']:.1f}", f"[{colour}]{cell['rcs']:+.1f}[/]"]
    return row


def evaluation_summary(outcome: EvaluationRun) -> None:
    """The lines under the table: policies trained or reused, the optimum's cost, files."""
    training = outcome.results["training"]
    if training:
        origins = [e.get("origin") or ("stored" if e["reused"] else "trained") for e in training]
        trained = [e for e, origin in zip(training, origins, strict=True) if origin == "trained"]
        stored = origins.count("stored")
        shared = len(training) - len(trained) - stored
        info(
            f"policies: {len(trained)} trained now ({sum(e['seconds'] for e in trained):.0f} s, "
            f"{sum(e['steps'] for e in trained):,} steps), {stored} loaded from earlier runs"
            + (f", {shared} shared by DOMs of the same content" if shared else "")
            + f", in {shown_path(outcome.policy_dir) if outcome.policy_dir else '-'}"
        )
    timing = outcome.results["timing"]
    info(
        f"optimum: {timing['optimum_solves']} exact solves, "
        f"{timing['optimum_ms_per_solve'] or 0:.1f} ms each; exact TA by timestep: "
        f"{timing['alignment_solves']} solves, {timing['alignment_ms_per_solve'] or 0:.1f} ms "
        f"each; by node set: {timing.get('set_alignment_solves', 0)} solves, "
        f"{timing.get('set_alignment_ms_per_solve') or 0:.1f} ms each"
    )
    work = timing.get("work") or {}
    if work.get("resumed_blocks"):
        info(
            f"resumed: {work['resumed_blocks']} of {work['blocks']} blocks kept from an earlier "
            "run that did not finish (their records are in the results)"
        )
    if work.get("note"):
        warn(work["note"])
    elif work.get("executor") not in (None, "serial"):
        info(f"work: {work['blocks']} blocks on {work['executor']} ({work['workers']} workers)")
    if "perception_seconds" in timing:
        info(f"perception: the detector's findings in {timing['perception_seconds']:.1f} s")
    info("wrote " + ", ".join(shown_path(path) for path in outcome.written.values()))


def print_evaluation_json(workspace: Path | None, outcome: EvaluationRun) -> None:
    results = outcome.results
    print_json(
        workspace=workspace,
        outputs=outcome.written.values(),
        warnings=results["warnings"],
        output=str(outcome.written["results"]),
        report={key: str(path) for key, path in outcome.written.items()},
        table=results["table"],
        training=results["training"],
        timing=results["timing"],
        **_perception_json(results),
    )


def _perception_json(results: Mapping[str, Any]) -> dict[str, Any]:
    """``perception`` in ``--json`` (a run with a detector), without the detector's records."""
    entry = results.get("perception")
    if not entry:
        return {}
    detector = entry.get("detector")
    if detector is not None:
        entry = {**entry, "detector": {"table": detector["table"]}}
    return {"perception": entry}


# --------------------------------------------------------------------------- documents


def mp3d_table(rows: Sequence[Mapping[str, Any]]) -> None:
    """One row per imported scan: nodes, edges, nodes with a room, regions, file."""
    from rich.table import Table

    if verbosity.level < 0:
        return
    table = Table(title="Imported Matterport3D scans")
    for column in ("scan", "nodes", "edges", "nodes with room", "regions", "file"):
        table.add_column(column, justify="left" if column in ("scan", "file") else "right")
    for row in rows:
        table.add_row(*(str(value) for value in row.values()))
    console.print(table)


def log_tables(
    workspace: Workspace,
    revisions: Sequence[Revision],
    doms: Sequence[Mapping[str, Any]],
    results: Sequence[Mapping[str, Any]],
) -> None:
    """``real2sim log``: the revisions (head marked), then the DOMs and evaluations, if any."""
    from rich.table import Table

    table = Table(title=f"revisions in {workspace.root}")
    for column in ("revision", "stage", "parent", "file"):
        table.add_column(column)
    current = workspace.head()
    head = current.id if current is not None else None
    for revision in revisions:
        marker = " (head)" if revision.id == head else ""
        table.add_row(revision.id + marker, revision.stage, revision.parent or "-", revision.file)
    console.print(table)
    if doms:
        dom_table = Table(title="DOMs")
        for column in ("file", "scenario", "from revision"):
            dom_table.add_column(column)
        for entry in doms:
            dom_table.add_row(entry["file"], entry["scenario"], entry["revision"])
        console.print(dom_table)
    if results:
        results_table = Table(title="evaluations (real2sim evaluate)")
        for column in ("file", "agents", "scenarios", "starts x episodes"):
            results_table.add_column(column)
        for entry in results:
            results_table.add_row(
                entry["file"],
                ", ".join(entry["agents"]),
                ", ".join(entry["scenarios"]),
                entry["size"],
            )
        console.print(results_table)


def rooms_table(rows: Sequence[Mapping[str, Any]]) -> None:
    """``real2sim rooms``: one row per node, its room and source, tagging's guess (low
    confidence marked) and the classes behind it (weak ones marked)."""
    from rich.markup import escape
    from rich.table import Table

    if verbosity.level < 0:
        return
    table = Table(title="Rooms (head revision)")
    for column in ("node", "room", "source", "guess", "confidence", "evidence"):
        table.add_column(column, justify="right" if column == "confidence" else "left")
    for row in rows:
        guess = row["guess"] or "-"
        if row["low_confidence"]:
            guess += " (low)"
        confidence = "-" if row["confidence"] is None else f"{row['confidence']:.2f}"
        evidence = ", ".join(
            f"{item['class']} x{item['views']}"
            + (
                f" @{item['mean_confidence']:.2f}"
                if item.get("mean_confidence") is not None
                else ""
            )
            + (" weak" if item["weak"] else "")
            for item in row["evidence"][:4]
        )
        table.add_row(
            escape(row["node"]),
            row["room"] or "(none)",
            row["source"] or "-",
            guess,
            confidence,
            escape(evidence) or "-",
        )
    console.print(table)
    info(
        "Decide a room with 'real2sim rooms set NODE ROOM', confirm the guesses with "
        "'real2sim rooms accept' (--low for low-confidence ones too)."
    )
