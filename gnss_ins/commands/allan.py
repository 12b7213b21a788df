"""``gnss-ins allan``: the IMU noise model from recordings at rest (Allan deviation)."""

from __future__ import annotations

import argparse
from pathlib import Path

from gnss_ins.commands.options import (
    SubParsers,
    add_quiet_option,
    add_read_options,
    progress_of,
    read_config,
    topics,
)


def add_parser(sub: SubParsers) -> None:
    p = sub.add_parser(
        "allan",
        help="IMU noise densities and bias walks from recordings at rest (Allan deviation)",
        description=(
            "Overlapping Allan deviation of each gyro and accelerometer axis; fits white "
            "noise, bias instability and bias walk where the recordings are long enough, and "
            "writes the [imu] section of the smoother config. 1-2 h at rest shows the bias walk."
        ),
    )
    p.add_argument(
        "files",
        nargs="*",
        type=Path,
        metavar="STATIONARY_FILE",
        help="recordings made at rest (each read whole)",
    )
    p.add_argument(
        "--stationary-from",
        action="append",
        default=[],
        type=Path,
        metavar="DRIVE_FILE",
        help="also use the rest intervals of this drive (repeatable)",
    )
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="NOISE_TOML",
        help="imu_noise.toml to write",
    )
    p.add_argument(
        "--plots", type=Path, metavar="DIR", help="write the figures, allan.json, report.html"
    )
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    add_quiet_option(p)
    add_read_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gnss_ins.runs.allan import run_allan

    res = run_allan(
        args.files,
        args.output,
        stationary_from=args.stationary_from,
        plots_dir=args.plots,
        cfg=read_config(args),
        msg_dirs=args.msg_dir,
        topics=topics(args),
        overwrite=args.overwrite,
        progress=progress_of(args),
    )
    print(res.text())
    return 0
