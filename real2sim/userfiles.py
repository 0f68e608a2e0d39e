"""The one safe reader of files users write by hand (capture manifests, habits): YAML, JSON, TOML.

Reading such a file takes bounded time and memory whatever it holds, and it reads as written:

- at most :data:`MAX_FILE_BYTES`, UTF-8 text, a regular file;
- YAML anchors and aliases (``&name``, ``*name``) are refused outright: a few hundred bytes of
  nested aliases expand into gigabytes, and a hand-written file never needs them;
- nesting at most :data:`MAX_DEPTH` levels deep;
- no key given twice in one mapping (YAML and JSON would keep the last one silently);
- every number finite (no NaN, no infinity) and within ±:data:`MAX_NUMBER`; YAML dates, binary
  and sets are refused (quote them to make them text).

Every refusal is one InputError that names the file and the field (``nodes.desk.images[0]``);
a value from the file appears in a message cut to 200 characters
(:data:`real2sim.strict_json.MESSAGE_VALUE_LIMIT`).
"""

from __future__ import annotations

import json
import math
import os
import stat
import tomllib
from collections.abc import Iterable
from functools import cache
from pathlib import Path
from typing import Any, Literal

from real2sim.errors import InputError
from real2sim.strict_json import cut, field_name, shown

MAX_FILE_BYTES = 4 * 1024 * 1024
"""Largest user file read (4 MiB); a hand-written manifest or habits file is far smaller."""
MAX_DEPTH = 32
"""Deepest nesting of lists and mappings accepted (a manifest needs 4 levels)."""
MAX_NUMBER = 2**53
"""Largest magnitude of a number (every integer up to it is exact as a float)."""

# An integer written with more characters than this is out of range whatever its digits; the
# check comes before conversion, which is quadratic in the length of the text.
_MAX_INTEGER_TEXT = 40

Syntax = Literal["yaml", "json", "toml", "yaml-or-json"]
"""How to parse: "yaml-or-json" is YAML (a superset of JSON) said so in messages."""

_SUFFIX_SYNTAX: dict[str, Syntax] = {".json": "json", ".toml": "toml"}


def field_path(parts: Iterable[Any]) -> str:
    """``("nodes", "desk", "images", 0)`` -> ``nodes.desk.images[0]``; () -> ``(top level)``.
    A key holding a control character is spelled with escapes (``a\\nb``), so that a message
    stays on one line."""
    parts = tuple(_escaped(part) for part in parts)
    return field_name(parts) if parts else "(top level)"


def _escaped(part: Any) -> Any:
    if isinstance(part, str) and not part.isprintable():
        return part.encode("unicode_escape").decode("ascii")
    return part


def read_user_file(
    path: Path, what: str, *, syntax: Syntax | None = None, strings: bool = False
) -> Any:
    """The data in the user file ``path`` (a ``what``: "manifest", "habits file"), checked as
    the module says; ``syntax`` defaults to the suffix's (.json, .toml, else YAML). With
    ``strings``, every YAML scalar stays text (so node ids like 01 stay "01")."""
    text = _read_text(path, what)
    syntax = syntax or _SUFFIX_SYNTAX.get(path.suffix.lower(), "yaml")
    duplicates: dict[int, Any] = {}
    if syntax == "json":
        data = _parse_json(path, text, duplicates)
    elif syntax == "toml":
        data = _parse_toml(path, text)
    else:
        label = "YAML or JSON" if syntax == "yaml-or-json" else "YAML"
        data = _parse_yaml(path, text, label, strings)
    _check_values(path, what, data, duplicates)
    return data


