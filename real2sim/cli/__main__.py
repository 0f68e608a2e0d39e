"""``python -m real2sim.cli`` runs the command line, as ``python -m real2sim`` does."""

from real2sim.cli import main

main()
