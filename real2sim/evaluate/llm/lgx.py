"""The LGX loop as an agent: at each timestep, the object list towards every adjacent node, one
choice of an object from it, and the move to the node where that object is.

The choice is made by a :class:`Chooser`: an LLM behind an endpoint (``llm``, ``tap-llm``) or
sentence-embedding similarity (``lgx-embed``, ``tap-lgx-embed``, :mod:`.embedding`). The TAP
variants keep the supplement's memory (:class:`~real2sim.evaluate.llm.prompts.Memory`) across
the episodes of a trial (it is cleared when a trial starts, as the paper's real-world runs
keep it across episodes). Each decision:

1. the object lists of the adjacent nodes (:mod:`.perception`); no adjacent node: stay; no
   object towards any: a seeded random neighbour (rule ``empty``), no request made;
2. the request (:mod:`.prompts`), the chooser's answer, the move (:mod:`.mapping`) with the
   decision's own seeded generator, ``random.Random(f"{seed}:{start}:{episode}:{t}")``;
3. for TAP, the memory line ``<OBJECT_LIST>: ACTION`` (ACTION: the object gone towards, or the
   answer as given when it named none); with a transcript, its line (:mod:`.transcripts`).
"""

from __future__ import annotations

import random
from collections import Counter
from collections.abc import Sequence
from typing import Protocol

from real2sim.evaluate.agents import Agent, Observation
from real2sim.evaluate.llm import perception, prompts
from real2sim.evaluate.llm.client import ChatClient
from real2sim.evaluate.llm.mapping import choose_move
from real2sim.evaluate.llm.transcripts import Transcript
from real2sim.evaluate.task import DomView
from real2sim.strict_json import cut

MAX_ACTION_CHARS = 40
"""An unparsed answer is kept in TAP's memory cut to this many characters."""


class Chooser(Protocol):
    """What picks an object: returns the answer text for one request."""

    model: str

    def choose(
        self, chat: list[dict], names: Sequence[str], observation: Observation,
        memory: prompts.Memory,
    ) -> tuple[str, str]:  # fmt: skip
        """(answer, where it came from: "request", "cache" or "local")."""
        ...


class EndpointChooser:
    """The LLM's answer to the request (cached)."""

    def __init__(self, client: ChatClient) -> None:
        self.client = client
        self.model = client.config.model

    def choose(
        self, chat: list[dict], names: Sequence[str], observation: Observation,
        memory: prompts.Memory,
    ) -> tuple[str, str]:  # fmt: skip
        answer, cached = self.client.answer(chat)
        return answer, "cache" if cached else "request"


class LgxAgent(Agent):
    """LGX (or TAP-LGX with ``tap``) driven by ``chooser`` (module docstring).

    Not privileged: of ``observation.episode`` it reads only the portable objects at the
    adjacent nodes at ``t``, what the paper's robot sees from its node."""

    privileged = False
    reports_own_errors = True
    """Its errors (an endpoint down, a budget spent) are real2sim's own, already worded for
    the user: a guard may let them through as they are."""

    def __init__(
        self,
        name: str,
        chooser: Chooser,
        seed: int = 0,
        tap: bool = False,
        context_chars: int = prompts.DEFAULT_CONTEXT_CHARS,
        transcript: Transcript | None = None,
    ) -> None:
        self.name, self.chooser, self.seed, self.tap = name, chooser, seed, tap
        self.memory = prompts.Memory(context_chars)
        self.transcript = transcript
        self.counts: Counter[str] = Counter()
        """decisions; answers by source (request, cache, local); one count per rule (matched,
        tie, unparsed, empty, stay)."""
        self._static: tuple[tuple[str, ...], ...] = ()
        self._dom: DomView | None = None
        self._start = ""
        self._episode = 0

    def _use(self, dom: DomView) -> None:
        if self._dom is not dom:
            self._dom = dom
            self._static = perception.static_objects(dom)
            self.memory.clear()

    def start_trial(self, dom: DomView, start: str) -> None:
        self._use(dom)
        self.memory.clear()

    def reset(self, dom: DomView, episode: int, start: str) -> None:
        self._use(dom)
        self._start, self._episode = start, episode

    def act(self, observation: Observation) -> str:
        self._use(observation.episode.dom)
        lists = perception.neighbour_objects(observation, self._static)
        self.counts["decisions"] += 1
        if not lists:
            self.counts["stay"] += 1
            return observation.node
        rng = random.Random(f"{self.seed}:{self._start}:{self._episode}:{observation.t}")
        names = perception.candidates(lists)
        if not names:
            self.counts["empty"] += 1
            return list(lists)[rng.randrange(len(lists))]
        chat = self.memory.messages(names) if self.tap else prompts.messages(names)
        memory_lines = len(self.memory.lines) if self.tap else 0
        answer, source = self.chooser.choose(chat, names, observation, self.memory)
        self.counts[source] += 1
        move = choose_move(answer, lists, rng)
        self.counts[move.rule] += 1
        if self.tap:
            action = move.object or (cut(" ".join(answer.split()), MAX_ACTION_CHARS) or "none")
            self.memory.append(names, action)
        if self.transcript is not None:
            self.transcript.write(
                {
                    "graph": observation.episode.dom.graph_sha256[:12],
                    "scenario": observation.episode.dom.scenario,
                    "start": self._start,
                    "episode": self._episode,
                    "t": observation.t,
                    "node": observation.node,
                    "objects": {node: list(seen) for node, seen in lists.items()},
                    "memory_lines": memory_lines,
                    "user": chat[-1]["content"],
                    "answer": answer,
                    "rule": move.rule,
                    "object": move.object,
                    "move": move.node,
                }
            )
        return move.node
