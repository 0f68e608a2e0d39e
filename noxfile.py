"""Developer sessions: `nox -s tests`, `nox -s lint`, `nox -s bench`."""

from __future__ import annotations

import nox

nox.options.sessions = ["lint", "tests"]
nox.options.default_venv_backend = "venv"


@nox.session
def tests(session: nox.Session) -> None:
    """The test suite: real model, real photos, real pycolmap (../shared beside the repo)."""
    # The optional extras too (the LLM agents, lgx-embed, Ray, MP4), so their tests run here
    # instead of skipping.
    session.install("-e", ".[test,llm,embed,ray,mp4]")
    session.run("pytest", *session.posargs)


@nox.session
def lint(session: nox.Session) -> None:
    """ruff (lint + format check) and mypy on the package."""
    session.install("-e", ".[dev]")
    session.run("ruff", "check", "real2sim", "tests", "benchmarks", "noxfile.py")
    session.run("ruff", "format", "--check", "real2sim", "tests", "benchmarks", "noxfile.py")
    session.run("mypy")


@nox.session
def bench(session: nox.Session) -> None:
    """The benchmarks; each prints the figures it measured."""
    session.install("-e", ".[test]")
    session.run("python", "benchmarks/run_all.py", *session.posargs)
