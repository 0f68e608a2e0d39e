"""The one rich console (stderr, so stdout stays pipeable) and the verbosity the CLI sets."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from rich.console import Console
from rich.markup import escape

if TYPE_CHECKING:
    from real2sim.pipeline import Progress


@dataclass
class Verbosity:
    level: int = 0
    """-1 quiet (errors only), 0 normal, 1+ verbose (tracebacks, details)."""


verbosity = Verbosity()
console = Console(stderr=True, highlight=False)


def info(message: str) -> None:
    if verbosity.level >= 0:
        console.print(message)


def warn(message: str) -> None:
    if verbosity.level >= 0:
        console.print(f"[yellow]warning:[/] {escape(message)}", soft_wrap=True)


def detail(message: str) -> None:
    if verbosity.level >= 1:
        console.print(f"[dim]{escape(message)}[/]")


def error(message: str) -> None:
    console.print(f"[bold red]error:[/] {escape(message)}", soft_wrap=True)


class ImageProgress:
    """A rich progress bar fed by a stage's ``progress(done, total)`` callback.

    Quiet mode and non-terminals get no bar (rich hides it), so logs stay clean.
    """

    def __init__(self, description: str = "images") -> None:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=console,
            transient=True,
            disable=verbosity.level < 0,
        )
        self._description = description
        self._task: Any = None

    def __enter__(self) -> ImageProgress:
        self._progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._progress.stop()

    def __call__(self, done: int, total: int) -> None:
        if self._task is None:
            self._task = self._progress.add_task(self._description, total=None)
        self._progress.update(self._task, completed=done, total=total)

    def describe(self, text: str) -> None:
        """Relabel the bar (a stage moving to its next phase) and restart its count."""
        if self._task is None:
            self._task = self._progress.add_task(text, total=None)
        self._progress.update(self._task, description=text, completed=0, total=None)

    def stage(self, description: str) -> Progress:
        """A callback that drives a bar of its own, for one stage of a longer run."""
        task = self._progress.add_task(description, total=None)

        def update(done: int, total: int) -> None:
            self._progress.update(task, completed=done, total=total)

        return update
