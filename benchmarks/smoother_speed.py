"""Smoother speed: simulate a city drive, then time `run_smooth` end to end.

Usage: python benchmarks/smoother_speed.py [--minutes 60] [--minutes 15] [--noise auto]
Prints the time split (reading, preintegration, building, optimizing, marginals, the second
pass after dropping gross GNSS errors, writing) and the peak resident memory. The baseline
comparison is off (`baseline=False`): this times the smoother. Timings depend on the
machine: run on an idle one (the CPU time, printed too, is less sensitive to other load).
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

from gnss_ins.sim.run import resolve_sim_config
from gnss_ins.sim.simulate import simulate, write_simulation
from gnss_ins.smoother.run import run_smooth


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--minutes", type=float, action="append", default=[])
    ap.add_argument("--noise", choices=("config", "auto"), help="the [noise] mode")
    args = ap.parse_args()
    for minutes in args.minutes or [15.0, 60.0]:
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(tmp)
            cfg = resolve_sim_config("city", duration_s=minutes * 60.0, seed=11)
            t = time.perf_counter()
            write_simulation(simulate(cfg), root / "sim")
            t_sim = time.perf_counter() - t
            t, cpu = time.perf_counter(), time.process_time()
            res = run_smooth(
                [root / "sim" / "drive.bag"], root / "run", baseline=False, noise=args.noise
            )
            total, cpu = time.perf_counter() - t, time.process_time() - cpu
            split = ", ".join(f"{k} {v:.2f}" for k, v in res.summary["timings_s"].items())
            peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(
                f"{minutes:.0f} min drive: {res.summary['states']} states, "
                f"{res.summary['iterations']} iterations ({res.summary['stop_reason']}), smooth "
                f"{total:.2f} s, CPU {cpu:.2f} s ({split}); "
                f"simulate+write {t_sim:.1f} s; peak RSS so far {peak_mb:.0f} MB"
            )


if __name__ == "__main__":
    main()
