"""`python -m budget` runs the command line."""

from budget.cli import run

raise SystemExit(run())
