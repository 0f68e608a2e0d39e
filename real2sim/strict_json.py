"""Strict JSON for documents: refuses what real2sim cannot trust, naming the field; hashes JSON.

Python's ``json`` reads NaN and Infinity, lets a duplicate key silently replace the first,
turns ``1e400`` into infinity, fails on a 5000-digit integer with a ValueError and on deep
nesting with a RecursionError. :func:`strict_loads` refuses each of them with a one-line
DocumentError naming the field and the fix, and never echoes the offending value in full.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import sys
from collections.abc import Callable, Iterable
from typing import Any

from real2sim.errors import DocumentError

MAX_DEPTH = 64
"""How deeply objects and arrays may nest. real2sim's documents need about 6 levels; a deeper
file is not one of them, and code that walks a document recursively could not handle it."""

MESSAGE_VALUE_LIMIT = 200
"""Characters of a user's value (or a field path) a message quotes before cutting it."""

_FLOAT_MAX_DIGITS = len(str(int(sys.float_info.max)))  # 309
_SURROGATE_ESCAPE = re.compile(r"\\u[dD][89a-fA-F][0-9a-fA-F]{2}")
_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{},:]')


def sha256_json(data: Any) -> str:
    """A content hash of JSON data that does not depend on key order or whitespace."""
    canonical = json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()


def cut(text: str, limit: int = MESSAGE_VALUE_LIMIT) -> str:
    """``text`` for a message: at most ``limit`` characters, then "..."."""
    return text if len(text) <= limit else text[:limit] + "..."


def shown(value: Any, limit: int = MESSAGE_VALUE_LIMIT) -> str:
    """A user's value as a message quotes it: its repr, cut to ``limit`` characters."""
    if isinstance(value, str) and len(value) > limit:
        return repr(value[:limit]) + "..."
    if isinstance(value, (list, dict)) and len(value) > limit:
        return f"a {type(value).__name__} of {len(value)} items"
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 512:
        return f"an integer of about {int(value.bit_length() * math.log10(2))} digits"
    return cut(repr(value), limit)


def field_name(path: Iterable[Any]) -> str:
    """``("graph", "nodes", 3, "id")`` -> ``graph.nodes[3].id`` (cut when very long)."""
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return cut(text) if text else "(document)"


class _Refused:
    """Stands in, while parsing, for a value the reader refuses; the walk after parsing finds
    it and names its field."""

    __slots__ = ("problem",)

    def __init__(self, problem: str) -> None:
        self.problem = problem


def strict_loads(text: str, source: str) -> Any:
    """Parse ``text`` (the content of ``source``) strictly; json.JSONDecodeError for text that
    is not JSON at all, DocumentError for JSON that a document cannot hold."""
    refused: list[bool] = []
    constant, integer, real, pairs = _hooks(refused)
    try:
        value = json.loads(
            text,
            parse_constant=constant,
            parse_int=integer,
            parse_float=real,
            object_pairs_hook=pairs,
        )
    except RecursionError:
        raise _too_deep(text, source) from None
    if refused:
        found = _first(value, lambda item: isinstance(item, _Refused))
        path, stand_in = found or ((), _Refused("holds a value JSON documents cannot hold"))
        raise DocumentError(f"{source}: field '{field_name(path)}': {stand_in.problem}.")
    if _deeper_than(value, MAX_DEPTH):
        raise _too_deep(text, source)
    if _SURROGATE_ESCAPE.search(text):
        _refuse_unpaired_surrogates(value, source)
    return value


_Hook = Callable[[str], Any]


def _hooks(
    refused: list[bool],
) -> tuple[_Hook, _Hook, _Hook, Callable[[list[tuple[str, Any]]], dict[str, Any]]]:
    """json.loads hooks (for constants, integers, floats, objects) that put a
    :class:`_Refused` where a value cannot be trusted, and note it in ``refused``."""

    def refuse(problem: str) -> _Refused:
        refused.append(True)
        return _Refused(problem)

    def constant(token: str) -> _Refused:
        return refuse(f"must be finite, got {token} (JSON has no NaN or Infinity); write a number")

    def integer(token: str) -> int | _Refused:
        digits = len(token.lstrip("-"))
        # Checked on the text: int() of 4300+ digits raises, and a float cannot hold it anyway.
        if digits < _FLOAT_MAX_DIGITS or (
            digits == _FLOAT_MAX_DIGITS and abs(int(token)) <= sys.float_info.max
        ):
            return int(token)
        return refuse(
            f"an integer of {digits} digits is out of range (at most about 1.8e308); "
            "write a smaller number"
        )

    def real(token: str) -> float | _Refused:
        number = float(token)
        if math.isinf(number):
            return refuse(
                f"{cut(token, 40)} is out of range (at most about 1.8e308); write a smaller number"
            )
        return number

    def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
        obj = dict(items)
        if len(obj) != len(items):
            seen: set[str] = set()
            for key, _ in items:
                if key in seen:
                    obj[key] = refuse(
                        "the key appears twice in one object (JSON readers disagree on which "
                        "one counts); keep one"
                    )
                    break
                seen.add(key)
        return obj

    return constant, integer, real, pairs


