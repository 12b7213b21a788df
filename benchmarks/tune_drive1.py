"""``gnss-ins tune`` on the real drive1 (issue 14's drive1 target): from the shipped
defaults, with the team's circles calibration, 4 + 4 outage windows of 30 s.

Printed: the held-out scores of the start and the tuned config (the antenna's withheld-fix
median — the target: tuned no worse than the defaults —, the prediction's median, tune's
score NLL, the prediction's error/σ RMS — the target: 0.7-1.4); then both configs in
single-outage runs, one 30 s outage at a time at the 5 places of
``benchmarks/real_drive1_outages.py`` (the study's window rule), the same metric.

    .venv/bin/python benchmarks/tune_drive1.py [--real DIR] [--workers 2] [-o tuned.toml]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from gnss_ins.calib.drive import calibrate_recording
from gnss_ins.config.calib import CalibConfig
from gnss_ins.config.common import Config
from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.io.load import load_recording
from gnss_ins.study.engine import LocalEngine
from gnss_ins.study.run import StudyOptions
from gnss_ins.study.spec import DriveSpec, place_windows
from gnss_ins.study.tasks import load_drive
from gnss_ins.tune.run import TuneOptions, held_out, run_tune, starting_config, tuned_toml

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
KEYS = ("withheld_median_m", "prediction_median_m", "withheld_nll", "error_over_sigma_rms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--real", type=Path, default=REAL)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--refine-runs", type=int, default=20)
    ap.add_argument("--places", type=int, default=5)
    ap.add_argument("-o", "--output", type=Path, help="write the tuned config here")
    args = ap.parse_args()
    team = args.real / "freecode23-2024-03-24"
    circles = [team / "circles" / "circle_imu.bag", team / "circles" / "circle_gps.bag"]
    rec = load_recording(circles, require=("imu",))
    cal = calibrate_recording(rec, CalibConfig(), Config().stationary, [str(c) for c in circles])
    drive = team / "drive1" / "drive1.bag"
    start, origins = starting_config(SmootherConfig(), "default", None)
    study = StudyOptions(smoother=start, calibration=cal, calibration_source="the team's circles")
    opts = TuneOptions(study, origins, refine_runs=args.refine_runs)
    t = time.perf_counter()
    res = run_tune([drive], opts, LocalEngine(args.workers))
    print(f"tuned in {time.perf_counter() - t:.0f} s")
    print(res.text())
    if args.output:
        args.output.write_text(tuned_toml(res, ["benchmarks/tune_drive1.py"]), encoding="utf-8")
    print(f"\nheld out ({len(res.report)} runs of {len(res.report[0])} outages together):")
    print(f"  {'config':8s} " + " ".join(f"{k:>21s}" for k in KEYS))
    for name in ("start", "tuned"):
        d = res.held_out[name].to_dict()
        print(f"  {name:8s} " + " ".join(f"{d[k]:>21.3f}" for k in KEYS))
    spec = DriveSpec((str(drive),))
    windows = [(s, d) for _, s, d in place_windows(load_drive(spec).rec, [30.0], args.places, "")]
    print(f"\nsingle outages of 30 s at {', '.join(f'{s:.0f}' for s, _ in windows)} s:")
    print(f"  {'config':8s} {'start_s':>8s} " + " ".join(f"{k:>21s}" for k in KEYS))
    per: dict[str, list[list[float]]] = {"start": [], "tuned": []}
    for name, cfg in (("start", res.start), ("tuned", res.tuned)):
        for w in windows:
            d = held_out(spec, cfg, study, [[w]]).to_dict()
            per[name].append([float(d[k]) for k in KEYS])
            print(f"  {name:8s} {w[0]:8.0f} " + " ".join(f"{d[k]:>21.3f}" for k in KEYS))
    for name, rows in per.items():
        a = np.array(rows)
        ratio_rms = math.sqrt(float(np.nanmean(a[:, 3] ** 2)))
        print(
            f"  {name:8s} median of the runs' medians {np.median(a[:, 0]):.3f} m, prediction "
            f"{np.median(a[:, 1]):.3f} m, mean NLL {np.mean(a[:, 2]):.3f}, error/σ RMS "
            f"{ratio_rms:.2f}"
        )


if __name__ == "__main__":
    main()
