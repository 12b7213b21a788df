"""Study engines: per-run overhead, speed-up from 1 to 2 workers, a 100-run Monte-Carlo.

Usage: python benchmarks/study_overhead.py [--small-runs 8] [--speedup-runs 8]
    [--mc-runs 100] [--skip-mc]

1. Per-run overhead of each engine (local pool, Dask LocalCluster) on a small drive: 120 s
   simulated city drives, Monte-Carlo runs through one worker. The time outside the runs
   (the study's wall time minus the runs' own ``runtime_s``) is measured for 1 and for
   ``--small-runs`` runs: the first is the start-up, the slope the overhead per run
   (dispatch, pickling, the results file). It is compared with the smoothing time of a
   300 s drive (target: under 5 %).
2. Speed-up from 1 to 2 local workers: ``--speedup-runs`` Monte-Carlo runs of 300 s drives
   (target ≥ 1.7× on a 2-core machine; other load on the machine lowers it: the load
   average is printed).
3. The wall time of a ``--mc-runs`` Monte-Carlo study of 300 s drives (2 local workers).
"""

from __future__ import annotations

import argparse
import csv
import os
import tempfile
import time
from pathlib import Path

from gnss_ins.calib.magcal import MagCalibration
from gnss_ins.smoother.config import load_smoother_config
from gnss_ins.study.engine import DaskEngine, Engine, LocalEngine
from gnss_ins.study.run import StudyOptions, StudyPlan, plan_montecarlo, run_study

SIM_SMOOTHER = Path(__file__).resolve().parents[1] / "configs" / "smoother-sim.toml"


def circles_calibration() -> MagCalibration:
    """The magnetometer calibrated from a simulated circles drive (as a user would)."""
    from gnss_ins.calib.config import CalibConfig
    from gnss_ins.calib.run import calibrate_recording
    from gnss_ins.config import StationaryConfig
    from gnss_ins.sim.run import as_read, resolve_sim_config
    from gnss_ins.sim.simulate import simulate

    rec = as_read(simulate(resolve_sim_config("circles", duration_s=150.0)).recording)
    return calibrate_recording(rec, CalibConfig(), StationaryConfig(), ["circles"])


def plan(runs: int, duration_s: float, cal: MagCalibration) -> StudyPlan:
    from gnss_ins.sim.run import resolve_sim_config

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
    if res.failed_runs:
        print(f"  ({res.failed_runs} of {len(p.specs)} runs failed)")
    return out, busy


def load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.2f} / {b:.2f} / {c:.2f} (1/5/15 min) on {os.cpu_count()} cores"


def smoothing_time_300s() -> float:
    from gnss_ins.sim.run import as_read, resolve_sim_config
    from gnss_ins.sim.simulate import simulate
    from gnss_ins.smoother.run import smooth_recording

    rec = as_read(simulate(resolve_sim_config("city", duration_s=300.0, seed=1)).recording)
    cfg = load_smoother_config(SIM_SMOOTHER)
    smooth_recording(rec, cfg)  # warm (imports, caches)
    t = time.perf_counter()
    smooth_recording(rec, cfg)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--small-runs", type=int, default=8)
    ap.add_argument("--speedup-runs", type=int, default=8)
    ap.add_argument("--mc-runs", type=int, default=100)
    ap.add_argument("--skip-mc", action="store_true")
    args = ap.parse_args()
    print(load())
    smooth_s = smoothing_time_300s()
    print(f"smoothing a 300 s drive (in process): {smooth_s:.2f} s")

    cal = circles_calibration()
    small = plan(args.small_runs, 120.0, cal)
    for name, make in (("local", lambda: LocalEngine(1)), ("dask", lambda: DaskEngine(None, 1))):
        w1, b1 = wall(
            StudyPlan(small.kind, small.specs[:1], small.params, small.metrics, small.info), make()
        )
        wn, bn = wall(small, make())
        # time outside the runs: start-up (the 1-run study) and per run (the slope)
        per_run = ((wn - bn) - (w1 - b1)) / (len(small.specs) - 1)
        print(
            f"{name}: start-up {w1 - b1:.2f} s; runs take {bn / len(small.specs):.2f} s each "
            f"(120 s drives); overhead per run {per_run * 1e3:.0f} ms = "
            f"{per_run / smooth_s:.1%} of the 300 s drive's smoothing"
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
