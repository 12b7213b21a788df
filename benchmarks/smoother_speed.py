"""Smoother speed: simulate a city drive, then time the whole `gnss-ins smooth` command.

Usage: python benchmarks/smoother_speed.py [--minutes 60] [--minutes 15] [--noise config|auto]
       [--repeat 3] [--baseline] [--figure-dpi 300 --figure-format pdf]

Runs the command as a user does (a new process, default outputs: trajectory.csv at 10 Hz,
states.csv, summary.json, the figures and report.html, trajectory.tum and trajectory.kml;
without the baseline comparison unless ``--baseline``) and prints, per run: the command's
wall time, its CPU time and peak resident memory (of the process), and every stage of
``summary.json``'s ``timings_s`` — reading, preintegration, building, optimizing, marginals,
the trajectory at 10 Hz, writing, the summary, the figures and report, the exports —
plus what lies outside them (starting Python, importing). With ``--repeat`` the fastest run
of each stage is printed too (the machine is shared: the minimum is the least disturbed).
Timings depend on the machine: run on an idle one, and say how loaded it was.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.sim.simulate import simulate, write_simulation


def run_once(
    bag: Path, out: Path, extra: list[str]
) -> tuple[float, float, float, dict[str, float]]:
    """(wall s, CPU s, peak RSS MB, timings_s) of one `gnss-ins smooth` process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    cmd = [sys.executable, "-m", "gnss_ins.cli", "smooth", str(bag), "-o", str(out), "--quiet"]
    subprocess.run([*cmd, *extra], check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    peak_mb = after.ru_maxrss / 1024  # the largest child so far (each run is one child)
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    return wall, cpu, peak_mb, summary["timings_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--minutes", type=float, action="append", default=[])
    ap.add_argument(
        "--noise",
        choices=("config", "auto"),
        help="the [noise] mode (default: the shipped one, auto)",
    )
    ap.add_argument("--repeat", type=int, default=1, help="runs per drive")
    ap.add_argument("--baseline", action="store_true", help="run the baseline comparison too")
    ap.add_argument("--figure-dpi", type=int, help="passed to the command")
    ap.add_argument("--figure-format", choices=("png", "svg", "pdf"), help="passed on")
    args = ap.parse_args()
    extra = [] if args.baseline else ["--no-baseline"]
    if args.noise:
        extra += ["--noise", args.noise]
    if args.figure_dpi:
        extra += ["--figure-dpi", str(args.figure_dpi)]
    if args.figure_format:
        extra += ["--figure-format", args.figure_format]
    for minutes in args.minutes or [15.0, 60.0]:
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(tmp)
            cfg = resolve_sim_config("city", duration_s=minutes * 60.0, seed=11)
            t = time.perf_counter()
            write_simulation(simulate(cfg), root / "sim")
            print(f"{minutes:.0f} min drive simulated in {time.perf_counter() - t:.1f} s")
            best: dict[str, float] = {}
            for k in range(args.repeat):
                wall, cpu, rss, stages = run_once(
                    root / "sim" / "drive.bag", root / f"run{k}", extra
                )
                stages = {**stages, "outside the stages (start, imports)": wall - stages["total_s"]}
                for name, v in stages.items():
                    best[name] = min(v, best.get(name, v))
                best["command wall"] = min(wall, best.get("command wall", wall))
                split = ", ".join(f"{n.removesuffix('_s')} {v:.2f}" for n, v in stages.items())
                print(
                    f"  run {k + 1}: command wall {wall:.2f} s, CPU {cpu:.2f} s, peak RSS "
                    f"{rss:.0f} MB; stages (s): {split}"
                )
            if args.repeat > 1:
                split = ", ".join(f"{n.removesuffix('_s')} {v:.2f}" for n, v in best.items())
                print(f"  fastest of {args.repeat}: {split}")


if __name__ == "__main__":
    main()
