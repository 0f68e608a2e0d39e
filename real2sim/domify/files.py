"""Domify on files: which argument names a file, the default DOM file name, file in, file out."""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.domify.config import DomifyConfig
from real2sim.domify.generate import DomResult, run
from real2sim.domify.limits import check_counts

# Characters a default DOM file name keeps from the graph's name. Not imaging.slug: its ASCII-only
# class would rename graphs with non-ASCII names ("Küche") and so change existing DOMs' names.
_UNSAFE_IN_FILE_NAMES = re.compile(r"[^\w.-]+")


def file_argument(argument: str | None) -> Path | None:
    """The document file a GRAPH (or FILE) argument names, or None when it names a workspace
    revision ("head", "r0002"): an existing path, or any name ending in .json, so that a
    mistyped file is reported as a missing file rather than as an unknown revision. A revision
    name means the revision even when a file of that name is here (write ./head for the file):
    see :func:`revision_name_shadows_a_file` for the warning."""
    from real2sim.workspace import is_revision_name

    if argument is None or is_revision_name(argument):
        return None
    if Path(argument).exists() or argument.endswith(".json"):
        return Path(argument)
    return None


def revision_name_shadows_a_file(argument: str | None) -> str | None:
    """The warning for a revision name that is also a file here, else None."""
    from real2sim.workspace import is_revision_name

    if argument is not None and is_revision_name(argument) and Path(argument).exists():
        return (
            f"{argument!r} is read as the workspace revision; a file of that name is here too "
            f"(write ./{argument} to use the file)."
        )
    return None


def default_output(source: Mapping[str, Any], path: Path, scenario: str) -> Path:
    """``./<graph name>.<scenario>.dom.json``: where a DOM made from the file ``path`` goes when
    no output is given (the graph's name, else the file's first dotted part)."""
    name = str(source["graph"]["graph"].get("name") or path.name.split(".")[0])
    safe_name = _UNSAFE_IN_FILE_NAMES.sub("_", name).strip("._") or "graph"
    return Path(f"{safe_name}.{scenario}.dom.json")


def run_file(
    config: DomifyConfig,
    path: Path,
    output: Path | None = None,
    extra_inputs: Iterable[Mapping[str, Any]] = (),
) -> tuple[Path, DomResult]:
    """Domify the scene graph (or DOM) in the file ``path`` and write the DOM to ``output``
    (default :func:`default_output`); returns the file written and the result."""
    check_counts(config.steps, config.episodes)  # before reading a possibly large file
    source = documents.read_document(path, expected=("scene-graph", "dom"))
    inputs = [documents.file_input(path, documents.kind_of(source)), *extra_inputs]
    result = run(config, source, inputs)
    target = output or default_output(source, path, result.document["params"]["scenario"])
    documents.write_document(result.document, target)
    return target, result
