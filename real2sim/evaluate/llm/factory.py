"""Building the LGX agents, checking a run before any episode, and what to say after it.

``make_agent(name, options)`` builds ``llm``, ``tap-llm``, ``lgx-embed`` or ``tap-lgx-embed``.
The endpoint agents come wrapped in the evaluation's guard
(:class:`~real2sim.evaluate.user_agents.GuardedAgent`) with a time-out no shorter than the
client's own worst case, so the client's time-outs and retries decide, not the guard; agents
built together (:func:`make_agents`) share one client, cache and call budget.

``prepare(agents, config, groups)`` runs before any episode: it counts the requests the run
may make (one per decision: graphs x scenarios x starts x episodes x (T - 1), per endpoint
agent; the paper's protocol is 10 x 4 x 10 x 20 x 29 = 232,000 per agent), refuses a count
above ``max_calls`` (cached answers are not calls, but which are cached is only known by
running), and, when the cache holds no answer of the model yet, asks the endpoint once for its
model list, so a missing server or key is one error before anything runs.
``finish(agents)`` closes the transcripts and returns one summary line per agent.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim.errors import InputError
from real2sim.evaluate.agents import AGENT_FACTORIES, Agent
from real2sim.evaluate.llm import prompts
from real2sim.evaluate.llm.cache import AnswerCache
from real2sim.evaluate.llm.client import ChatClient, EndpointConfig, check_endpoint
from real2sim.evaluate.llm.embedding import DEFAULT_MEMORY_WEIGHT
from real2sim.evaluate.llm.lgx import EndpointChooser, LgxAgent
from real2sim.evaluate.llm.transcripts import Transcript, transcript_path
from real2sim.strict_json import cut

if TYPE_CHECKING:
    from real2sim.evaluate.protocol import EvaluationConfig

ENDPOINT_AGENTS: tuple[str, ...] = ("llm", "tap-llm")
EMBEDDING_AGENTS: tuple[str, ...] = ("lgx-embed", "tap-lgx-embed")
AGENT_NAMES: tuple[str, ...] = (*ENDPOINT_AGENTS, *EMBEDDING_AGENTS)
CACHE_DIRNAME = "llm-cache"
MIN_CONTEXT_CHARS = 500
"""The smallest TAP horizon accepted: room for the prompts and a few memory lines."""
GUARD_MARGIN = 30.0
"""Seconds the guard waits beyond the client's worst case before it calls an answer lost."""


@dataclass(frozen=True)
class LlmOptions:
    """How the LGX agents run (the ``--llm-*`` options)."""

    endpoint: EndpointConfig | None = None
    """The endpoint of ``llm`` / ``tap-llm``; None for the embedding agents alone."""
    cache_dir: Path = Path(CACHE_DIRNAME)
    """Where answers are cached (``--llm-cache``; default: the workspace's llm-cache/, else
    llm-cache/ beside the results)."""
    results: Path | None = None
    """The results file of the run: with it, each agent's transcript goes beside it
    (``--trajectories``); None: no transcript."""
    context_chars: int = prompts.DEFAULT_CONTEXT_CHARS
    """TAP's horizon: characters of all messages of one request."""
    memory_weight: float = DEFAULT_MEMORY_WEIGHT
    """tap-lgx-embed's weight of the memory term."""


def is_lgx_agent(name: str) -> bool:
    return name.strip().lower() in AGENT_NAMES


def default_cache_dir(workspace_root: Path | None, results: Path) -> Path:
    """``<workspace>/llm-cache``, else ``llm-cache/`` beside the results."""
    return (workspace_root if workspace_root is not None else results.parent) / CACHE_DIRNAME


def make_agents(names: Sequence[str], options: LlmOptions, seed: int = 0) -> list[Agent]:
    """The LGX agents ``names`` (module docstring), sharing one client; InputError naming
    what is missing."""
    keys = [name.strip().lower() for name in names]
    for key, name in zip(keys, names, strict=True):
        if key not in AGENT_NAMES:
            raise InputError(
                f"unknown LGX agent {cut(name, 60)!r}; use one of {', '.join(AGENT_NAMES)}."
            )
    if options.context_chars < MIN_CONTEXT_CHARS:
        raise InputError(
            f"the TAP horizon must be at least {MIN_CONTEXT_CHARS} characters, got "
            f"{cut(str(options.context_chars))}."
        )
    client = _client(options) if any(key in ENDPOINT_AGENTS for key in keys) else None
    return [_agent(key, options, seed, client) for key in keys]


def make_agent(name: str, options: LlmOptions, seed: int = 0) -> Agent:
    """One LGX agent (:func:`make_agents`)."""
    return make_agents([name], options, seed)[0]


def _client(options: LlmOptions) -> ChatClient:
    if options.endpoint is None:
        raise InputError(
            "the llm agents need an endpoint: give --llm-model NAME (and --llm-base-url URL "
            "for a local server)."
        )
    check_endpoint(options.endpoint)
    return ChatClient(options.endpoint, AnswerCache(Path(options.cache_dir)))


