"""``gnss-ins calibrate``: magnetometer hard / soft iron from a circles drive."""

from __future__ import annotations

import argparse
from pathlib import Path

from gnss_ins.commands.options import (
    SubParsers,
    add_figure_options,
    add_quiet_option,
    add_read_options,
    figure_settings,
    progress_of,
    topics,
)


def add_parser(sub: SubParsers) -> None:
    """Its ``--config`` holds ``[read]``, ``[stationary]`` and ``[calib]``."""
    p = sub.add_parser(
        "calibrate",
        help="magnetometer hard / soft iron from a circles drive",
        description="Fit the magnetometer's hard and soft iron on a drive in circles and "
        "write calib.json for baseline and smooth (--calib).",
    )
    p.add_argument(
        "files",
        nargs="+",
        type=Path,
        metavar="CIRCLES_FILE",
        help="the circles drive (IMU and GPS may be in different files)",
    )
    p.add_argument(
        "-o", "--output", type=Path, required=True, metavar="CALIB_JSON", help="calib.json to write"
    )
    p.add_argument("--plots", type=Path, metavar="DIR", help="write the calibration figure here")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    add_read_options(p)
    add_figure_options(p)
    add_quiet_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gnss_ins.runs.calibrate import run_calibrate

    result = run_calibrate(
        args.files,
        args.output,
        plots_dir=args.plots,
        config=args.config,
        msg_dirs=args.msg_dir,
        topics=topics(args),
        time_order=args.time_order,
        overwrite=args.overwrite,
        figures=figure_settings(args),
        progress=progress_of(args),
    )
    print(result.summary())
    return 0
