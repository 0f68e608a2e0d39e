"""The supplement's LGX and TAP-LGX prompts, verbatim, and the TAP memory with its horizon.

The texts (supplement, section "TAP-LLM") are module constants, filled in by plain
``str.format``; ``<OBJECT_LIST>`` is rendered as ``[name, name, ...]``::

    system (LGX)      I am a smart robot trying to find as many portable objects as I can at home.
    user              Which object from [sink, toilet] should I go towards to find a new
                      portable object? Reply in ONE word.
    system (TAP-LGX)  the LGX system prompt, a newline, then
                      I have seen the following objects and taken the following actions so far -
                      1. [sink, toilet]: sink
                      2. [mug, oven]: mug

Each memory line is one past decision, numbered from 1 (the oldest kept): the object list the
agent was shown and the object it went towards. The horizon: before each request the oldest
lines are dropped, for good, until every message together fits ``context_chars`` characters
("the earliest appended observation is removed when the context length limit is reached"). A
TAP-LGX system prompt without any memory line yet is the LGX one.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

SYSTEM_PROMPT = "I am a smart robot trying to find as many portable objects as I can at home."
"""The LGX system prompt, as the supplement prints it."""

USER_TEMPLATE = (
    "Which object from {object_list} should I go towards to find a new portable object? "
    "Reply in ONE word."
)
"""The user prompt, LGX and TAP-LGX alike; ``{object_list}`` is :func:`object_list`."""

MEMORY_HEADER = "I have seen the following objects and taken the following actions so far -"
"""The first line of TAP-LGX's memory block, appended to the system prompt."""

MEMORY_LINE = "{number}. {object_list}: {action}"
"""One memory line: a past decision's object list and the object the agent went towards."""

OBJECT_LIST = "[{names}]"
"""How ``<OBJECT_LIST>`` is written: the names, comma-separated, in brackets."""

DEFAULT_CONTEXT_CHARS = 8_000
"""The horizon: characters of all messages of one request (about 2,000 tokens at four
characters a token, within the 4,096-token context of common local models)."""


def object_list(names: Iterable[str]) -> str:
    """``<OBJECT_LIST>``: ``[a, b, c]``."""
    return OBJECT_LIST.format(names=", ".join(names))


def user_prompt(names: Sequence[str]) -> str:
    return USER_TEMPLATE.format(object_list=object_list(names))


def memory_line(number: int, names: Sequence[str], action: str) -> str:
    return MEMORY_LINE.format(number=number, object_list=object_list(names), action=action)


def system_prompt(memory: Sequence[tuple[Sequence[str], str]] = ()) -> str:
    """The system prompt; with ``memory`` (object list, action) pairs, oldest first, TAP's."""
    if not memory:
        return SYSTEM_PROMPT
    lines = [memory_line(n, names, action) for n, (names, action) in enumerate(memory, 1)]
    return "\n".join([SYSTEM_PROMPT, MEMORY_HEADER, *lines])


def messages(names: Sequence[str], memory: Sequence[tuple[Sequence[str], str]] = ()) -> list[dict]:
    """The chat messages of one request (OpenAI's ``[{"role", "content"}]`` form)."""
    return [
        {"role": "system", "content": system_prompt(memory)},
        {"role": "user", "content": user_prompt(names)},
    ]


def characters(chat: Sequence[dict]) -> int:
    return sum(len(message["content"]) for message in chat)


@dataclass
class Memory:
    """TAP's memory: (object list, action) lines, oldest first, dropped at the horizon."""

    context_chars: int = DEFAULT_CONTEXT_CHARS
    dropped: int = 0
    """Lines dropped at the horizon since the memory was last cleared."""

    def __post_init__(self) -> None:
        self.lines: deque[tuple[tuple[str, ...], str]] = deque()

    def clear(self) -> None:
        self.lines.clear()
        self.dropped = 0

    def append(self, names: Sequence[str], action: str) -> None:
        self.lines.append((tuple(names), action))

    def messages(self, names: Sequence[str]) -> list[dict]:
        """The request for ``names`` with as many of the newest lines as fit the horizon (the
        oldest are dropped for good)."""
        chat = messages(names, self.lines)
        while self.lines and characters(chat) > self.context_chars:
            self.lines.popleft()
            self.dropped += 1
            chat = messages(names, self.lines)
        return chat
