"""``gnss-ins smooth``: batch-optimise a drive in one GTSAM factor graph."""

from __future__ import annotations

import argparse
from pathlib import Path

from gnss_ins.commands.options import (
    SubParsers,
    add_gps_outage_option,
    add_read_options,
    read_config,
    topics,
)
from gnss_ins.progress import Progress
from gnss_ins.smoother.config import TRAJECTORY_RATE_HZ


def add_parser(sub: SubParsers) -> None:
    p = sub.add_parser("smooth", help="batch-optimize a drive in one GTSAM factor graph")
    p.add_argument("files", nargs="+", type=Path, metavar="DRIVE_FILE")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUT", help="run folder")
    p.add_argument("--smoother-config", type=Path, metavar="F", help="smoother TOML file")
    cal = p.add_mutually_exclusive_group()
    cal.add_argument("--calib", type=Path, help="calib.json from gnss-ins calibrate")
    cal.add_argument(
        "--calib-from",
        type=Path,
        nargs="+",
        default=[],
        metavar="CIRCLES_FILE",
        help="calibrate the magnetometer from these circles files first",
    )
    p.add_argument(
        "--no-baseline",
        action="store_true",
        help="do not run the complementary baseline for comparison",
    )
    add_gps_outage_option(p)
    p.add_argument(
        "--truth", type=Path, help="truth.csv of a simulated drive: also write eval.json"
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
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty run folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    add_read_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gnss_ins.fixes import parse_outage
    from gnss_ins.smoother.run import run_smooth

    res = run_smooth(
        args.files,
        args.output,
        config=args.smoother_config,
        read_cfg=read_config(args),
        msg_dirs=args.msg_dir,
        topics=topics(args),
        calib=args.calib,
        calib_from=args.calib_from,
        outages=[(o.start_s, o.duration_s) for o in map(parse_outage, args.gps_outage)],
        truth=args.truth,
        baseline=not args.no_baseline,
        overwrite=args.overwrite,
        rate_hz=args.rate,
        progress=Progress(quiet=args.quiet),
    )
    s = res.summary
    print(
        f"smoothed {s['states']} states in {s['iterations']} iterations ({s['stop_reason']}); "
        f"x_c {s['x_c_m']:.3f} ± "
        f"{s['x_c_sigma_m']:.3f} m, GNSS latency {s['gnss_latency_s']:.3f} s, antenna arm "
        f"{[round(v, 2) for v in s['gnss_antenna_lever_arm_m']]} m"
    )
    for warning in s.get("warnings", []):
        print(f"warning: {warning}")
    if "eval" in s:
        ev = s["eval"]
        print(
            f"against truth: horizontal RMSE {ev['horizontal']['rmse_m']:.2f} m, heading RMSE "
            f"{ev['heading_rmse_deg']:.2f}°"
        )
    print(f"run folder: {args.output}")
    return 0
