"""Bag reading speed: simulate a city drive, then time `load_recording` on its ROS1 bag.

Usage: python benchmarks/read_speed.py [--minutes 15] [--minutes 60] [--formats]
                                      [--bag PATH ...]
Prints, per drive, the best of three reads on the fast paths and one read on the reference
path (rosbags deserializing message by message, ``read_bag(..., fast=False)``), which must
give the same recording, and the peak resident memory of a new process that only reads the
drive (the fast paths: Linux's ``ru_maxrss``). ``--formats`` also times the drive rewritten
as mcap and sqlite3; ``--bag`` times existing bags (e.g. the real drive1.bag). Timings
depend on the machine: run on an idle one.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from gnss_ins.config.common import Config
from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.io.assemble import assemble
from gnss_ins.io.bagread import read_bag
from gnss_ins.io.load import load_recording
from gnss_ins.io.writer import write_bag
from gnss_ins.sim.simulate import simulate, write_simulation


def _best(f: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def _reference(path: Path) -> None:
    contents = read_bag(path, fast=False)
    assemble(contents.streams, Config(), [str(path)], contents.other_topics)


_PEAK = """
import resource, sys
from gnss_ins.io.load import load_recording
load_recording([sys.argv[1]])
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def _peak_mb(path: Path) -> float:
    """Peak resident memory (MB) of a new process that reads ``path`` and nothing else."""
    run = subprocess.run(
        [sys.executable, "-c", _PEAK, str(path)], check=True, capture_output=True, text=True
    )
    return int(run.stdout.split()[-1]) / 1024  # ru_maxrss: kB on Linux


def _report(label: str, path: Path) -> None:
    fast = _best(lambda: load_recording([path]), 3)
    slow = _best(lambda: _reference(path), 1)
    print(
        f"{label:<34} fast {fast:6.2f} s   reference {slow:6.2f} s   x{slow / fast:4.1f}   "
        f"peak RSS {_peak_mb(path):5.0f} MB"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--minutes", type=float, action="append", default=[])
    ap.add_argument("--formats", action="store_true", help="also mcap and sqlite3")
    ap.add_argument("--bag", type=Path, action="append", default=[])
    args = ap.parse_args()
    for bag in args.bag:
        _report(bag.name, bag)
    for minutes in args.minutes or ([] if args.bag else [15.0, 60.0]):
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(tmp)
            cfg = resolve_sim_config("city", duration_s=minutes * 60.0, seed=11)
            write_simulation(simulate(cfg), root / "sim")
            bag = root / "sim" / "drive.bag"
            _report(f"{minutes:g} min city, ros1", bag)
            if args.formats:
                rec = load_recording([bag])
                for fmt in ("mcap", "sqlite3"):
                    write_bag(rec, root / fmt, fmt)
                    _report(f"{minutes:g} min city, {fmt}", root / fmt)


if __name__ == "__main__":
    main()