def _first(value: Any, found: Callable[[Any], bool]) -> tuple[tuple[Any, ...], Any] | None:
    """The path and item of the first item (keys included, in document order) for which
    ``found`` is true, if any."""
    stack: list[tuple[tuple[Any, ...], Any]] = [((), value)]
    while stack:
        path, item = stack.pop()
        if found(item):
            return path, item
        if isinstance(item, dict):
            for key in item:
                if found(key):
                    return (*path, key), key
            stack.extend(((*path, key), child) for key, child in reversed(item.items()))
        elif isinstance(item, list):
            stack.extend(((*path, index), item[index]) for index in reversed(range(len(item))))
    return None


def _deeper_than(value: Any, limit: int) -> bool:
    """Whether objects and arrays nest more than ``limit`` levels (iterative: no recursion)."""
    if type(value) is not dict and type(value) is not list:
        return False
    stack = [(value, 1)]
    while stack:
        item, level = stack.pop()
        if level > limit:
            return True
        children = item.values() if type(item) is dict else item
        for child in children:
            kind = type(child)
            if kind is dict or kind is list:
                stack.append((child, level + 1))
    return False


def _too_deep(text: str, source: str) -> DocumentError:
    path = _path_at_depth(text, MAX_DEPTH + 1)
    where = f"field '{field_name(path)}'" if path else "the top level"
    return DocumentError(
        f"{source}: {where}: nested more than {MAX_DEPTH} levels deep; real2sim documents are "
        "not, so this file is not one (or it was damaged): re-create it with real2sim."
    )


def _path_at_depth(text: str, depth: int) -> list[Any]:
    """The field path of the first object or array at nesting ``depth`` in ``text``, found by
    tokenizing (the text may be too deep to parse)."""
    frames: list[list[Any]] = []  # [is_object, key or index, expecting a key]
    for match in _TOKEN.finditer(text):
        token = match.group()
        if token in "[{":
            if len(frames) + 1 >= depth:
                return [frame[1] for frame in frames]
            frames.append([token == "{", None if token == "{" else 0, token == "{"])
        elif token in "]}":
            if frames:
                frames.pop()
        elif not frames:
            continue
        elif token == ",":
            frame = frames[-1]
            if frame[0]:
                frame[2] = True
            else:
                frame[1] += 1
        elif token == ":":
            frames[-1][2] = False
        elif frames[-1][0] and frames[-1][2]:
            try:
                frames[-1][1] = json.loads(token)
            except ValueError:
                frames[-1][1] = token.strip('"')
    return []


def _refuse_unpaired_surrogates(value: Any, source: str) -> None:
    """json decodes a lone ``\\ud800`` into a string that cannot be written back as UTF-8."""

    def unpaired(item: Any) -> bool:
        if not isinstance(item, str):
            return False
        try:
            item.encode("utf-8")
        except UnicodeEncodeError:
            return True
        return False

    found = _first(value, unpaired)
    if found is None:
        return  # the escape was itself escaped (\\ud800 as text): nothing to refuse
    raise DocumentError(
        f"{source}: field '{field_name(found[0])}': holds an unpaired UTF-16 surrogate (\\ud800 to "
        "\\udfff alone), which is not text; write valid Unicode."
    )


def unwritable(value: Any, error: BaseException) -> str:
    """Why ``value`` could not be written as JSON (``error`` is what the writer raised):
    "field 'x': must be finite, got nan" and the like."""
    if isinstance(error, RecursionError) or _deeper_than(value, MAX_DEPTH):
        return f"nested more than {MAX_DEPTH} levels deep"

    def problem(item: Any) -> str | None:
        if isinstance(item, float) and not math.isfinite(item):
            return f"must be finite, got {item} (JSON has no NaN or Infinity)"
        if isinstance(item, int) and not isinstance(item, bool) and item.bit_length() > 1024:
            return "is an integer out of range (at most about 1.8e308)"
        if isinstance(item, str):
            try:
                item.encode("utf-8")
            except UnicodeEncodeError:
                return "holds an unpaired UTF-16 surrogate, which is not text"
        return None

    found = _first(value, lambda item: problem(item) is not None)
    if found is None:
        return cut(str(error))
    return f"field '{field_name(found[0])}' {problem(found[1])}"
