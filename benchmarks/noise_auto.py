"""``smooth --noise auto`` against the configs it should match: simulated city drives and
the real drive1.

For each simulated seed (default 41, 42: never used while developing) a 600 s city drive is
simulated; for drive1 the team's circles give the magnetometer calibration. Each config is
smoothed once with the held-out windows of ``gnss-ins tune`` withheld (4 outages of 30 s,
the odd windows of :func:`gnss_ins.tune.run.folds`) and scored by
:func:`gnss_ins.tune.run.held_out`: withheld-fix median, RMS(error/σ), and on the simulator
the relative 10 s error and horizontal RMSE against truth, and the states' horizontal
RMS(error/σ) against the truth (:func:`gnss_ins.eval.consistency.state_consistency`).
Configs: the shipped defaults, the defaults with ``[noise] mode = "auto"``, the
simulator-matched config (simulator only) and any ``--tuned`` files (a tuned config per
drive, ``NAME=FILE``).

    .venv/bin/python benchmarks/noise_auto.py [--seeds 41,42] [--drive1]
        [--tuned sim41=a.toml,drive1=b.toml]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from gnss_ins.calib.config import CalibConfig
from gnss_ins.calib.run import calibrate_recording
from gnss_ins.config import Config
from gnss_ins.eval.consistency import state_consistency
from gnss_ins.eval.run import load_truth
from gnss_ins.io.load import load_recording
from gnss_ins.sim.run import simulate_command
from gnss_ins.smoother.config import SmootherConfig, load_smoother_config
from gnss_ins.smoother.run import smooth_recording
from gnss_ins.study.run import StudyOptions
from gnss_ins.study.spec import DriveSpec
from gnss_ins.tune.run import folds, held_out

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "real"
KEYS = (
    "relative_10s_rms_m",
    "horizontal_rmse_m",
    "withheld_median_m",
    "error_over_sigma_rms",
    "truth_e_over_sigma_rms",
)


def auto(cfg: SmootherConfig) -> SmootherConfig:
    return dataclasses.replace(cfg, noise=dataclasses.replace(cfg.noise, mode="auto"))


def score(name: str, label: str, ds: DriveSpec, cfg: SmootherConfig, opts: StudyOptions) -> None:
    report = folds(ds, 4, 30.0)[1][0]  # tune's held-out set of 4 windows
    t = time.perf_counter()
    d = held_out(ds, cfg, opts, [report]).to_dict()
    took = time.perf_counter() - t
    if ds.truth is not None:  # the states' horizontal error against the truth, over σ
        rec = load_recording([Path(p) for p in ds.paths])
        pb, sol, _, _ = smooth_recording(rec, cfg, outages_s=list(report))
        z = state_consistency(pb, sol, load_truth(Path(ds.truth))[0])
        d["truth_e_over_sigma_rms"] = float(np.hypot(z["east_nees"], z["north_nees"]) / np.sqrt(2))
    cells = " ".join(f"{d.get(k, float('nan')):>22.3f}" for k in KEYS)
    print(f"{name:8s} {label:12s} {cells} {took:6.1f}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="41,42")
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--drive1", action="store_true")
    ap.add_argument("--tuned", default="", help="NAME=FILE,... (NAME: sim41, drive1)")
    args = ap.parse_args()
    tuned = dict(kv.split("=", 1) for kv in args.tuned.split(",") if kv)
    default = SmootherConfig()
    sim_cfg = load_smoother_config(ROOT / "configs" / "smoother-sim.toml")
    print(f"{'drive':8s} {'config':12s} " + " ".join(f"{k:>22s}" for k in KEYS) + "   time")
    with tempfile.TemporaryDirectory() as tmp:
        for seed in (int(s) for s in args.seeds.split(",") if s):
            folder = Path(tmp) / f"city{seed}"
            simulate_command(folder, scenario="city", duration_s=args.duration, seed=seed)
            ds = DriveSpec((str(folder / "drive.bag"),), truth=str(folder / "truth.csv"))
            opts = StudyOptions(smoother=default)
            name = f"sim{seed}"
            configs = {"defaults": default, "auto": auto(default), "sim-matched": sim_cfg}
            if name in tuned:
                configs["tuned"] = load_smoother_config(Path(tuned[name]))
            for label, cfg in configs.items():
                score(name, label, ds, cfg, opts)
    if args.drive1:
        team = REAL / "freecode23-2024-03-24"
        circles = [team / "circles" / "circle_imu.bag", team / "circles" / "circle_gps.bag"]
        rec = load_recording(circles, require=("imu",))
        cal = calibrate_recording(
            rec, CalibConfig(), Config().stationary, [str(c) for c in circles]
        )
        ds = DriveSpec((str(team / "drive1" / "drive1.bag"),))
        opts = StudyOptions(calibration=cal, calibration_source="the team's circles")
        configs = {"defaults": default, "auto": auto(default)}
        if "drive1" in tuned:
            configs["tuned"] = load_smoother_config(Path(tuned["drive1"]))
        for label, cfg in configs.items():
            score("drive1", label, ds, cfg, opts)


if __name__ == "__main__":
    main()
