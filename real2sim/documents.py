"""The document formats: one place that builds, writes (atomically), reads, validates, migrates.

Every file real2sim writes is JSON that starts with the same header:

    format    "real2sim/<kind>"            what the file is
    version   int                          the schema version of that kind
    producer  {name, version, ...}         real2sim and library versions that made it
    params    {...}                        what the stage was run with
    inputs    [{path, sha256, kind?}]      the files it read

Graphs inside documents are networkx node-link data with the edge key spelled out
(``edges="edges"``) and string node ids. JSON Schemas for every kind live in ``schemas/``; the
rules a schema cannot state are in :mod:`real2sim.document_rules`, and files are parsed by
:mod:`real2sim.strict_json`, which refuses what a document cannot hold (NaN, huge numbers,
duplicate keys, deep nesting).
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import io
import json
import os
import platform
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from real2sim import __version__
from real2sim.document_rules import check_dom_rules, check_graph
from real2sim.errors import DocumentError
from real2sim.rooms import ROOMS
from real2sim.strict_json import (
    MAX_DEPTH,
    field_name,
    sha256_json,
    shown,
    strict_loads,
    unwritable,
)

if TYPE_CHECKING:
    import networkx as nx

__all__ = [
    "CURRENT_VERSIONS",
    "FORMAT_PREFIX",
    "HEADER_FIELDS",
    "MAX_DEPTH",
    "MIGRATIONS",
    "SchemaCheck",
    "atomic_writer",
    "check_dom",
    "dumps",
    "file_input",
    "graph_from_data",
    "graph_of",
    "graph_to_data",
    "kind_of",
    "load_document",
    "new_document",
    "producer",
    "read_document",
    "read_json",
    "room_names",
    "schema_for",
    "sha256_file",
    "sha256_json",
    "validate_document",
    "write_document",
]

FORMAT_PREFIX = "real2sim/"

# The schema version each kind is written at. Bump on an incompatible change and add a
# migration from the previous version to MIGRATIONS.
CURRENT_VERSIONS: dict[str, int] = {
    "capture": 1,
    "scene-graph": 1,
    "dom": 1,
    "dom-timeline": 1,
    "detections": 1,
    "composites": 1,
    "poses": 1,
    "results": 1,
    "workspace": 1,
    # Caches and stored state: private to a stage, but versioned and checked like the rest.
    "tag-cache": 1,
    "poses-state": 1,
    "policy": 1,
    "evaluate-block": 1,
    # The user's decisions, kept in the workspace.
    "room-choices": 1,
}

# (kind, version) -> function that turns a document of that version into version + 1.
MIGRATIONS: dict[tuple[str, int], Any] = {}

HEADER_FIELDS = ("format", "version", "producer", "params", "inputs")


# --------------------------------------------------------------------------- building


def sha256_file(path: str | os.PathLike[str], chunk_size: int = 1 << 20) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(chunk_size):
            digest.update(chunk)
    return digest.hexdigest()


def file_input(path: str | os.PathLike[str], kind: str | None = None) -> dict[str, Any]:
    """An ``inputs`` entry for a file: its path as given and its sha256."""
    entry: dict[str, Any] = {"path": str(path), "sha256": sha256_file(path)}
    if kind:
        entry["kind"] = kind
    return entry


def producer(**libraries: str) -> dict[str, Any]:
    """Who made a document: real2sim, Python, networkx, plus any library a stage used."""
    import networkx

    info: dict[str, Any] = {
        "name": "real2sim",
        "version": __version__,
        "python": platform.python_version(),
        "networkx": networkx.__version__,
    }
    info.update(libraries)
    return info


def new_document(
    kind: str,
    params: Mapping[str, Any],
    inputs: Iterable[Mapping[str, Any]] = (),
    producer_info: Mapping[str, Any] | None = None,
    **body: Any,
) -> dict[str, Any]:
    """A document of ``kind`` at its current version with the common header, then ``body``."""
    if kind not in CURRENT_VERSIONS:
        raise ValueError(f"unknown document kind {kind!r}")
    document: dict[str, Any] = {
        "format": FORMAT_PREFIX + kind,
        "version": CURRENT_VERSIONS[kind],
        "producer": dict(producer_info) if producer_info is not None else producer(),
        "params": dict(params),
        "inputs": [dict(entry) for entry in inputs],
    }
    document.update(body)
    return document


def kind_of(document: Mapping[str, Any]) -> str:
    return str(document["format"]).removeprefix(FORMAT_PREFIX)


# --------------------------------------------------------------------------- graphs


def graph_to_data(graph: nx.Graph) -> dict[str, Any]:
    """networkx node-link data with ``edges="edges"``; node ids must already be strings."""
    import networkx as nx

    data: dict[str, Any] = nx.node_link_data(graph, edges="edges")
    # The id first reads better; node_link_graph does not care about key order.
    data["nodes"] = [{"id": node["id"], **node} for node in data["nodes"]]
    return data


def graph_from_data(data: Mapping[str, Any]) -> nx.Graph:
    """The inverse of :func:`graph_to_data`."""
    import networkx as nx

    return nx.node_link_graph(dict(data), edges="edges")


def graph_of(document: Mapping[str, Any]) -> nx.Graph:
    """The graph inside a scene-graph or DOM document."""
    return graph_from_data(document["graph"])


# --------------------------------------------------------------------------- writing


def _compact(value: Any) -> str:
    return json.dumps(value, ensure_ascii=False, allow_nan=False)


def _is_scalar(value: Any) -> bool:
    return value is None or isinstance(value, (str, int, float, bool))


def _is_flat(value: Any) -> bool:
    """Scalars, lists of scalars, and dicts of those: written on one line."""
    if _is_scalar(value):
        return True
    if isinstance(value, list):
        return all(_is_scalar(item) for item in value)
    if isinstance(value, dict):
        return all(
            _is_scalar(item) or (isinstance(item, list) and all(map(_is_scalar, item)))
            for item in value.values()
        )
    return False


_ONE_LINE_LIMIT = 160


def _iter_json(value: Any, level: int = 0) -> Iterator[str]:
    """Readable, deterministic JSON: nested containers indented, flat ones on a single line.

    Streaming (a generator of chunks) keeps memory flat when a DOM holds thousands of episodes.
    """
    pad = "  " * (level + 1)
    end_pad = "  " * level
    if _is_scalar(value):
        yield _compact(value)
        return
    if isinstance(value, list):
        if not value:
            yield "[]"
        elif all(_is_scalar(item) for item in value):
            yield _compact(value)
        else:
            yield "[\n"
            for index, item in enumerate(value):
                yield pad
                yield from _iter_json(item, level + 1)
                yield ",\n" if index < len(value) - 1 else "\n"
            yield end_pad + "]"
        return
    if isinstance(value, dict):
        if not value:
            yield "{}"
            return
        if _is_flat(value):
            line = _compact(value)
            if len(line) <= _ONE_LINE_LIMIT:
                yield line
                return
        yield "{\n"
        items = list(value.items())
        for index, (key, item) in enumerate(items):
            if not isinstance(key, str):
                raise TypeError(f"document keys must be strings, got {key!r}")
            yield pad + _compact(key) + ": "
            yield from _iter_json(item, level + 1)
            yield ",\n" if index < len(items) - 1 else "\n"
        yield end_pad + "}"
        return
    raise TypeError(f"cannot write {type(value).__name__} into a document")


def dumps(document: Mapping[str, Any]) -> str:
    """The exact text :func:`write_document` writes (for hashing and tests)."""
    return "".join(_iter_json(dict(document))) + "\n"


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# Read once at import: os.umask can only be read by setting it, which races with threads.
_UMASK = _read_umask()


@contextlib.contextmanager
def atomic_writer(path: str | os.PathLike[str], mode: str = "w") -> Iterator[io.IOBase]:
    """Write to a temporary file beside ``path`` and rename it into place only on success.

    A crash or Ctrl-C leaves the previous file (if any) untouched and no partial file behind.
    """
    from real2sim.writing import TEMPORARY_SUFFIX, temporary_prefix

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    # .real2sim-<pid>-<random>.tmp: short whatever the target's name (which may be 255
    # characters), never like a user's own .*.tmp, and only swept once <pid> has ended.
    fd, tmp_name = tempfile.mkstemp(
        prefix=temporary_prefix(), suffix=TEMPORARY_SUFFIX, dir=target.parent
    )
    try:
        encoding = None if "b" in mode else "utf-8"
        with os.fdopen(fd, mode, encoding=encoding) as handle:
            yield handle  # type: ignore[misc]
            handle.flush()
            os.fsync(handle.fileno())
        # mkstemp makes owner-only files; give the file the mode a plain open() would.
        os.chmod(tmp_name, 0o666 & ~_UMASK)
        os.replace(tmp_name, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp_name)
        raise


def write_document(document: Mapping[str, Any], path: str | os.PathLike[str]) -> Path:
    """Validate ``document`` and write it atomically to ``path``; returns the path."""
    validate_document(document, source=str(path))
    try:
        with atomic_writer(path) as handle:
            buffer: list[str] = []
            size = 0
            for chunk in _iter_json(dict(document)):
                buffer.append(chunk)
                size += len(chunk)
                if size > 1 << 20:
                    handle.write("".join(buffer))
                    buffer, size = [], 0
            buffer.append("\n")
            handle.write("".join(buffer))
    except (ValueError, RecursionError) as error:
        # NaN, a lone surrogate, a 5000-digit integer or deep nesting: JSON cannot hold it
        # (strict_json would refuse it on reading). The previous file, if any, is intact.
        raise DocumentError(f"{path}: not written: {unwritable(document, error)}.") from None
    return Path(path)


# --------------------------------------------------------------------------- reading


def read_json(path: str | os.PathLike[str]) -> Any:
    """Parse a JSON file strictly (see :mod:`real2sim.strict_json`), turning every way it can
    fail into a DocumentError naming the file."""
    try:
        mode = os.stat(path).st_mode
        if stat.S_ISDIR(mode):
            raise IsADirectoryError(path)
        if not stat.S_ISREG(mode):  # /dev/zero or a pipe: read forever, or opening blocks
            raise DocumentError(
                f"{path}: not a regular file (a device or a pipe?); give a document file."
            )
        with open(path, encoding="utf-8") as handle:
            text = handle.read()
        return strict_loads(text, source=str(path))
    except FileNotFoundError:
        raise DocumentError(f"{path}: no such file. Check the path.") from None
    except IsADirectoryError:
        raise DocumentError(f"{path}: is a directory, expected a JSON document.") from None
    except PermissionError:
        raise DocumentError(f"{path}: permission denied. Check the file's permissions.") from None
    except OSError as error:
        raise DocumentError(
            f"{path}: cannot be read ({error.strerror or type(error).__name__}). Check the path "
            "and the disk."
        ) from None
    except UnicodeDecodeError:
        raise DocumentError(f"{path}: not a text file (not UTF-8), expected JSON.") from None
    except json.JSONDecodeError as error:
        raise DocumentError(
            f"{path}: not valid JSON (line {error.lineno}, column {error.colno}: {error.msg}). "
            "The file may be truncated or not a real2sim document."
        ) from None


SchemaCheck = Callable[[Mapping[str, Any], str], None]
"""A Python check that accepts exactly what a kind's JSON Schema accepts, for documents read
in bulk (a tag run reads one cache entry per image), where jsonschema would cost more than the
work the document saves. It raises DocumentError naming the source and the field."""


def read_document(
    path: str | os.PathLike[str],
    expected: str | Iterable[str] | None = None,
    *,
    schema_check: SchemaCheck | None = None,
) -> dict[str, Any]:
    """Read, check and migrate a document. ``expected`` names the kind(s) the caller accepts;
    ``schema_check``, if given, replaces the JSON Schema validation (see :data:`SchemaCheck`)."""
    document = read_json(path)
    return load_document(document, source=str(path), expected=expected, schema_check=schema_check)


def load_document(
    document: Any,
    source: str = "<document>",
    expected: str | Iterable[str] | None = None,
    *,
    schema_check: SchemaCheck | None = None,
) -> dict[str, Any]:
    """Check and migrate an already parsed document (see :func:`read_document`)."""
    if not isinstance(document, dict):
        raise DocumentError(
            f"{source}: expected a JSON object with a 'format' field, "
            f"found {type(document).__name__}."
        )
    kind = _check_format(document, source)
    if expected is not None:
        wanted = (expected,) if isinstance(expected, str) else tuple(expected)
        if kind not in wanted:
            names = " or ".join(FORMAT_PREFIX + name for name in wanted)
            raise DocumentError(
                f"{source}: field 'format' is {shown(document['format'])}, expected {names}."
            )
    document = _migrate(document, kind, source)
    validate_document(document, source=source, schema_check=schema_check)
    return document


def _check_format(document: Mapping[str, Any], source: str) -> str:
    fmt = document.get("format")
    if fmt is None:
        raise DocumentError(
            f"{source}: field 'format' is missing; this is not a real2sim document."
        )
    if not isinstance(fmt, str) or not fmt.startswith(FORMAT_PREFIX):
        raise DocumentError(
            f"{source}: field 'format' is {shown(fmt)}; real2sim documents have 'real2sim/<kind>'."
        )
    kind = fmt.removeprefix(FORMAT_PREFIX)
    if kind not in CURRENT_VERSIONS:
        known = ", ".join(FORMAT_PREFIX + name for name in CURRENT_VERSIONS)
        raise DocumentError(
            f"{source}: field 'format' is {shown(fmt)}, unknown kind (known: {known})."
        )
    version = document.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise DocumentError(
            f"{source}: field 'version' must be a positive integer, got {shown(version)}."
        )
    current = CURRENT_VERSIONS[kind]
    if version > current:
        raise DocumentError(
            f"{source}: field 'version' is {shown(version)}, newer than this real2sim understands "
            f"({fmt} version {current}, real2sim {__version__}). Upgrade real2sim to read it."
        )
    return kind


def _migrate(document: dict[str, Any], kind: str, source: str) -> dict[str, Any]:
    version = int(document["version"])
    while version < CURRENT_VERSIONS[kind]:
        step = MIGRATIONS.get((kind, version))
        if step is None:
            raise DocumentError(
                f"{source}: field 'version' is {version}; no migration from {kind} version "
                f"{version} exists. Re-create the document with this real2sim."
            )
        document = step(copy.deepcopy(document))
        version += 1
        document["version"] = version
    return document


# --------------------------------------------------------------------------- validation


_SCHEMA_CACHE: dict[str, Any] = {}


def _load_schema(name: str) -> dict[str, Any]:
    if name not in _SCHEMA_CACHE:
        text = resources.files("real2sim").joinpath("schemas", name).read_text(encoding="utf-8")
        _SCHEMA_CACHE[name] = json.loads(text)
    return _SCHEMA_CACHE[name]


def schema_for(kind: str) -> dict[str, Any]:
    """The JSON Schema of ``kind`` at its current version, shipped in ``real2sim/schemas``."""
    return _load_schema(f"{kind}.v{CURRENT_VERSIONS[kind]}.schema.json")


_VALIDATORS: dict[str, Any] = {}


def _validator(kind: str) -> Any:
    """The schema validator of ``kind``, made once (a tag run reads one cache entry per image)."""
    if kind not in _VALIDATORS:
        import jsonschema
        from referencing import Registry, Resource

        common = _load_schema("common.v1.schema.json")
        registry: Registry[Any] = Registry().with_resource(
            common["$id"], Resource.from_contents(common)
        )
        _VALIDATORS[kind] = jsonschema.Draft202012Validator(schema_for(kind), registry=registry)
    return _VALIDATORS[kind]


def _schema_view(kind: str, document: Mapping[str, Any]) -> Mapping[str, Any]:
    """What jsonschema checks. A DOM's episode paths are checked by :func:`check_dom` instead:
    jsonschema would take seconds on a thousand episodes, and the Python check is stricter."""
    if kind == "dom" and isinstance(document.get("episodes"), list):
        view = dict(document)
        view["episodes"] = [
            {**episode, "paths": {}}
            if isinstance(episode, dict) and isinstance(episode.get("paths"), dict)
            else episode
            for episode in document["episodes"]
        ]
        return view
    return document


_SCHEMA_MESSAGE_LIMIT = 300


def _schema_message(error: Any) -> str:
    """jsonschema's message for ``error``, with the fix for an unexpected key, and cut in the
    middle when it quotes a long value (it starts with the value's repr)."""
    if error.validator == "additionalProperties" and isinstance(error.instance, dict):
        allowed = error.schema.get("properties", {})
        unexpected = [key for key in error.instance if key not in allowed]
        return (
            f"unexpected key {shown(unexpected[0], 60)} (allowed: {', '.join(allowed)}); remove it"
        )
    message = str(error.message)
    if len(message) > _SCHEMA_MESSAGE_LIMIT:
        half = _SCHEMA_MESSAGE_LIMIT // 2
        message = message[:half] + "..." + message[-half:]
    return message


def validate_document(
    document: Mapping[str, Any],
    source: str = "<document>",
    *,
    schema_check: SchemaCheck | None = None,
) -> None:
    """Check ``document`` against its schema (or ``schema_check``) and the rules a schema
    cannot state.

    Raises DocumentError naming ``source`` and the first offending field.
    """
    kind = _check_format(document, source)
    if schema_check is not None:
        schema_check(document, source)
    else:
        _check_schema(kind, document, source)
    if "graph" in document:
        check_graph(document["graph"], source, "graph")
    if kind == "dom":
        check_dom_rules(document, source)


def _check_schema(kind: str, document: Mapping[str, Any], source: str) -> None:
    validator = _validator(kind)
    errors = sorted(
        validator.iter_errors(_schema_view(kind, document)),
        key=lambda error: (len(error.absolute_path), list(map(str, error.absolute_path))),
    )
    if errors:
        error = errors[0]
        raise DocumentError(
            f"{source}: field '{field_name(error.absolute_path)}': {_schema_message(error)}."
        )


def check_dom(document: Mapping[str, Any], source: str = "<document>") -> None:
    """Refuse ``document`` unless it is a valid DOM that ``evaluate`` can score: the schema,
    a simple graph, ``graph_sha256`` matching it, episodes numbered 1..E, every path step
    along an edge (or staying). :func:`read_document` with ``expected="dom"`` checks the same.
    """
    kind = _check_format(document, source)
    if kind != "dom":
        raise DocumentError(
            f"{source}: field 'format' is {shown(document['format'])}, expected {FORMAT_PREFIX}dom."
        )
    validate_document(document, source)


def room_names() -> tuple[str, ...]:
    """The room vocabulary the schemas accept (kept here so schemas and code cannot drift)."""
    return ROOMS
