"""Options shared by several commands: reading (config, ``--msg-dir``, topics, time order),
``--quiet``, the figure settings, and the help formatter that shows every default.

A leaf module: it imports the config and nothing of the commands, so every command module
(and :mod:`drivers.cli`) can use it without an import cycle.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import TypeAlias

from gnss_ins.config.common import Config, load_config
from gnss_ins.progress import Progress
from gnss_ins.report.settings import DEFAULT_DPI, FIGURE_FORMATS, FigureSettings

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


def add_calib_options(p: argparse.ArgumentParser, calib_from_help: str) -> None:
    """``--calib CALIB_JSON`` or ``--calib-from CIRCLES_FILE...`` (one of them)."""
    cal = p.add_mutually_exclusive_group()
    cal.add_argument(
        "--calib", type=Path, metavar="CALIB_JSON", help="calib.json from gnss-ins calibrate"
    )
    cal.add_argument(
        "--calib-from",
        type=Path,
        nargs="+",
        default=[],
        metavar="CIRCLES_FILE",
        help=calib_from_help,
    )


def add_read_options(
    p: argparse.ArgumentParser,
    config_help: str = "TOML config file (default: built-in defaults)",
) -> None:
    """``--config`` (the command's one config file), ``--msg-dir``, ``--imu/mag/gps-topic``
    and ``--time-order``."""
    p.add_argument("--config", type=Path, metavar="TOML", help=config_help)
    add_msg_dir_option(p)
    for role in ROLES:
        p.add_argument(
            f"--{role}-topic",
            metavar="TOPIC",
            help=f"use this topic for the {role} stream when several qualify; FILE:TOPIC "
            "when two files hold the same topic (default: detected)",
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


def add_quiet_option(p: argparse.ArgumentParser) -> None:
    """``--quiet``: no progress lines on stderr (the result on stdout stays)."""
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def progress_of(args: argparse.Namespace) -> Progress:
    """The command's progress lines on stderr, silent with ``--quiet``."""
    return Progress(quiet=args.quiet)


def add_figure_options(p: argparse.ArgumentParser) -> None:
    """``--figure-format`` and ``--figure-dpi``: how the run folder's figures are written."""
    p.add_argument(
        "--figure-format",
        choices=FIGURE_FORMATS,
        default="png",
        help="figure files: png, svg, or pdf (with a PNG copy for report.html)",
    )
    p.add_argument(
        "--figure-dpi",
        type=int,
        default=DEFAULT_DPI,
        metavar="DPI",
        help="resolution of the figure files (PNG; the raster parts of svg/pdf) and of the "
        "lines' thinning; 300 for print (the report page always shows 100-DPI PNGs)",
    )


def figure_settings(args: argparse.Namespace) -> FigureSettings:
    """The :class:`FigureSettings` of ``--figure-format`` and ``--figure-dpi``."""
    return FigureSettings(dpi=args.figure_dpi, fmt=args.figure_format)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's default in its help, unless it has none worth saying (None, False,
    an empty list) or the help already names it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "%(default)" in text or "default" in text:
            return text
        if action.default in (None, False, [], argparse.SUPPRESS) or not action.option_strings:
            return text
        return text + " (default: %(default)s)"
