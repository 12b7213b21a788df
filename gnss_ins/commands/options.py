"""Options shared by several commands: reading (config, ``--msg-dir``, topics, time order).

A leaf module: it imports the config and nothing of the commands, so every command module
(and :mod:`drivers.cli`) can use it without an import cycle.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import TypeAlias

from gnss_ins.config import Config, load_config

ROLES = ("imu", "mag", "gps")

# the object add_subparsers() returns (generic only for the type checker)
SubParsers: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"


def add_msg_dir_option(p: argparse.ArgumentParser) -> None:
    """``--msg-dir DIR`` (repeatable), shared by every command that reads bags."""
    p.add_argument(
        "--msg-dir",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="folder with <pkg>/msg/*.msg for ROS2 sqlite3 bags (repeatable)",
    )


def add_gps_outage_option(p: argparse.ArgumentParser) -> None:
    """``--gps-outage START_S:DURATION_S`` (repeatable): one meaning and one text everywhere."""
    from gnss_ins.fixes import OUTAGE_HELP

    p.add_argument(
        "--gps-outage", action="append", default=[], metavar="START_S:DURATION_S", help=OUTAGE_HELP
    )


def add_read_options(p: argparse.ArgumentParser) -> None:
    """``--config``, ``--msg-dir``, ``--imu/mag/gps-topic`` and ``--time-order``."""
    p.add_argument("--config", type=Path, help="TOML config file (default: built-in defaults)")
    add_msg_dir_option(p)
    for role in ROLES:
        p.add_argument(
            f"--{role}-topic",
            metavar="TOPIC",
            help=f"use this topic for the {role} stream when several qualify",
        )
    p.add_argument(
        "--time-order",
        choices=("error", "sort"),
        help="backwards time stamps: fail (default) or sort them (counted)",
    )


def read_config(args: argparse.Namespace) -> Config:
    """The reader config of ``--config`` with ``--time-order`` applied."""
    cfg = load_config(args.config)
    if args.time_order:
        cfg = dataclasses.replace(
            cfg, read=dataclasses.replace(cfg.read, time_order=args.time_order)
        )
    return cfg


def topics(args: argparse.Namespace) -> dict[str, str]:
    """The ``--<role>-topic`` choices given, by role."""
    return {r: t for r in ROLES if (t := getattr(args, f"{r}_topic"))}