def _read_text(path: Path, what: str) -> str:
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            raise InputError(f"{path}: the {what} is not a regular file. Give a text file.")
        with open(path, "rb") as handle:
            data = handle.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise InputError(f"{path}: cannot read the {what}: no such file. Check the path.") from None
    except OSError as error:
        raise InputError(f"{path}: cannot read the {what} ({error.strerror or error}).") from None
    if len(data) > MAX_FILE_BYTES:
        raise InputError(
            f"{path}: the {what} is larger than {MAX_FILE_BYTES // 2**20} MiB, far more than a "
            "hand-written file holds. Check that this is the right file."
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise InputError(
            f"{path}: cannot read the {what}: not UTF-8 text (byte {error.start}); "
            "save it as UTF-8."
        ) from None


class _LongInteger:
    """An integer whose text is too long to convert; always refused by :func:`_check_values`."""

    __slots__ = ("length",)

    def __init__(self, text: str) -> None:
        self.length = len(text)


def _parse_json_integer(text: str) -> int | _LongInteger:
    return _LongInteger(text) if len(text) > _MAX_INTEGER_TEXT else int(text)


def _parse_json(path: Path, text: str, duplicates: dict[int, Any]) -> Any:
    def mapping(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        result: dict[str, Any] = {}
        for key, value in pairs:
            if key in result:  # keep the mapping alive so that its id stays its own
                duplicates.setdefault(id(result), (result, key))
            result[key] = value
        return result

    try:
        return json.loads(text, object_pairs_hook=mapping, parse_int=_parse_json_integer)
    except json.JSONDecodeError as error:
        raise InputError(
            f"{path}: not valid JSON (line {error.lineno}, column {error.colno}: {error.msg})."
        ) from None
    except RecursionError:
        raise _too_deep(path, "") from None


def _parse_toml(path: Path, text: str) -> Any:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError(f"{path}: not valid TOML ({cut(str(error))}).") from None
    except ValueError:  # Python refuses to convert integers of more than 4300 digits
        raise InputError(
            f"{path}: holds an integer too long to read; numbers must be within ±{MAX_NUMBER:,}."
        ) from None
    except RecursionError:
        raise _too_deep(path, "") from None


def _parse_yaml(path: Path, text: str, label: str, strings: bool) -> Any:
    import yaml

    loader = _strict_loader(strings)(text)
    loader.source = path
    try:
        return loader.get_single_data()
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(error, "problem", None) or str(error)
        raise InputError(f"{path}: not valid {label}{where}: {cut(problem)}.") from None
    except (ValueError, ArithmeticError, IndexError) as error:  # a malformed number or date
        raise InputError(f"{path}: not valid {label}: {cut(str(error))}.") from None
    finally:
        loader.dispose()


def _too_deep(path: Path, field: str) -> InputError:
    where = f"field '{field}': " if field else ""
    return InputError(
        f"{path}: {where}nested more than {MAX_DEPTH} levels deep; a hand-written file never "
        "is. Check that this is the right file."
    )


@cache
def _strict_loader(strings: bool) -> Any:
    """A YAML loader (BaseLoader with ``strings``, else SafeLoader) that refuses anchors,
    aliases, deep nesting, over-long integers and keys given twice, naming the field."""
    import yaml

    base: Any = yaml.BaseLoader if strings else yaml.SafeLoader
    integer_tag = "tag:yaml.org,2002:int"

    class StrictLoader(base):
        def __init__(self, stream: str) -> None:
            super().__init__(stream)
            self.source = Path()
            self.field: list[Any] = []
            self.fields: dict[int, tuple[Any, ...]] = {}

        def refuse(self, problem: str) -> InputError:
            field = field_path(part for part in self.field if part is not None)
            return InputError(f"{self.source}: field '{field}': {problem}.")

        def compose_node(self, parent: Any, index: Any) -> Any:
            if len(self.field) > MAX_DEPTH:
                raise _too_deep(self.source, field_path(p for p in self.field if p is not None))
            if isinstance(index, yaml.ScalarNode):
                self.field.append(index.value)
            else:
                self.field.append("(key)" if index is None and parent is not None else index)
            try:
                event = self.peek_event()
                if isinstance(event, yaml.AliasEvent) or event.anchor is not None:
                    mark = event.start_mark
                    raise self.refuse(
                        f"line {mark.line + 1}, column {mark.column + 1}: YAML anchors and "
                        "aliases (&name, *name) are not accepted; write each value out in full"
                    )
                node = super().compose_node(parent, index)
                if node.tag == integer_tag and len(node.value) > _MAX_INTEGER_TEXT:
                    raise self.refuse(
                        f"an integer of {len(node.value)} characters is out of range; numbers "
                        f"must be within ±{MAX_NUMBER:,}"
                    )
                self.fields[id(node)] = tuple(self.field)
            finally:
                self.field.pop()
            return node

        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            keys: set[Any] = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    given_twice = key in keys
                except TypeError:  # an unhashable key: the base class says so
                    continue
                if given_twice:
                    parts = [p for p in self.fields.get(id(node), ()) if p is not None]
                    field = field_path((*parts, key))
                    raise InputError(
                        f"{self.source}: field '{field}': the key {shown(key)} is given twice "
                        "in one mapping; keep one (YAML would silently drop the first)."
                    )
                keys.add(key)
            return super().construct_mapping(node, deep)

    return StrictLoader


def _check_values(path: Path, what: str, data: Any, duplicates: dict[int, Any]) -> None:
    """Refuse, naming the field, the first value nested too deep, given twice (JSON), not a
    finite number within range, text that is not Unicode, or not a JSON kind of value."""
    stack: list[tuple[Any, tuple[Any, ...]]] = [(data, ())]
    while stack:
        value, field = stack.pop()
        if len(field) > MAX_DEPTH:
            raise _too_deep(path, field_path(field))
        if isinstance(value, dict):
            if id(value) in duplicates:
                _, key = duplicates[id(value)]
                raise InputError(
                    f"{path}: field '{field_path((*field, key))}': the key {shown(key)} is given "
                    "twice in one object; keep one (JSON would silently drop the first)."
                )
            for key in value:
                if problem := _value_problem(key, what):
                    raise InputError(f"{path}: field '{field_path((*field, key))}': {problem}.")
            stack.extend(reversed([(item, (*field, key)) for key, item in value.items()]))
        elif isinstance(value, list):
            stack.extend(reversed([(item, (*field, i)) for i, item in enumerate(value)]))
        elif problem := _value_problem(value, what):
            raise InputError(f"{path}: field '{field_path(field)}': {problem}.")


def _value_problem(value: Any, what: str) -> str | None:
    """Why a scalar cannot be in a user file, or None when it can."""
    if value is None or isinstance(value, bool):
        return None
    if isinstance(value, str):
        if value.isascii() or _is_unicode(value):
            return None
        return "holds a lone surrogate (an escape such as \\ud800), which is not Unicode text"
    if isinstance(value, _LongInteger):
        value_text = f"an integer of {value.length} digits"
    elif isinstance(value, (int, float)):
        if isinstance(value, float) and not math.isfinite(value):
            return f"{value!r} is not a number; give a finite number (NaN and infinity are refused)"
        if abs(value) <= MAX_NUMBER:
            return None
        value_text = shown(value)
    else:
        return (
            f"a {type(value).__name__} value ({shown(value)}), which a {what} cannot hold; "
            "quote it to make it text"
        )
    return f"{value_text} is out of range; numbers must be within ±{MAX_NUMBER:,}"


def _is_unicode(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True
