"""The ``evaluate`` command: agents on DOMs, scored against the exact optimum."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated

import typer

from real2sim.cli.app import command
from real2sim.cli.options import JsonOption, WorkspaceOption, comma_list
from real2sim.cli.output import (
    evaluation_summary,
    navigation_table,
    print_evaluation_json,
    print_warnings,
    shown_path,
)
from real2sim.console import detail, info, warn

_OUTPUT_HELP = (
    "Results file; the table (.table.md, .table.csv) and the figures (.rcs.png, .csr.png) go "
    "beside it \\[default: the workspace's results/, else ./<graph>.results.json]."
)
# The number real2sim.evaluate.user_agents.DEFAULT_AGENT_TIMEOUT holds (a test keeps them equal):
# written here so that `real2sim --help` need not import the evaluation package.
_AGENT_TIMEOUT_HELP = (
    "Seconds one call of your own agent (module:Class, file.py:Class; loading included) may take "
    "before the run stops with an error naming it; 0: no limit \\[default: 60]."
)


@command("Pipeline")
def evaluate(
    doms: Annotated[
        list[str] | None,
        typer.Argument(
            help="DOM files or folders of *.dom.json, one per scenario and graph (several graphs "
            "are pooled) \\[default: the workspace's newest DOMs].",
            show_default=False,
        ),
    ] = None,
    agents: Annotated[
        str,
        typer.Option(
            "--agents",
            "-a",
            help="Comma-separated: random, oracle (greedy, knows every position), tap "
            "(transit-aware heuristic), ppo (MaskablePPO, the paper's RL: distance + finding "
            "rewards, sees its node and t), tap-ppo (TAP-RL: interception + finding rewards, "
            "also sees the objects), ppo-dist (the former ppo: distance reward alone); your own "
            "as module:Class or file.py:Class.",
        ),
    ] = "random,oracle,tap,ppo,tap-ppo",
    starts: Annotated[int, typer.Option("--starts", "-r", help="|r|: start nodes per graph.")] = 10,
    episodes: Annotated[
        int, typer.Option("--episodes", "-E", help="E: episodes per start (the DOMs' first E).")
    ] = 20,
    scenarios: Annotated[
        str | None,
        typer.Option(
            "--scenarios",
            help="Dynamic scenarios to run, e.g. random,semi-routine,routine; those not given "
            "as DOMs are made with domify from a given one \\[default: the DOMs' scenarios]. "
            "The static baseline always runs.",
            show_default=False,
        ),
    ] = None,
    protocol: Annotated[
        str,
        typer.Option(
            "--protocol",
            help="paper: no staying, one object set in every scenario, fixed static placements, "
            "learned agents trained on other episodes; free: the DOMs as given; auto: paper for "
            "Matterport3D scans, free otherwise.",
        ),
    ] = "auto",
    no_stay: Annotated[
        bool | None,
        typer.Option(
            "--no-stay/--stay",
            help="Forbid or allow staying at a node \\[default: as the protocol says: paper "
            "forbids it].",
            show_default=False,
        ),
    ] = None,
    static_seed: Annotated[
        str | None,
        typer.Option(
            "--static-seed",
            help="Static placements: fixed (episode 1's for every episode) or per-episode (seed "
            "S+e) \\[default: paper fixed, free per-episode].",
            show_default=False,
        ),
    ] = None,
    train_episodes: Annotated[
        int | None,
        typer.Option(
            "--train-episodes",
            help="Episodes learned agents train on, made with seeds after the tested ones (0: "
            "train on the tested episodes) \\[default: paper E, free 0].",
            show_default=False,
        ),
    ] = None,
    ta: Annotated[
        str,
        typer.Option(
            "--ta",
            help="The TA the table shows: time (share of timesteps where an optimal trajectory "
            "is where the agent is) or set (share of an optimal trajectory's nodes the agent "
            "visited); the results hold both.",
        ),
    ] = "time",
    paper_rows: Annotated[
        bool | None,
        typer.Option(
            "--paper-rows/--no-paper-rows",
            help="Print the paper's rows under ours \\[default: only on the paper's ten scans].",
            show_default=False,
        ),
    ] = None,
    train_steps: Annotated[
        int, typer.Option("--train-steps", help="MaskablePPO steps per learned agent and DOM.")
    ] = 50_000,
    seed: Annotated[
        int, typer.Option("--seed", help="Seed of the start nodes, the random agents and training.")
    ] = 0,
    sample_policies: Annotated[
        bool,
        typer.Option(
            "--sample-policies",
            help="Learned agents draw each move from the policy (seeded) instead of taking the "
            "most probable one.",
        ),
    ] = False,
    policies: Annotated[
        Path | None,
        typer.Option(
            "--policies",
            help="Where trained policies are kept and reused \\[default: the workspace's "
            "policies/, else policies/ beside the results].",
            show_default=False,
        ),
    ] = None,
    trajectories: Annotated[
        bool,
        typer.Option("--trajectories", help="Store every trajectory and an aligned optimal one."),
    ] = False,
    threads: Annotated[int, typer.Option("--threads", help="torch threads for the policies.")] = 1,
    agent_timeout: Annotated[
        float | None,
        typer.Option(
            "--agent-timeout", metavar="SECONDS", help=_AGENT_TIMEOUT_HELP, show_default=False
        ),
    ] = None,
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help=_OUTPUT_HELP, show_default=False)
    ] = None,
    workspace: WorkspaceOption = None,
    as_json: JsonOption = False,
) -> None:
    """Run agents on DOMs and score them against the exact optimum: SR, TA and RCS in the layout
    of the paper's Table of navigation results (static baseline + each transit scenario)."""
    from real2sim.console import ImageProgress
    from real2sim.evaluate import stage as evaluation
    from real2sim.evaluate.agents import Agent
    from real2sim.evaluate.protocol import EvaluationConfig
    from real2sim.evaluate.user_agents import DEFAULT_AGENT_TIMEOUT, check_timeout, load_user_agent

    timeout = check_timeout(DEFAULT_AGENT_TIMEOUT if agent_timeout is None else agent_timeout)
    chosen: list[str | Agent] = [
        load_user_agent(spec, seed, timeout) if ":" in spec else spec.lower()
        for spec in comma_list(agents) or ()
    ]
    config = EvaluationConfig(
        agents=tuple(chosen),
        starts=starts,
        episodes=episodes,
        seed=seed,
        scenarios=comma_list(scenarios),
        protocol=protocol.strip().lower(),
        no_stay=no_stay,
        static_seed=static_seed.strip().lower() if static_seed else None,
        train_episodes=train_episodes,
        ta=ta.strip().lower(),
        train_steps=train_steps,
        policy_dir=policies,
        keep_trajectories=trajectories,
        threads=threads,
        sample_policies=sample_policies,
        agent_timeout=timeout,
    )
    sources = evaluation.load(doms or [], workspace)
    # Evaluate writes policies/ and results/ and the index: one writer per workspace.
    lock = (
        sources.workspace.locked(on_wait=warn)
        if sources.workspace is not None
        else contextlib.nullcontext()
    )
    with lock, ImageProgress("agent episodes") as bar:
        outcome = evaluation.run(
            config,
            sources,
            output,
            progress=bar,
            log=detail,
            training_progress=bar.stage,
            paper_rows=paper_rows,
        )
    print_warnings([*outcome.warnings, *outcome.results["warnings"]])
    navigation_table(outcome.results, paper_rows)
    if outcome.status == "unchanged":
        from rich.markup import escape

        shown = escape(shown_path(outcome.written["results"]))
        info(
            f"[cyan]unchanged[/] {shown} is up to date (the same DOMs, agents and parameters): "
            "nothing was run again."
        )
    else:
        evaluation_summary(outcome)
    if as_json:
        print_evaluation_json(sources.workspace.root if sources.workspace else None, outcome)
