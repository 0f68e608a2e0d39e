"""How ingestion spells and orders names: natural sort, node ids, file names, plurals."""

from __future__ import annotations

import os
import re
import unicodedata
from typing import Any


def natural_key(text: str) -> tuple[Any, ...]:
    """Sort key that puts "node_2" before "node_10"; the text itself breaks ties."""
    parts = re.split(r"([0-9]+)", text)
    # Splitting on one group alternates text and digits, so equal positions hold equal types.
    # A digit run compares as (its length without leading zeros, its digits): the order of the
    # numbers, without int(), which refuses runs of more than 4300 digits.
    return (
        tuple(
            (len(part.lstrip("0")), part.lstrip("0")) if i % 2 else part
            for i, part in enumerate(parts)
        ),
        text,
    )


def path_key(path: str) -> tuple[Any, ...]:
    return tuple(natural_key(part) for part in path.split("/"))


def node_id_of(name: str) -> str:
    # macOS spells names decomposed (NFD); node ids are labels, so one spelling everywhere.
    return unicodedata.normalize("NFC", name)


def is_utf8(name: str) -> bool:
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:  # undecodable bytes in a file name (surrogate escapes)
        return False
    return True


def printable(name: str) -> str:
    return os.fsencode(name).decode("utf-8", "replace")


# Characters that break a name across lines or move the cursor: control characters (newline,
# tab, escape, ...) and the Unicode line and paragraph separators.
_LINE_BREAKING = frozenset({"Cc", "Zl", "Zp"})


def control_characters(name: str) -> str:
    """The control characters in ``name``, each spelled as an escape ("\\n"); "" when none."""
    found = dict.fromkeys(ch for ch in name if unicodedata.category(ch) in _LINE_BREAKING)
    return "".join(_escaped(ch) for ch in found)


def visible(name: str) -> str:
    """``name`` on one line: each control character spelled as an escape ("a\\nb")."""
    return "".join(
        _escaped(ch) if unicodedata.category(ch) in _LINE_BREAKING else ch for ch in name
    )


def _escaped(character: str) -> str:
    return character.encode("unicode_escape").decode("ascii")


def plural(count: int, word: str) -> str:
    return f"{count} {word}" if count == 1 else f"{count} {word}s"


def inside(path: str, folder: str) -> bool:
    return os.path.commonpath([path, folder]) == folder
