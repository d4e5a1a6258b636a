"""Subcommands beyond bench: train, eval (added as their issues land)."""

from __future__ import annotations


def add_all(sub) -> None:
    """Register every subcommand on the argparse sub-parser collection."""
