"""The rule that turns an answer into a move: the adjacent node whose object list holds it.

1. The answer is normalised: lower case, anything but letters and digits as spaces, a leading
   "the", "a" or "an" dropped. Object names are normalised the same way, and two words are the
   same up to an English plural ending (``mugs`` ~ ``mug``, ``glasses`` ~ ``glass``,
   ``batteries`` ~ ``battery``), so the match is case- and plural-insensitive.
2. The neighbours holding an object whose normalised name equals the answer are the
   candidates; when there is none, those holding an object whose last word equals the
   answer's last word (``table`` -> ``coffee table``, ``the kitchen sink`` -> ``sink``).
3. One candidate: the move (rule ``matched``). Several: one of them drawn with the decision's
   seeded generator (rule ``tie``). None, or an empty answer: any neighbour, drawn the same
   way (rule ``unparsed``). The agent counts ties and unparsed answers.
"""

from __future__ import annotations

import random
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

Rule = Literal["matched", "tie", "unparsed"]

_NOT_WORD = re.compile(r"[^a-z0-9]+")
_ARTICLES = ("the", "a", "an")


def forms(word: str) -> frozenset[str]:
    """``word`` and what it is if it is an English plural (``s``, ``es``, ``ies`` -> ``y``)."""
    found = {word}
    if len(word) > 1 and word.endswith("s"):
        found.add(word[:-1])
        if word.endswith("es"):
            found.add(word[:-2])
        if word.endswith("ies"):
            found.add(word[:-3] + "y")
    return frozenset(found)


def same_word(a: str, b: str) -> bool:
    """True if ``a`` and ``b`` are one word up to a plural ending (``vases`` ~ ``vase``,
    ``glasses`` ~ ``glass``, ``batteries`` ~ ``battery``)."""
    return a == b or bool(forms(a) & forms(b))


def normalise(text: str) -> tuple[str, ...]:
    """The words of ``text`` as the rule compares them (step 1, plurals aside)."""
    words = _NOT_WORD.sub(" ", text.lower()).split()
    if len(words) > 1 and words[0] in _ARTICLES:
        words = words[1:]
    return tuple(words)


def same_words(a: Sequence[str], b: Sequence[str]) -> bool:
    return len(a) == len(b) and all(same_word(x, y) for x, y in zip(a, b, strict=True))


@dataclass(frozen=True)
class Move:
    """Where an answer leads."""

    node: str
    rule: Rule
    object: str | None
    """The object name the answer matched at ``node``; None when unparsed."""
    candidates: tuple[str, ...]
    """The neighbours holding the answer (several on a tie; none when unparsed)."""


def _holders(
    key: tuple[str, ...], lists: Mapping[str, Sequence[str]], head: bool
) -> dict[str, str]:
    """neighbour -> the first of its object names that the answer names (exactly or by head)."""
    found: dict[str, str] = {}
    for node, names in lists.items():
        for name in names:
            words = normalise(name)
            named = same_word(words[-1], key[-1]) if head and words else same_words(words, key)
            if named:
                found[node] = name
                break
    return found


def choose_move(answer: str, lists: Mapping[str, Sequence[str]], rng: random.Random) -> Move:
    """The move for ``answer`` given each neighbour's object list (non-empty ``lists``)."""
    neighbours = list(lists)
    key = normalise(answer)
    holders = (_holders(key, lists, head=False) or _holders(key, lists, head=True)) if key else {}
    if not holders:
        return Move(neighbours[rng.randrange(len(neighbours))], "unparsed", None, ())
    tied = tuple(holders)
    node = tied[0] if len(tied) == 1 else tied[rng.randrange(len(tied))]
    return Move(node, "matched" if len(tied) == 1 else "tie", holders[node], tied)
