"""``gnss-ins baseline``: the complementary filter and dead reckoning of a drive."""

from __future__ import annotations

import argparse
from pathlib import Path

from gnss_ins.commands.options import (
    SubParsers,
    add_calib_options,
    add_figure_options,
    add_gps_outage_option,
    add_quiet_option,
    add_read_options,
    figure_settings,
    progress_of,
    topics,
)


def add_parser(sub: SubParsers) -> None:
    """Its ``--config`` is a baseline TOML file (configs/baseline.toml): [read], [stationary],
    [calib] and the baseline's own sections."""
    p = sub.add_parser(
        "baseline",
        help="complementary filter and dead reckoning of a drive",
        description="The course lab's pipeline done carefully: magnetometer calibration, "
        "complementary heading, forward velocity, dead reckoning, x_c; writes a run folder "
        "with trajectory.csv, summary.json and report.html.",
    )
    p.add_argument(
        "files",
        nargs="+",
        type=Path,
        metavar="DRIVE_FILE",
        help="the drive (IMU and GPS may be in different files)",
    )
    add_calib_options(
        p, "calibrate from these circles files first (default: from the drive itself)"
    )
    p.add_argument(
        "-o", "--output", type=Path, required=True, metavar="RUN_FOLDER", help="the run folder"
    )
    add_gps_outage_option(p)
    p.add_argument("--overwrite", action="store_true", help="replace a previous run's outputs")
    add_read_options(p)
    add_figure_options(p)
    add_quiet_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gnss_ins.runs.baseline import run_baseline

    result = run_baseline(
        args.files,
        args.output,
        calib=args.calib,
        calib_from=args.calib_from or (),
        config=args.config,
        gps_outages=args.gps_outage,
        msg_dirs=args.msg_dir,
        topics=topics(args),
        time_order=args.time_order,
        overwrite=args.overwrite,
        figures=figure_settings(args),
        progress=progress_of(args),
    )
    print(result.text())
    return 0
