"""What tune's score costs per run: one smooth with outages withheld, without marginals
(the old median score), with marginals, and with marginals plus the withheld-fix prediction
(:mod:`gnss_ins.smoother.predict`: read from the solve's own covariance blocks since the
banded solver; before, one more linearisation and GTSAM Marginals, one joint query per
withheld fix). On a 600 s simulated city drive and on drive1, 3 outages of 30 s.

    .venv/bin/python benchmarks/withheld_prediction_cost.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.runs.simulate import simulate_command
from gnss_ins.smoother.drive import smooth_recording
from gnss_ins.smoother.predict import withheld_predictive
from gnss_ins.study.spec import DriveSpec
from gnss_ins.study.tasks import load_drive

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
WINDOWS = [(100.0, 30.0), (250.0, 30.0), (400.0, 30.0)]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        simulate_command(Path(tmp) / "city", scenario="city", duration_s=600.0, seed=7)
        drives = {
            "sim city 600 s": Path(tmp) / "city" / "drive.bag",
            "drive1": REAL / "freecode23-2024-03-24" / "drive1" / "drive1.bag",
        }
        for name, path in drives.items():
            drive = load_drive(DriveSpec((str(path),)))
            cfg = SmootherConfig()
            off = replace(cfg, solver=replace(cfg.solver, marginals=False))
            times: dict[str, list[float]] = {"no marginals": [], "marginals": [], "+ predict": []}
            for _ in range(args.repeat):
                t = time.perf_counter()
                smooth_recording(drive.rec, off, outages_s=WINDOWS)
                times["no marginals"].append(time.perf_counter() - t)
                t = time.perf_counter()
                pb, sol, _, _ = smooth_recording(drive.rec, cfg, outages_s=WINDOWS)
                times["marginals"].append(time.perf_counter() - t)
                t = time.perf_counter()
                withheld_predictive(pb, sol)
                times["+ predict"].append(time.perf_counter() - t + times["marginals"][-1])
            best = {k: min(v) for k, v in times.items()}
            print(
                f"{name}: "
                + ", ".join(f"{k} {v:.2f} s" for k, v in best.items())
                + f" (best of {args.repeat}; ×{best['+ predict'] / best['no marginals']:.2f})"
            )


if __name__ == "__main__":
    main()
