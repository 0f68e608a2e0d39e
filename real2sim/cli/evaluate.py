"""The ``evaluate`` command: agents on DOMs, scored against the exact optimum."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from real2sim.cli.app import command
from real2sim.cli.options import JsonOption, WorkspaceOption, comma_list
from real2sim.cli.output import (
    evaluation_summary,
    navigation_table,
    perception_tables,
    print_evaluation_json,
    print_warnings,
    shown_path,
)
from real2sim.console import detail, info, warn

if TYPE_CHECKING:
    from real2sim.evaluate.agents import Agent
    from real2sim.evaluate.protocol import EvaluationConfig
    from real2sim.evaluate.sources import EvaluationSources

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
    skip_ta_set: Annotated[
        bool,
        typer.Option(
            "--skip-ta-set",
            help="With --ta time, do not compute the node-set TA (records' ta_set is null): "
            "exact, it can take a minute per (start, episode) on the largest Matterport scans.",
        ),
    ] = False,
    perception: Annotated[
        str,
        typer.Option(
            "--perception",
            help="perfect: an agent finds every object at its node; detector: only those the "
            "capture's YOLO detects in the node's composite views (needs 'real2sim composite'; "
            "SR against the optimum seen the same way); both: both runs, side by side.",
        ),
    ] = "perfect",
    model: Annotated[
        str | None,
        typer.Option(
            "--model",
            "-m",
            help="The detector of --perception detector: the model the capture was tagged "
            "with (checked) \\[default: as tag: $REAL2SIM_MODEL, else the shipped YOLOv8n]; "
            "not needed when every composite was detected before (cached).",
            show_default=False,
        ),
    ] = None,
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
        typer.Option(
            "--trajectories",
            help="Store every trajectory and an aligned optimal one, and each LLM agent's "
            "transcript (prompt, answer, move) beside the results.",
        ),
    ] = False,
    llm_model: Annotated[
        str | None,
        typer.Option(
            "--llm-model",
            metavar="NAME",
            help="The model llm and tap-llm ask, as the endpoint names it (gpt-4o, llama3.2, "
            "...); the key is $OPENAI_API_KEY.",
            show_default=False,
        ),
    ] = None,
    llm_base_url: Annotated[
        str | None,
        typer.Option(
            "--llm-base-url",
            metavar="URL",
            help="An OpenAI-compatible endpoint, e.g. http://localhost:11434/v1 (Ollama) "
            "\\[default: $OPENAI_BASE_URL, else OpenAI's].",
            show_default=False,
        ),
    ] = None,
    llm_max_calls: Annotated[
        int | None,
        typer.Option(
            "--llm-max-calls",
            metavar="N",
            help="Refuse, before any episode, a run that may send more than N requests "
            "(cached answers are free) \\[default: no limit].",
            show_default=False,
        ),
    ] = None,
    llm_cache: Annotated[
        Path | None,
        typer.Option(
            "--llm-cache",
            metavar="DIR",
            help="Where every answer is cached, so a re-run sends nothing \\[default: the "
            "workspace's llm-cache/, else llm-cache/ beside the results].",
            show_default=False,
        ),
    ] = None,
    llm_timeout: Annotated[
        float, typer.Option("--llm-timeout", metavar="SECONDS", help="Seconds per request.")
    ] = 60.0,
    llm_concurrency: Annotated[
        int, typer.Option("--llm-concurrency", help="Requests in flight at once.")
    ] = 4,
    threads: Annotated[int, typer.Option("--threads", help="torch threads for the policies.")] = 1,
    envs: Annotated[
        int,
        typer.Option(
            "--envs",
            help="Environments each learned agent trains on at once: 1, 2, 4, 8, 16, 32 or 64 "
            "(1 is SB3's own loop over one env, as every recorded table; more are stepped "
            "together with numpy and updated leaner: 8 trains about 3x faster). A policy "
            "trained with another --envs is another policy.",
        ),
    ] = 1,
    workers: Annotated[
        int,
        typer.Option(
            "--workers",
            "-j",
            help="Processes the work (a policy to train, a DOM to score) runs on; with "
            "--executor ray, the CPUs of the local Ray instance. The results are the same "
            "whatever it is.",
        ),
    ] = 1,
    executor: Annotated[
        str,
        typer.Option(
            "--executor",
            help="local (this machine's --workers processes) or ray (Ray tasks: pip install "
            "'real2sim[ray]').",
        ),
    ] = "local",
    ray_address: Annotated[
        str | None,
        typer.Option(
            "--ray-address",
            metavar="ADDR",
            help="The Ray cluster to run on, as `ray start --head` printed it \\[default: a "
            "local Ray instance].",
            show_default=False,
        ),
    ] = None,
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
        ta_set=not skip_ta_set,
        train_steps=train_steps,
        policy_dir=policies,
        keep_trajectories=trajectories,
        threads=threads,
        n_envs=envs,
        workers=workers,
        executor=executor.strip().lower(),
        ray_address=ray_address,
        sample_policies=sample_policies,
        agent_timeout=timeout,
        perception=perception.strip().lower(),
        perception_model=model,
    )
    sources = evaluation.load(doms or [], workspace)
    endpoint = _Endpoint(
        llm_model, llm_base_url, llm_max_calls, llm_cache, llm_timeout, llm_concurrency
    )
    config, llm_agents = _with_llm_agents(config, sources, output, endpoint)
    # Evaluate writes policies/ and results/ and the index: one writer per workspace.
    lock = (
        sources.workspace.locked(on_wait=warn)
        if sources.workspace is not None
        else contextlib.nullcontext()
    )
    with lock:
        if llm_agents:
            from real2sim.evaluate import llm

            for line in llm.prepare(llm_agents, config, sources.groups):
                info(line)
        with ImageProgress("agent episodes") as bar:
            outcome = evaluation.run(
                config,
                sources,
                output,
                progress=bar,
                log=detail,
                training_progress=bar.stage,
                paper_rows=paper_rows,
            )
    if llm_agents:
        from real2sim.evaluate import llm

        for line in llm.finish(llm_agents):
            info(line)
    print_warnings([*outcome.warnings, *outcome.results["warnings"]])
    navigation_table(outcome.results, paper_rows)
    perception_tables(outcome.results)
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


@dataclass(frozen=True)
class _Endpoint:
    """The ``--llm-*`` options as given."""

    model: str | None
    base_url: str | None
    max_calls: int | None
    cache: Path | None
    timeout: float
    concurrency: int


def _with_llm_agents(
    config: EvaluationConfig, sources: EvaluationSources, output: Path | None, given: _Endpoint
) -> tuple[EvaluationConfig, list[Agent]]:
    """``config`` with ``llm`` and ``tap-llm`` built on the endpoint (sharing one client,
    cache and call budget), and those agents; the config unchanged when none is asked for."""
    from real2sim.evaluate import llm
    from real2sim.evaluate import stage as evaluation

    wanted = [a for a in config.agents if isinstance(a, str) and a in llm.ENDPOINT_AGENTS]
    if not wanted:
        return config, []
    # The transcripts go beside the results, so the results' path is needed before the run.
    target = output if output is not None else evaluation.default_output(sources, config)
    root = sources.workspace.root if sources.workspace is not None else None
    options = llm.LlmOptions(
        endpoint=llm.EndpointConfig(
            model=given.model or "",
            base_url=given.base_url,
            timeout=given.timeout,
            concurrency=given.concurrency,
            max_calls=given.max_calls,
        )
        if given.model is not None
        else None,
        cache_dir=given.cache or llm.default_cache_dir(root, target),
        results=target if config.keep_trajectories else None,
    )
    built = iter(llm.make_agents(wanted, options, config.seed))
    agents = tuple(next(built) if a in wanted else a for a in config.agents)
    return replace(config, agents=agents), [a for a in agents if not isinstance(a, str)]
