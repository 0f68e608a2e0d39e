"""Finished score blocks of an evaluation, kept on disk as they finish, so that an interrupted
run resumes where it stopped (the policies it trained are kept in policies/ already).

One ``real2sim/evaluate-block`` document per (graph, scenario) block, named by the block's key
(:func:`real2sim.evaluate.work_plan.block_key`). A damaged or foreign file is a miss: the
block is scored again. :meth:`BlockStore.clear` removes the blocks once the results document
that holds them is written.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from real2sim import documents
from real2sim.errors import DocumentError

BLOCK_KIND = "evaluate-block"
SUFFIX = ".block.json"


class BlockStore:
    """The blocks of one run's output, in ``directory`` (made when the first block is kept)."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.kept: list[Path] = []
        """The block files this run read or wrote (what :meth:`clear` removes)."""

    def _path(self, key: str) -> Path:
        return self.directory / f"{key}{SUFFIX}"

    def get(self, key: str) -> dict[str, Any] | None:
        """The block stored under ``key``, or None (missing, damaged, another format)."""
        path = self._path(key)
        if not path.is_file():
            return None
        try:
            document = documents.read_document(path, expected=BLOCK_KIND)
        except (DocumentError, OSError):
            return None
        if document.get("key") != key:
            return None
        self.kept.append(path)
        return document

    def put(self, key: str, block: Mapping[str, Any]) -> None:
        """Keep ``block`` (records, timing, agent_seconds) under ``key``, atomically."""
        document = documents.new_document(
            BLOCK_KIND,
            params={},
            producer_info=documents.producer(),
            key=key,
            records=list(block["records"]),
            timing=dict(block["timing"]),
            agent_seconds=dict(block["agent_seconds"]),
        )
        self.directory.mkdir(parents=True, exist_ok=True)
        path = documents.write_document(document, self._path(key))
        self.kept.append(path)

    def clear(self) -> None:
        """Remove the blocks of this run (the results document holds them now)."""
        for path in self.kept:
            path.unlink(missing_ok=True)
        self.kept = []
        with contextlib.suppress(OSError):  # only when nothing else is left in it
            self.directory.rmdir()
