"""``gnss-ins smooth``: batch-optimise a drive in one GTSAM factor graph."""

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
from gnss_ins.config.smoother import TRAJECTORY_RATE_HZ


def add_parser(sub: SubParsers) -> None:
    """Its one ``--config`` holds the smoother's, the reader's and the baseline's sections
    (configs/smoother.toml; configs/baseline.toml is valid too)."""
    p = sub.add_parser(
        "smooth",
        help="batch-optimize a drive in one GTSAM factor graph",
        description="Smooth the whole drive in one factor graph (IMU, GNSS with lever arm "
        "and latency, non-holonomic, magnetometer, zero velocity), estimating the "
        "calibration with it; the baseline runs on the same data for comparison. Writes a "
        "run folder with trajectory.csv, summary.json and report.html.",
    )
    p.add_argument(
        "files",
        nargs="+",
        type=Path,
        metavar="DRIVE_FILE",
        help="the drive (IMU and GPS may be in different files)",
    )
    p.add_argument(
        "-o", "--output", type=Path, required=True, metavar="RUN_FOLDER", help="the run folder"
    )
    add_calib_options(p, "calibrate the magnetometer from these circles files first")
    p.add_argument(
        "--no-baseline",
        action="store_true",
        help="do not run the complementary baseline for comparison",
    )
    add_gps_outage_option(p)
    p.add_argument(
        "--truth",
        type=Path,
        metavar="TRUTH_CSV",
        help="truth.csv of a simulated drive: also write eval.json",
    )
    p.add_argument(
        "--rate",
        type=float,
        default=TRAJECTORY_RATE_HZ,
        metavar="HZ",
        help="rows per second of trajectory.csv: between the 1 Hz states from the IMU "
        f"(default {TRAJECTORY_RATE_HZ:g}; 40 for the VN-100's every sample); states.csv "
        "keeps the states",
    )
    p.add_argument(
        "--noise",
        choices=("config", "auto"),
        help="config: every σ as the config gives it; auto: scale each factor group's σ "
        "(IMU, non-holonomic, magnetometer, GNSS) by variance components estimated in the "
        "solve, the residuals' time correlation accounted for (default: the config's "
        "[noise] mode, auto)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty run folder")
    add_read_options(p)
    add_figure_options(p)
    add_quiet_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gnss_ins.fixes import parse_outage
    from gnss_ins.runs.smooth import run_smooth

    res = run_smooth(
        args.files,
        args.output,
        config=args.config,
        time_order=args.time_order,
        noise=args.noise,
        msg_dirs=args.msg_dir,
        topics=topics(args),
        calib=args.calib,
        calib_from=args.calib_from,
        outages=[(o.start_s, o.duration_s) for o in map(parse_outage, args.gps_outage)],
        truth=args.truth,
        baseline=not args.no_baseline,
        overwrite=args.overwrite,
        rate_hz=args.rate,
        figures=figure_settings(args),
        progress=progress_of(args),
    )
    print(res.text())
    return 0