def _agent(key: str, options: LlmOptions, seed: int, client: ChatClient | None) -> Agent:
    tap = key.startswith("tap-")
    if client is None or key in EMBEDDING_AGENTS:
        from real2sim.evaluate.llm import embedding

        chooser = embedding.EmbeddingChooser(embedding.shared_embedder(), options.memory_weight)
        transcript = _transcript(options, key, embedding.MODEL_NAME)
        return LgxAgent(key, chooser, seed, tap, options.context_chars, transcript)
    transcript = _transcript(options, key, client.config.model)
    agent = LgxAgent(key, EndpointChooser(client), seed, tap, options.context_chars, transcript)
    from real2sim.evaluate.user_agents import GuardedAgent

    return GuardedAgent(agent, client.config.worst_case_seconds() + GUARD_MARGIN)


def embedding_factories() -> dict[str, Callable[..., Agent]]:
    """``lgx-embed`` and ``tap-lgx-embed`` for the built-in registry
    (:func:`real2sim.evaluate.agents.make_agent`): no endpoint, so they need no options."""
    return {name: partial(_embedding_agent, name) for name in EMBEDDING_AGENTS}


def _embedding_agent(name: str, seed: int = 0, **options: Any) -> Agent:
    return make_agent(name, LlmOptions(**options), seed)


# The embedding agents need no endpoint, so they are built-ins, found by name: importing this
# package registers them (agents.make_agent imports it before it looks a name up).
AGENT_FACTORIES.update(embedding_factories())


def _transcript(options: LlmOptions, agent: str, model: str) -> Transcript | None:
    if options.results is None:
        return None
    return Transcript(transcript_path(options.results, agent), agent, model)


def lgx_agents(agents: Sequence[Any]) -> list[LgxAgent]:
    """The LGX agents among ``agents`` (unwrapped from their guards)."""
    found = []
    for agent in agents:
        inner = getattr(agent, "agent", agent)
        if isinstance(inner, LgxAgent):
            found.append(inner)
    return found


def decisions(config: EvaluationConfig, groups: Sequence[Mapping[str, Mapping[str, Any]]]) -> int:
    """The decisions one agent takes in the run (an upper bound: starts capped at the nodes)."""
    from real2sim.evaluate import protocol

    total = 0
    for plan in protocol.plan(config, groups):
        steps = int(plan.given[plan.base_scenario]["steps"])
        total += plan.scenarios * min(config.starts, plan.nodes) * config.episodes * (steps - 1)
    return total


def prepare(
    agents: Sequence[Any],
    config: EvaluationConfig,
    groups: Sequence[Mapping[str, Mapping[str, Any]]],
) -> list[str]:
    """The checks before any episode (module docstring); the lines to tell the user."""
    endpoint_agents = [a for a in lgx_agents(agents) if isinstance(a.chooser, EndpointChooser)]
    if not endpoint_agents:
        return []
    needed = decisions(config, groups)
    lines = []
    for client in _clients(agents):
        sharing = [a.name for a in endpoint_agents if getattr(a.chooser, "client", None) is client]
        total = needed * len(sharing)
        limit = client.config.max_calls
        lines.append(
            f"{', '.join(sharing)}: at most {total:,} requests to {client.where} "
            f"({needed:,} decisions per agent); {client.cache.count(client.config.model):,} "
            f"answers of {cut(client.config.model, 60)!r} cached in {client.cache.path.parent}"
        )
        if limit is not None and total > limit:
            raise InputError(
                f"--llm-max-calls {limit:,}: this run may need {total:,} requests "
                f"({len(sharing)} agent(s) x {needed:,} decisions: graphs x scenarios x starts x "
                "episodes x (T - 1)); raise the limit or ask for fewer starts or episodes "
                "(answers already cached cost nothing)."
            )
        if client.cache.count(client.config.model) == 0:
            client.probe()
    return lines


def finish(agents: Sequence[Any]) -> list[str]:
    """Close the transcripts; one line per LGX agent: decisions, requests, cache hits, rules."""
    lines = []
    for agent in lgx_agents(agents):
        written = agent.transcript.close() if agent.transcript is not None else None
        counts = agent.counts
        sources = (
            f"{counts['request']:,} requests, {counts['cache']:,} cache hits"
            if isinstance(agent.chooser, EndpointChooser)
            else f"{counts['local']:,} embedding choices"
        )
        line = (
            f"{agent.name}: {counts['decisions']:,} decisions, {sources}, "
            f"{counts['unparsed']:,} unparsed, {counts['tie']:,} ties, "
            f"{counts['empty']:,} without objects"
        )
        lines.append(line + (f"; transcript {written}" if written else ""))
    for client in _clients(agents):
        lines.append(
            f"{client.where}: {client.calls:,} answers fetched in {client.requests:,} HTTP "
            f"requests (retries and the start-up check included), {client.cache.hits:,} cache hits"
        )
    return lines


def _clients(agents: Sequence[Any]) -> list[ChatClient]:
    """The distinct endpoint clients of ``agents``."""
    found: dict[int, ChatClient] = {}
    for agent in lgx_agents(agents):
        if isinstance(agent.chooser, EndpointChooser):
            found.setdefault(id(agent.chooser.client), agent.chooser.client)
    return list(found.values())
