"""``gnss-ins demo``: simulate drives and run the whole tool on them."""

from __future__ import annotations

import argparse
from pathlib import Path

from gnss_ins.commands.options import SubParsers


def add_parser(sub: SubParsers) -> None:
    p = sub.add_parser("demo", help="simulate drives and run the tool on them")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="DIR",
        help="empty or new folder for the outputs (default: gnss-ins-demo here)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace a previous demo's folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gnss_ins.demo import run_demo

    print(run_demo(args.output, overwrite=args.overwrite))
    return 0
