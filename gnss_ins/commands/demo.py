"""``gnss-ins demo``: simulate drives and run the whole tool on them."""

from __future__ import annotations

import argparse
from pathlib import Path

from gnss_ins.commands.options import SubParsers, add_quiet_option, progress_of


def add_parser(sub: SubParsers) -> None:
    p = sub.add_parser(
        "demo",
        help="simulate drives and run the tool on them",
        description="Simulate a circles and a city drive, calibrate, smooth with a GPS "
        "outage and the baseline beside, evaluate both against the truth.",
    )
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="DEMO_FOLDER",
        help="empty or new folder for the outputs (default: gnss-ins-demo here)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace a previous demo's folder")
    add_quiet_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gnss_ins.runs.demo import run_demo

    print(run_demo(args.output, overwrite=args.overwrite, progress=progress_of(args)))
    return 0
