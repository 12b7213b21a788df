"""``gnss-ins inspect``: the streams, rates, gaps and decisions of recordings."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gnss_ins.commands.options import SubParsers, add_read_options, read_config, topics


def add_parser(sub: SubParsers) -> None:
    p = sub.add_parser(
        "inspect",
        help="show the streams, rates, gaps and decisions of recordings",
        description="Read each recording on its own and show what it holds and what the "
        "reader decided about it (units, frame, time base), with every dropped sample counted.",
    )
    p.add_argument(
        "files",
        nargs="+",
        type=Path,
        metavar="RECORDING",
        help="a recording: .bag, .mcap, .db3, rosbag2 folder or .csv (several: each on its own)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_read_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gnss_ins.runs.inspect import format_text, inspect_inputs

    report = inspect_inputs(args.files, read_config(args), args.msg_dir, topics(args))
    print(json.dumps(report, indent=2) if args.json else format_text(report))
    return 0
