"""The record of every LGX decision, written beside the results with ``--trajectories``.

A JSON-lines file, ``<results stem>.<agent>.transcript.jsonl``: the first line says what it is
(``format`` real2sim/llm-transcript, ``version``, the agent, the model, the prompt templates),
then one line per decision in the order they were taken::

    {"graph": "3f2a9c1d0b7e", "scenario": "routine", "start": "n7", "episode": 1, "t": 1,
     "node": "n7", "objects": {"n3": ["sink", "toilet"], "n8": ["oven"]},
     "memory_lines": 0, "user": "Which object from [oven, sink, toilet] ...",
     "answer": "Sink.", "rule": "matched", "object": "sink", "move": "n3"}

``memory_lines`` is how many memory lines TAP's system prompt held: they are the ``objects`` /
``object`` pairs of the decisions just before, within the trial, so the whole prompt is known
without repeating it on every line. Whether an answer came from the cache is not recorded, so
a re-run from the cache writes the same bytes. The file is written as ``.partial`` while the
run goes and renamed when it ends (:meth:`Transcript.close`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TextIO

from real2sim.errors import InputError
from real2sim.evaluate.llm import prompts
from real2sim.strict_json import cut

TRANSCRIPT_FORMAT = "real2sim/llm-transcript"
TRANSCRIPT_VERSION = 1
TRANSCRIPT_SUFFIX = ".transcript.jsonl"
PARTIAL_SUFFIX = ".partial"


def transcript_path(results: Path, agent: str) -> Path:
    """Where ``agent``'s transcript of the run writing ``results`` goes."""
    name = results.name
    for suffix in (".results.json", ".json"):
        if name.endswith(suffix) and len(name) > len(suffix):
            name = name[: -len(suffix)]
            break
    return results.parent / f"{name}.{agent}{TRANSCRIPT_SUFFIX}"


def header(agent: str, model: str) -> dict[str, Any]:
    return {
        "format": TRANSCRIPT_FORMAT,
        "version": TRANSCRIPT_VERSION,
        "agent": agent,
        "model": model,
        "templates": {
            "system": prompts.SYSTEM_PROMPT,
            "user": prompts.USER_TEMPLATE,
            "memory_header": prompts.MEMORY_HEADER,
            "memory_line": prompts.MEMORY_LINE,
            "object_list": prompts.OBJECT_LIST,
        },
    }


class Transcript:
    """One agent's transcript file, opened at its first decision."""

    def __init__(self, path: Path, agent: str, model: str) -> None:
        self.path = path
        self.partial = path.with_name(path.name + PARTIAL_SUFFIX)
        self._header = header(agent, model)
        self._file: TextIO | None = None
        self.lines = 0

    def write(self, record: Mapping[str, Any]) -> None:
        if self._file is None:
            try:
                self.partial.parent.mkdir(parents=True, exist_ok=True)
                self._file = self.partial.open("w", encoding="utf-8", newline="\n")
            except OSError as error:
                raise InputError(
                    f"{cut(str(self.partial))}: cannot write the transcript ({error.strerror}); "
                    "give another --output folder."
                ) from None
            _write_line(self._file, self._header)
        _write_line(self._file, record)
        self.lines += 1

    def close(self) -> Path | None:
        """Finish the file and move it into place; the path, or None if nothing was written."""
        if self._file is None:
            return None
        self._file.close()
        self._file = None
        self.partial.replace(self.path)
        return self.path


def _write_line(file: TextIO, record: Mapping[str, Any]) -> None:
    file.write(json.dumps(record, ensure_ascii=False, separators=(",", ":")) + "\n")
