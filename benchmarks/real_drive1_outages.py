"""Real-data check: drive1 with GPS outages at several places, as one outage study.

Usage: python benchmarks/real_drive1_outages.py [--real DIR] [--durations 30]
    [--windows 5] [--workers N] [-o STUDY]

The same runs as ``gnss-ins study outage drive1.bag --durations 30 --windows 5
--calib-from circles...`` (the windows spread over the moving parts of the drive): each run
smooths the drive with one outage and runs the baseline on the same data; both are scored
by the one withheld-fix metric (:mod:`gnss_ins.eval.withheld`: distance to the estimate's
antenna, each run aligned in time on the fixes it saw). Printed per run: both errors, the
fitted time offsets, and the smoother's x_c and latency, which should agree across runs.
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import numpy as np

from gnss_ins.calib.config import CalibConfig
from gnss_ins.calib.run import calibrate_recording
from gnss_ins.config import Config
from gnss_ins.io.load import load_recording
from gnss_ins.progress import Progress
from gnss_ins.study.engine import LocalEngine
from gnss_ins.study.run import StudyOptions, plan_outage, run_study
from gnss_ins.study.spec import parse_durations

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--real", type=Path, default=REAL)
    ap.add_argument("--durations", default="30")
    ap.add_argument("--windows", type=int, default=5)
    ap.add_argument("--workers", type=int)
    ap.add_argument("-o", "--output", type=Path, help="keep the study folder here")
    args = ap.parse_args()
    team = args.real / "freecode23-2024-03-24"
    circles = [team / "circles" / "circle_imu.bag", team / "circles" / "circle_gps.bag"]
    rec = load_recording(circles, require=("imu",))
    cal = calibrate_recording(rec, CalibConfig(), Config().stationary, [str(c) for c in circles])
    opts = StudyOptions(calibration=cal, calibration_source="the team's circles")
    plan = plan_outage(
        [[team / "drive1" / "drive1.bag"]], parse_durations(args.durations), args.windows, opts
    )
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.output or Path(tmp) / "study"
        run_study(plan, folder, LocalEngine(args.workers), opts=opts, progress=Progress())
        with (folder / "results.csv").open(newline="") as f:
            rows = list(csv.DictReader(f))
    runs: dict[str, dict[str, dict[str, str]]] = {}
    for r in rows:
        runs.setdefault(r["run"], {})[r["estimator"]] = r
    ratios, xc, lat = [], [], []
    for pair in runs.values():
        s, b = pair["smoother"], pair["baseline"]
        if s["status"] != "ok" or b["status"] != "ok":
            print(f"run {s['run']} failed: {s['error'] or b['error']}")
            continue
        sm, bm = float(s["withheld_median_m"]), float(b["withheld_median_m"])
        ratios.append(sm / bm)
        xc.append(float(s["x_c_m"]))
        lat.append(float(s["gnss_latency_s"]))
        print(
            f"outage {float(s['start_s']):.0f}+{float(s['duration_s']):.0f} s: withheld-fix "
            f"error median smoother {sm:.2f} m (max {float(s['withheld_max_m']):.2f}, offset "
            f"{float(s['time_offset_s']):+.3f} s), baseline {bm:.2f} m (max "
            f"{float(b['withheld_max_m']):.2f}, offset {float(b['time_offset_s']):+.3f} s); "
            f"x_c {xc[-1]:.3f} m, latency {lat[-1]:.3f} s"
        )
    sm_all = [float(r["withheld_median_m"]) for r in rows if r["estimator"] == "smoother"]
    bl_all = [float(r["withheld_median_m"]) for r in rows if r["estimator"] == "baseline"]
    print(
        f"median over runs: smoother {np.median(sm_all):.2f} m, baseline {np.median(bl_all):.2f} "
        f"m (ratio per run {min(ratios):.2f}-{max(ratios):.2f}); x_c spread {np.ptp(xc):.3f} m, "
        f"latency spread {np.ptp(lat):.3f} s"
    )


if __name__ == "__main__":
    main()
