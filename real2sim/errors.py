"""The one exception family of real2sim: each message says what went wrong, where, what to do.

Library code raises these; only the CLI turns them into one red line and an exit status.
"""

from __future__ import annotations

from typing import Any


class Real2SimError(Exception):
    """A problem the user can fix; the CLI prints it as one line and exits with status 1."""

    stages_so_far: list[Any] | None = None
    """Set by ``build`` when a stage fails: the reports (pipeline.StageReport) of the stages
    before it and a "failed" one for it, so the summary table and the earlier stages' warnings
    are still shown."""


class DocumentError(Real2SimError):
    """A document that cannot be read: not JSON, wrong format, newer version, invalid field."""


class GraphError(Real2SimError):
    """A graph that cannot serve the requested work (no rooms a scenario needs, unknown node)."""


class InputError(Real2SimError):
    """A command-line value, habits file or other user input that is not valid."""


class WorkspaceError(Real2SimError):
    """No workspace where one is needed, or an index that cannot be used."""


class PoseError(Real2SimError):
    """Pose recovery could not produce a model; ``build`` goes on without poses unless
    ``--require-poses``."""


class ModelUnavailable(Real2SimError):
    """The detection model cannot be found, downloaded or loaded."""


class StageUnavailable(Real2SimError):
    """A stage that cannot run here was required (--require-tags without a model)."""


class AgentError(Real2SimError):
    """An agent that broke the rules (a move to a node that is not a neighbour, say)."""


class StageNotRun(Real2SimError):
    """A stage that cannot run here and is not required: the pipeline goes on without it.

    ``status`` is "skipped" (nothing to run with: no detector weights) or "failed" (tried:
    no pose model); the message is the warning the user sees.
    """

    def __init__(self, message: str, status: str, detail: str) -> None:
        super().__init__(message)
        self.status = status
        self.detail = detail
