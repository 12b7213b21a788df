"""``gnss-ins eval``: errors of a run folder against a simulated truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from gnss_ins.commands.options import SubParsers


def add_parser(sub: SubParsers) -> None:
    p = sub.add_parser(
        "eval",
        help="errors of a run folder against a simulated truth",
        description="Compare a run folder's trajectory.csv (smoother or baseline) with the "
        "truth of a simulated drive; write eval.json beside it.",
    )
    p.add_argument(
        "run_folder",
        type=Path,
        metavar="RUN_FOLDER",
        help="a run folder of gnss-ins smooth or baseline (summary.json, trajectory.csv)",
    )
    p.add_argument(
        "--truth",
        type=Path,
        required=True,
        metavar="TRUTH_CSV",
        help="truth.csv of gnss-ins simulate (truth.json beside it)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing eval.json")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gnss_ins.runs.eval import run_eval

    print(run_eval(args.run_folder, args.truth, overwrite=args.overwrite))
    return 0
