"""Study engines: per-run overhead, speed-up from 1 to 2 workers, a 100-run Monte-Carlo.

Usage: python benchmarks/study_overhead.py [--small-runs 110] [--speedup-runs 8]
    [--mc-runs 100] [--skip-mc]

1. Per-run overhead of each engine (local pool, Dask LocalCluster), one worker: studies of
   10 and of ``--small-runs`` runs whose drive does not exist (each fails at once, so the
   wall time is the engine's own: the spec pickled and sent, the rows returned, appended
   and fsync'ed, the bar); the slope is the overhead per run, compared with the smoothing
   time of a 300 s drive (target: under 5 %).
2. Speed-up from 1 to 2 local workers: ``--speedup-runs`` Monte-Carlo runs of 300 s drives
   (target ≥ 1.7× on a 2-core machine; other load on the machine lowers it: the load
   average is printed).
3. The wall time of a ``--mc-runs`` Monte-Carlo study of 300 s drives (2 local workers).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import tempfile
import time
from pathlib import Path

from gnss_ins.calib.magcal import MagCalibration
from gnss_ins.config.smoother import load_smoother_config
from gnss_ins.study.engine import DaskEngine, Engine, LocalEngine
from gnss_ins.study.run import StudyOptions, StudyPlan, plan_montecarlo, run_study
from gnss_ins.study.spec import DriveSpec

FEW = 10  # the smaller of the two overhead studies
SIM_SMOOTHER = Path(__file__).resolve().parents[1] / "configs" / "smoother-sim.toml"


def circles_calibration() -> MagCalibration:
    """The magnetometer calibrated from a simulated circles drive (as a user would)."""
    from gnss_ins.calib.drive import calibrate_recording
    from gnss_ins.config.calib import CalibConfig
    from gnss_ins.config.common import StationaryConfig
    from gnss_ins.config.sim import resolve_sim_config
    from gnss_ins.sim.simulate import as_read, simulate

    rec = as_read(simulate(resolve_sim_config("circles", duration_s=150.0)))
    return calibrate_recording(rec, CalibConfig(), StationaryConfig(), ["circles"])


def plan(runs: int, duration_s: float, cal: MagCalibration) -> StudyPlan:
    from gnss_ins.config.sim import resolve_sim_config

    opts = StudyOptions(smoother=load_smoother_config(SIM_SMOOTHER), calibration=cal)
    return plan_montecarlo(resolve_sim_config("city", duration_s=duration_s), runs, 1, {}, opts)


def wall(p: StudyPlan, engine: Engine) -> tuple[float, float]:
    """The study's wall time and the sum of its runs' own times (``runtime_s``)."""
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        res = run_study(p, Path(tmp) / "s", engine, opts=StudyOptions())
        out = time.perf_counter() - t
        with (Path(tmp) / "s" / "results.csv").open(newline="") as f:
            busy = sum(float(r["runtime_s"]) for r in csv.DictReader(f))
    if res.failed_runs and all(s.drive.sim is not None for s in p.specs):
        print(f"  ({res.failed_runs} of {len(p.specs)} runs failed)")
    return out, busy


def load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.2f} / {b:.2f} / {c:.2f} (1/5/15 min) on {os.cpu_count()} cores"


def smoothing_time_300s() -> float:
    from gnss_ins.config.sim import resolve_sim_config
    from gnss_ins.sim.simulate import as_read, simulate
    from gnss_ins.smoother.drive import smooth_recording

    rec = as_read(simulate(resolve_sim_config("city", duration_s=300.0, seed=1)))
    cfg = load_smoother_config(SIM_SMOOTHER)
    smooth_recording(rec, cfg)  # warm (imports, caches)
    t = time.perf_counter()
    smooth_recording(rec, cfg)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--small-runs", type=int, default=110)
    ap.add_argument("--speedup-runs", type=int, default=8)
    ap.add_argument("--mc-runs", type=int, default=100)
    ap.add_argument("--skip-mc", action="store_true")
    args = ap.parse_args()
    if args.small_runs <= FEW:
        ap.error(f"--small-runs must be more than {FEW} (the slope is taken from {FEW} runs on)")
    print(load())
    smooth_s = smoothing_time_300s()
    print(f"smoothing a 300 s drive (in process): {smooth_s:.2f} s")

    cal = circles_calibration()
    # Runs that fail at once (a drive path that does not exist) cost the engine what any
    # run costs it (the spec pickled, sent, the rows returned, appended and fsync'ed) and
    # nothing else: the slope between 1 and N of them is the overhead per run, free of the
    # noise that other load puts on real runs.
    proto = plan(1, 120.0, cal)
    empty = [
        dataclasses.replace(
            proto.specs[0], index=i, drive=DriveSpec(paths=(f"/nonexistent/drive{i}.bag",))
        )
        for i in range(args.small_runs)
    ]
    for name, make in (("local", lambda: LocalEngine(1)), ("dask", lambda: DaskEngine(None, 1))):
        w1, _ = wall(dataclasses.replace(proto, specs=empty[:FEW]), make())
        wn, _ = wall(dataclasses.replace(proto, specs=empty), make())
        per_run = (wn - w1) / (len(empty) - FEW)
        print(
            f"{name}: {FEW} runs in {w1:.2f} s (start-up, finish); overhead per run "
            f"{per_run * 1e3:.1f} ms = {per_run / smooth_s:.2%} of the 300 s drive's smoothing "
            f"(slope from {FEW} to {len(empty)} runs)"
        )
    print(load())

    big = plan(args.speedup_runs, 300.0, cal)
    w1, _ = wall(big, LocalEngine(1))
    w2, _ = wall(big, LocalEngine(2))
    print(
        f"{args.speedup_runs} runs of 300 s drives: 1 worker {w1:.1f} s, 2 workers {w2:.1f} s, "
        f"speed-up {w1 / w2:.2f}x"
    )
    print(load())
    if not args.skip_mc:
        w, _ = wall(plan(args.mc_runs, 300.0, cal), LocalEngine(2))
        print(f"Monte-Carlo of {args.mc_runs} drives of 300 s, 2 workers: {w:.0f} s")
        print(load())


if __name__ == "__main__":
    main()
