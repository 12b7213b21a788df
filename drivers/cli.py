"""Parsers of the driver commands (``record``), added to ``gnss-ins`` by gnss_ins.cli."""

from __future__ import annotations

import argparse


def add_parsers(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the driver subcommands to the ``gnss-ins`` parser (being written: issue 3)."""
