"""The command line: parse arguments into a stage's config, call the stage, show the result.

Nothing heavy is imported at module level, so ``real2sim --help`` starts fast; every command
imports its stage inside the function. Importing a command module registers its commands on
:data:`app`, and ``--help`` lists them in the order they were registered: hence the fixed
order of the imports below (the pipeline, evaluate, then the document commands).
"""

from real2sim.cli.app import app, command, main, reports_errors

# isort: split
from real2sim.cli import pipeline  # noqa: F401  (registers ingest ... domify)

# isort: split
from real2sim.cli import render  # noqa: F401  (registers render)

# isort: split
from real2sim.cli import rooms  # noqa: F401  (registers rooms, rooms set/unset/accept)

# isort: split
from real2sim.cli import evaluate  # noqa: F401  (registers evaluate)

# isort: split
from real2sim.cli import documents  # noqa: F401  (registers log ... show)

__all__ = ["app", "command", "main", "reports_errors"]
