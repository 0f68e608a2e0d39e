"""The ``real2sim`` Typer app: its global options (-v, -q, --version) and the error wrapper that
turns every real2sim error into one red line and an exit status."""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import Annotated, Any, TypeVar

import typer

from real2sim import __version__
from real2sim.console import console, error, verbosity
from real2sim.errors import Real2SimError

app = typer.Typer(
    name="real2sim",
    help=(
        "Turn photos of a real place into a [bold]Dynamic Object Map[/] (DOM): a topological "
        "graph whose portable objects move the way people move them."
    ),
    rich_markup_mode="rich",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

F = TypeVar("F", bound=Callable[..., Any])


def reports_errors(function: F) -> F:
    """Turn real2sim errors into one red line and exit status 1 (a traceback only with -v)."""

    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return function(*args, **kwargs)
        except Real2SimError as problem:
            if verbosity.level >= 1:
                console.print_exception()
            error(str(problem))
            raise typer.Exit(code=1) from None
        except KeyboardInterrupt:
            error("interrupted; files already written are complete, nothing was half-written.")
            raise typer.Exit(code=130) from None
        except (typer.Exit, typer.Abort, SystemExit):
            raise
        except MemoryError:
            # A fixed message: formatting the exception may need the memory that ran out.
            error(
                "out of memory. The run asked for more than this machine has; use smaller "
                "counts (--steps, --episodes, fewer objects or images) or a bigger machine."
            )
            raise typer.Exit(code=1) from None
        except Exception as problem:  # a bug, not bad input: still one line unless -v
            if verbosity.level >= 1:
                console.print_exception()
            error(
                f"internal error ({type(problem).__name__}: {problem}). This is a bug in "
                "real2sim; rerun with -v for the traceback and report it."
            )
            raise typer.Exit(code=1) from None

    return wrapper  # type: ignore[return-value]


def command(panel: str, name: str | None = None) -> Callable[[F], F]:
    """Register a function as the command ``name`` (default: the function's name) under the
    ``--help`` panel ``panel``, wearing :func:`reports_errors`."""

    def register(function: F) -> F:
        return app.command(name, rich_help_panel=panel)(reports_errors(function))

    return register


def _version(value: bool) -> None:
    if value:
        typer.echo(f"real2sim {__version__}")
        raise typer.Exit()


@app.callback()
def main_options(
    verbose: Annotated[
        int, typer.Option("--verbose", "-v", count=True, help="More detail; tracebacks on errors.")
    ] = 0,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Only errors.")] = False,
    no_wait: Annotated[
        bool,
        typer.Option(
            "--no-wait",
            help="If another real2sim run is writing the workspace, fail at once instead of "
            "waiting for it (also $REAL2SIM_NO_WAIT=1).",
        ),
    ] = False,
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version."),
    ] = False,
) -> None:
    verbosity.level = -1 if quiet else verbose
    if no_wait:  # read where the lock is taken (real2sim.writing), whichever command runs
        os.environ["REAL2SIM_NO_WAIT"] = "1"


def main() -> None:
    """The console-script entry point."""
    app()
