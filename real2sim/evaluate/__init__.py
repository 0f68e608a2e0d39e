"""The paper's benchmark on DOMs: multi-object finding, its exact optimum, SR/TA/RCS, agents.

Modules, one concern each:

    task.py           the task's rules, a DOM indexed for search (DomView), episodes, trajectories
    optimum.py        the exact optimum |O*| and exact TA by timestep (ta_time)
    set_alignment.py  exact TA by node sets (ta_set), a branch and bound over optimal trajectories
    set_alignment_ilp.py  the same as an integer program (HiGHS), which takes turns with it
    bounded.py        SR denominators the paper could have run instead (random walks, horizons)
    metrics.py        SR, TA, RCS, CSR, TTF
    agents.py         the agent interface, run_episode, Random, Oracle and the tap heuristic
    user_agents.py    a user's own agent: loaded, and each call guarded (errors, exit, time-out)
    rewards.py        the learned agents: rewards and observations as the paper gives them
    env.py            the gymnasium environment, MaskablePPO training, the policy agent
    policies.py       stored policies: tensors + a real2sim/policy document, never a pickle
    groups.py         the DOMs per graph: grouped, checked, missing scenarios derived
    rules.py          the protocol's rules: the paper's (no staying, one object set, ...) or free
    limits.py         the counts evaluate accepts, checked before any work
    training.py       each DOM's agents, learned ones trained on their training episodes
    scoring.py        every agent on every (start, episode) of a DOM: the records
    protocol.py       evaluate(): the paper's protocol and its results document
    aggregate.py      the table, the per-graph summary, saturation, pooling separate results
    sources.py        which DOMs real2sim evaluate scores, and their workspace
    stage.py          real2sim evaluate as a stage: the runner, the index, where files go
    report.py         the paper-layout table (markdown, CSV) and the four inferences
    figures.py        SR/TA beside RCS, and CSR/TTF per episode
    paper.py          the paper's published table and its ten scans

Heavy libraries (numpy, scipy, torch, gymnasium, stable-baselines3, matplotlib) are imported only
inside the functions that need them.
"""

from __future__ import annotations

from real2sim.evaluate.agents import (
    AGENT_FACTORIES,
    BUILTIN_AGENTS,
    Agent,
    AgentError,
    EpisodeRun,
    Observation,
    OracleAgent,
    RandomAgent,
    TransitAwareAgent,
    make_agent,
    run_episode,
)
from real2sim.evaluate.metrics import (
    cumulative_success_rate,
    relative_change,
    success_rate,
    time_to_find,
    trajectory_alignment,
)
from real2sim.evaluate.optimum import Alignment, EpisodeSearch, Optimum, brute_force, solve
from real2sim.evaluate.protocol import (
    EvaluationConfig,
    counterpart,
    evaluate,
    for_storage,
    group_doms,
    merge_results,
    prepare,
    run,
    static_counterpart,
)
from real2sim.evaluate.report import (
    csv_table,
    markdown_table,
    paper_inferences,
    rcs_figure,
    write_report,
)
from real2sim.evaluate.rewards import LEARNED, LearnedAgent, RewardConfig
from real2sim.evaluate.set_alignment import SetAlignment, set_alignment
from real2sim.evaluate.task import DomView, Episode, check_trajectory
from real2sim.evaluate.user_agents import DEFAULT_AGENT_TIMEOUT, GuardedAgent, load_user_agent

__all__ = [
    "AGENT_FACTORIES",
    "BUILTIN_AGENTS",
    "DEFAULT_AGENT_TIMEOUT",
    "LEARNED",
    "Agent",
    "AgentError",
    "Alignment",
    "DomView",
    "Episode",
    "EpisodeRun",
    "EpisodeSearch",
    "EvaluationConfig",
    "GuardedAgent",
    "LearnedAgent",
    "Observation",
    "Optimum",
    "OracleAgent",
    "RandomAgent",
    "RewardConfig",
    "SetAlignment",
    "TransitAwareAgent",
    "brute_force",
    "check_trajectory",
    "counterpart",
    "csv_table",
    "cumulative_success_rate",
    "evaluate",
    "for_storage",
    "group_doms",
    "load_user_agent",
    "make_agent",
    "markdown_table",
    "merge_results",
    "paper_inferences",
    "prepare",
    "rcs_figure",
    "relative_change",
    "run",
    "run_episode",
    "set_alignment",
    "solve",
    "static_counterpart",
    "success_rate",
    "time_to_find",
    "trajectory_alignment",
    "write_report",
]
