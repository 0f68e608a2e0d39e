"""The paper's LLM agents, LGX and TAP-LGX, on any OpenAI-compatible endpoint, and lgx-embed.

Modules, one concern each:

    prompts.py      the supplement's prompt templates, verbatim, and TAP's memory horizon
    perception.py   the object list towards each adjacent node (static + portable at t)
    mapping.py      the rule from an answer to a move (case/plural-insensitive, seeded ties)
    cache.py        every answer kept in SQLite, keyed by (model, messages, temperature)
    client.py       the endpoint through the openai client: time-outs, retries, concurrency
    lgx.py          the LGX loop as an agent, with a chooser (an LLM, or embeddings)
    embedding.py    lgx-embed's chooser: all-MiniLM-L6-v2 similarity, weights pinned by sha256
    transcripts.py  the record of every decision (prompt, answer, move) beside the results
    factory.py      make_agents, the checks before any episode (prepare), the summary (finish)

``openai`` is imported only inside :mod:`.client`, ``sentence_transformers`` and ``numpy`` only
inside :mod:`.embedding`'s functions: both are optional extras (``real2sim[llm]``,
``real2sim[embed]``). See docs/llm.md.
"""

from __future__ import annotations

from real2sim.evaluate.llm.cache import AnswerCache, request_key
from real2sim.evaluate.llm.client import ChatClient, EndpointConfig, check_endpoint
from real2sim.evaluate.llm.factory import (
    AGENT_NAMES,
    EMBEDDING_AGENTS,
    ENDPOINT_AGENTS,
    LlmOptions,
    decisions,
    default_cache_dir,
    embedding_factories,
    finish,
    is_lgx_agent,
    lgx_agents,
    make_agent,
    make_agents,
    prepare,
)
from real2sim.evaluate.llm.lgx import EndpointChooser, LgxAgent
from real2sim.evaluate.llm.mapping import Move, choose_move
from real2sim.evaluate.llm.prompts import (
    MEMORY_HEADER,
    MEMORY_LINE,
    SYSTEM_PROMPT,
    USER_TEMPLATE,
    Memory,
)
from real2sim.evaluate.llm.transcripts import transcript_path

__all__ = [
    "AGENT_NAMES",
    "EMBEDDING_AGENTS",
    "ENDPOINT_AGENTS",
    "MEMORY_HEADER",
    "MEMORY_LINE",
    "SYSTEM_PROMPT",
    "USER_TEMPLATE",
    "AnswerCache",
    "ChatClient",
    "EndpointChooser",
    "EndpointConfig",
    "LgxAgent",
    "LlmOptions",
    "Memory",
    "Move",
    "check_endpoint",
    "choose_move",
    "decisions",
    "default_cache_dir",
    "embedding_factories",
    "finish",
    "is_lgx_agent",
    "lgx_agents",
    "make_agent",
    "make_agents",
    "prepare",
    "request_key",
    "transcript_path",
]
