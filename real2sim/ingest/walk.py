"""Listing the photo folder alike everywhere, into the plan: nodes, candidates, rejections."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from real2sim.ingest.names import (
    control_characters,
    inside,
    is_utf8,
    natural_key,
    printable,
    visible,
)
from real2sim.ingest.rejections import Reason, rejection_entry

# Operating-system litter that is not hidden by name; skipped like hidden files.
SYSTEM_FILES = frozenset({"thumbs.db", "ehthumbs.db", "desktop.ini", "__macosx"})


@dataclass(frozen=True)
class Candidate:
    """A file that is meant to be one of the capture's photos."""

    path: str
    """Relative to the photo folder, POSIX separators, spelled as the file system spells it."""
    node: str | None
    absolute: str


@dataclass
class Plan:
    """What discovery found: nodes in order, the files to examine, what it rejected itself."""

    nodes: list[str] = field(default_factory=list)
    folders: dict[str, str] = field(default_factory=dict)
    """node -> its folder, relative to the photo folder (folders layout)."""
    rooms: dict[str, tuple[str | None, str | None]] = field(default_factory=dict)
    candidates: list[Candidate] = field(default_factory=list)
    rejected: list[dict[str, Any]] = field(default_factory=list)
    unlistable: set[str] = field(default_factory=set)
    """Nodes whose folder could not be listed (already rejected as unreadable)."""
    warnings: list[str] = field(default_factory=list)
    skipped: int = 0
    """Hidden, system and ignored entries left out."""


def name_problem(path: str) -> str | None:
    """Why a file or folder name cannot be part of a capture, or None when it can.

    Capture paths are UTF-8 text on one line (the capture schema's path pattern refuses a
    newline), so a name with undecodable bytes or a control character is rejected, not read.
    """
    if not is_utf8(path):
        return "its name is not valid UTF-8 text; rename it"
    found = control_characters(path)
    if found:
        return f"its name holds a control character ({found}); rename it"
    return None


def shown_path(path: str) -> str:
    """``path`` as a rejection records it: valid UTF-8, on one line."""
    return visible(printable(path))


class Walker:
    """Lists folders alike everywhere: natural order; no hidden, system or ignored entries."""

    def __init__(self, photos: str, ignore: Iterable[str], plan: Plan) -> None:
        self.photos = photos
        self.ignore = frozenset(os.path.realpath(path) for path in ignore)
        self.plan = plan

    def relative(self, absolute: str) -> str:
        return Path(os.path.relpath(absolute, self.photos)).as_posix()

    def ignored(self, absolute: str) -> bool:
        """``absolute`` is an ignored path or lies inside one."""
        if not self.ignore:
            return False
        real = os.path.realpath(absolute)
        return any(real == path or inside(real, path) for path in self.ignore)

    def _skips(self, entry: os.DirEntry[str]) -> bool:
        if entry.name.startswith(".") or entry.name.casefold() in SYSTEM_FILES:
            return True
        return bool(self.ignore) and os.path.realpath(entry.path) in self.ignore

    def listing(
        self, directory: str, node: str | None, report: bool = True
    ) -> tuple[list[os.DirEntry[str]], list[os.DirEntry[str]]]:
        """(folders, other entries) of ``directory``; ``report`` records rejections."""
        try:
            with os.scandir(directory) as scan:
                entries = list(scan)
        except OSError as error:
            if report:
                if node is not None and self.plan.folders.get(node) == self.relative(directory):
                    self.plan.unlistable.add(node)
                self.plan.rejected.append(
                    rejection_entry(
                        self.relative(directory),
                        node,
                        Reason.UNREADABLE,
                        f"cannot list the folder: {error.strerror or error}",
                    )
                )
            return [], []
        folders: list[os.DirEntry[str]] = []
        files: list[os.DirEntry[str]] = []
        for entry in sorted(entries, key=lambda entry: natural_key(entry.name)):
            if self._skips(entry):
                self.plan.skipped += report
                continue
            problem = name_problem(entry.name)
            if problem is not None:
                if report:
                    self.plan.rejected.append(
                        rejection_entry(
                            shown_path(self.relative(entry.path)), node, Reason.UNREADABLE, problem
                        )
                    )
                continue
            try:
                is_folder = entry.is_dir()  # follows links to folders
            except OSError:
                is_folder = False
            (folders if is_folder else files).append(entry)
        return folders, files

    def files_under(
        self, directory: str, node: str | None, report: bool = True
    ) -> Iterator[Candidate]:
        """Every file below ``directory``, depth first in natural order."""
        yield from self._files_under(directory, node, report, set())

    def _files_under(
        self, directory: str, node: str | None, report: bool, visited: set[str]
    ) -> Iterator[Candidate]:
        real = os.path.realpath(directory)
        if real in visited:  # a link back up the tree: follow each folder once
            return
        visited.add(real)
        folders, files = self.listing(directory, node, report)
        for entry in files:
            yield Candidate(self.relative(entry.path), node, entry.path)
        for entry in folders:
            yield from self._files_under(entry.path, node, report, visited)
