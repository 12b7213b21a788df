"""``gnss-ins simulate``: a drive with known truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from gnss_ins.commands.options import SubParsers, add_quiet_option, progress_of


def add_parser(sub: SubParsers) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a drive with known truth",
        description="Simulate a car drive with a VN-100-like IMU and a GNSS puck, errors "
        "and all, and write it as a bag with its truth.",
    )
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="SIM_FOLDER",
        help="output folder: drive.bag, truth.csv, truth.json, config.toml",
    )
    p.add_argument(
        "--scenario",
        choices=("circles", "city", "hills", "mounted"),
        help="built-in scenario (configs/sim/NAME.toml; default: circles)",
    )
    p.add_argument("--config", type=Path, metavar="TOML", help="simulator TOML (over --scenario)")
    p.add_argument(
        "--duration", type=float, metavar="S", help="drive length, s (default: the scenario's)"
    )
    p.add_argument(
        "--seed",
        type=int,
        metavar="SEED",
        help="random seed of the layout and every error (default: the scenario's)",
    )
    p.add_argument(
        "--format", choices=("ros1", "mcap", "sqlite3"), default="ros1", help="bag format"
    )
    p.add_argument(
        "--noiseless",
        action="store_true",
        help="no random errors, biases or outliers (distortions and latency kept)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty output folder")
    add_quiet_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gnss_ins.runs.simulate import simulate_command

    summary = simulate_command(
        args.output,
        scenario=args.scenario,
        config=args.config,
        duration_s=args.duration,
        seed=args.seed,
        fmt=args.format,
        noiseless=args.noiseless,
        overwrite=args.overwrite,
        progress=progress_of(args),
    )
    print(summary)
    return 0
