"""``smooth --noise auto`` against the configs it should match: simulated city drives and
the real drive1.

For each simulated seed (default 41, 42: never used while developing) a 600 s city drive is
simulated; for drive1 the team's circles give the magnetometer calibration. Each config is
smoothed with the held-out windows of ``gnss-ins tune`` withheld (its report set of 3
outages of 30 s; with ``--tune`` tune runs first, from the defaults, and its tuned config is
a row) and scored by :func:`gnss_ins.tune.run.held_out`: the antenna's and the prediction's
withheld-fix median, tune's score (the mean negative log-likelihood) and the prediction's
RMS(error/σ); and on the simulator
the relative 10 s error and horizontal RMSE against truth, and the states' horizontal
RMS(error/σ) against the truth (:func:`gnss_ins.smoother.consistency.state_consistency`).
Configs: the shipped defaults, the defaults with ``[noise] mode = "auto"`` (``auto+gm``:
and ``estimate_gauss_markov``), the simulator-matched config (simulator only) and the tuned one.

    .venv/bin/python benchmarks/noise_auto.py [--seeds 41,42] [--drive1] [--tune]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from gnss_ins.calib.drive import calibrate_recording
from gnss_ins.config.calib import CalibConfig
from gnss_ins.config.common import Config
from gnss_ins.config.smoother import SmootherConfig, load_smoother_config
from gnss_ins.io.load import load_recording
from gnss_ins.io.trajectory import load_truth
from gnss_ins.runs.simulate import simulate_command
from gnss_ins.smoother.consistency import state_consistency
from gnss_ins.smoother.drive import smooth_recording
from gnss_ins.study.engine import LocalEngine
from gnss_ins.study.run import StudyOptions
from gnss_ins.study.spec import DriveSpec
from gnss_ins.tune.run import TuneOptions, folds, held_out, run_tune, starting_config

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "real"
KEYS = (
    "relative_10s_rms_m",
    "horizontal_rmse_m",
    "withheld_median_m",
    "prediction_median_m",
    "withheld_nll",
    "error_over_sigma_rms",
    "truth_e_over_sigma_rms",
)
Window = tuple[float, float]


def auto(cfg: SmootherConfig, gauss_markov: bool = False) -> SmootherConfig:
    noise = dataclasses.replace(cfg.noise, mode="auto", estimate_gauss_markov=gauss_markov)
    return dataclasses.replace(cfg, noise=noise)


def score(
    name: str,
    label: str,
    ds: DriveSpec,
    cfg: SmootherConfig,
    opts: StudyOptions,
    report: list[list[Window]],
) -> dict[str, float]:
    t = time.perf_counter()
    d = held_out(ds, cfg, opts, report).to_dict()
    took = time.perf_counter() - t
    if ds.truth is not None:  # the states' horizontal error against the truth, over σ
        rec = load_recording([Path(p) for p in ds.paths])
        z2 = []
        for windows in report:
            pb, sol, _, _ = smooth_recording(rec, cfg, outages_s=list(windows))
            z = state_consistency(pb, sol, load_truth(Path(ds.truth))[0])
            z2 += [z["east_nees"] ** 2, z["north_nees"] ** 2]
        d["truth_e_over_sigma_rms"] = float(np.sqrt(np.mean(z2)))
    cells = " ".join(f"{d.get(k, float('nan')):>11.3f}" for k in KEYS)
    print(f"{name:7s} {label:11s} {cells} {took:6.1f}", flush=True)
    return d


def compare(
    name: str,
    ds: DriveSpec,
    opts: StudyOptions,
    extra: dict[str, SmootherConfig],
    workers: int,
    tune: bool,
) -> None:
    """Defaults, auto, ``extra`` and (``tune``) the tuned config, on tune's held-out sets."""
    default = opts.smoother
    configs = {"defaults": default, "auto": auto(default), "auto+gm": auto(default, True), **extra}
    if tune:
        _, origins = starting_config(default, "default", None)
        truth = Path(ds.truth) if ds.truth else None
        tune_opts = TuneOptions(opts, origins, truth=truth)
        res = run_tune([Path(ds.paths[0])], tune_opts, LocalEngine(workers))
        configs["tuned"] = res.tuned
        report = [list(w) for w in res.report]
    else:
        report = [list(w) for w in folds(ds, 3, 30.0, n_folds=3)[1]]
    for label, cfg in configs.items():
        score(name, label, ds, cfg, opts, report)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="41,42")
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--drive1", action="store_true")
    ap.add_argument("--tune", action="store_true", help="also run gnss-ins tune per drive")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    sim_cfg = load_smoother_config(ROOT / "configs" / "smoother-sim.toml")
    short = ("rel10", "rmse", "wh.med", "pred.med", "nll", "e/σ pred", "e/σ truth")
    print(f"{'drive':7s} {'config':11s} " + " ".join(f"{k:>11s}" for k in short) + "   time")
    with tempfile.TemporaryDirectory() as tmp:
        for seed in (int(s) for s in args.seeds.split(",") if s):
            folder = Path(tmp) / f"city{seed}"
            simulate_command(folder, scenario="city", duration_s=args.duration, seed=seed)
            ds = DriveSpec((str(folder / "drive.bag"),), truth=str(folder / "truth.csv"))
            opts = StudyOptions(smoother=SmootherConfig())
            compare(f"sim{seed}", ds, opts, {"sim-matched": sim_cfg}, args.workers, args.tune)
    if args.drive1:
        team = REAL / "freecode23-2024-03-24"
        circles = [team / "circles" / "circle_imu.bag", team / "circles" / "circle_gps.bag"]
        rec = load_recording(circles, require=("imu",))
        cal = calibrate_recording(
            rec, CalibConfig(), Config().stationary, [str(c) for c in circles]
        )
        ds = DriveSpec((str(team / "drive1" / "drive1.bag"),))
        opts = StudyOptions(calibration=cal, calibration_source="the team's circles")
        compare("drive1", ds, opts, {}, args.workers, args.tune)


if __name__ == "__main__":
    main()
