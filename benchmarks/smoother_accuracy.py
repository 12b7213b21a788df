"""Smoother accuracy on simulated city drives: several seeds, correlated and white GPS error.

Usage: python benchmarks/smoother_accuracy.py [--seeds 1 2 3 4] [--minutes 10]
    [--config configs/smoother-sim.toml]

Drives: the level ``city`` scenario with correlated and with white GPS error, ``hills``
(the same blocks on 2° grades, with body roll) and ``mounted`` (the IMU turned in the car as
on drive1) with correlated error. Per seed and drive,
two runs:

* without an outage and without a calibration (hard and soft iron fitted in the graph):
  horizontal RMSE vs the raw fixes' RMSE (the receiver's first, cold-start fixes excluded),
  relative error over 10 s, heading RMSE, x_c error, hard-iron error as a fraction of |B|;
* with a 60 s GPS outage in the middle, the magnetometer calibrated from a simulated circles
  drive (as a user would): the maximum error inside the outage, smoother and baseline.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from gnss_ins.baseline.core import compute_baseline
from gnss_ins.baseline.gps import Outage
from gnss_ins.calib.drive import calibrate_recording
from gnss_ins.calib.magcal import MagCalibration
from gnss_ins.config.baseline import BaselineConfig
from gnss_ins.config.calib import CalibConfig
from gnss_ins.config.common import StationaryConfig
from gnss_ins.config.sim import SimConfig, resolve_sim_config
from gnss_ins.config.smoother import SmootherConfig, load_smoother_config
from gnss_ins.eval.metrics import trajectory_errors
from gnss_ins.factors.residuals import HARD, XC
from gnss_ins.sim.simulate import as_read, simulate
from gnss_ins.smoother.drive import mag_model_from, smooth_recording

SIM_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "smoother-sim.toml"


def white_gps(cfg: SimConfig) -> SimConfig:
    """The same drive with white GPS error only (σ 1.5 m horizontal, 3 m vertical)."""
    g = dataclasses.replace(
        cfg.gnss,
        correlated_sigma_h_m=0.0,
        correlated_sigma_v_m=0.0,
        white_sigma_h_m=1.5,
        white_sigma_v_m=3.0,
    )
    return dataclasses.replace(cfg, gnss=g)


def for_white(scfg: SmootherConfig) -> SmootherConfig:
    """What a user would set for a receiver with white error."""
    g = dataclasses.replace(scfg.gnss, correlated=False, sigma_h_m=1.5, sigma_v_m=3.0)
    return dataclasses.replace(scfg, gnss=g)


def circles_calibration(seed: int) -> MagCalibration:
    """The magnetometer calibrated from a simulated circles drive (the same sensor)."""
    circles = as_read(simulate(resolve_sim_config("circles", seed=seed)))
    return calibrate_recording(circles, CalibConfig(), StationaryConfig(), ["circles"])


def accuracy(
    seed: int, minutes: float, white: bool, scfg: SmootherConfig, scenario: str = "city"
) -> dict[str, float]:
    """The no-outage run's metrics (see the module docstring)."""
    cfg = resolve_sim_config(scenario, duration_s=minutes * 60.0, seed=seed)
    cfg = white_gps(cfg) if white else cfg
    r = simulate(cfg)
    _, sol, traj, _ = smooth_recording(as_read(r), for_white(scfg) if white else scfg)
    ev = trajectory_errors(traj, r.truth)
    err = r.clean.gnss_error_enu_m[cfg.gnss.first_fix_count :]
    raw = float(np.sqrt(np.mean(np.sum(err[:, :2] ** 2, axis=1))))
    field = float(np.linalg.norm(r.params["mag"]["earth_field_enu_t"]))
    hard = np.array(r.params["mag"]["hard_iron_t"])[:2]
    return {
        "rmse": ev["horizontal"]["rmse_m"],
        "raw": raw,
        "ratio": ev["horizontal"]["rmse_m"] / raw,
        "rel10": ev["relative_10s_rms_m"],
        "heading": ev["heading_rmse_deg"],
        "x_c_err": abs(float(sol.calib[XC]) - r.params["x_c_m"]),
        "hard_frac": float(np.linalg.norm(sol.calib[HARD] - hard) / field),
    }


def outage(
    seed: int,
    minutes: float,
    white: bool,
    scfg: SmootherConfig,
    scenario: str = "city",
    outage_s: float = 60.0,
) -> dict[str, float]:
    """Maximum horizontal error inside a GPS outage in the middle, smoother and baseline."""
    cfg = resolve_sim_config(scenario, duration_s=minutes * 60.0, seed=seed)
    cfg = white_gps(cfg) if white else cfg
    r = simulate(cfg)
    rec = as_read(r)
    cal = circles_calibration(seed + 100)
    scfg = for_white(scfg) if white else scfg
    model = mag_model_from(cal, scfg, "circles")
    window = (minutes * 30.0, outage_s)
    pb, _, traj, _ = smooth_recording(rec, scfg, outages_s=[window], mag_model=model)
    ev = trajectory_errors(traj, r.truth, [window], pb.first_message_ns)
    base = compute_baseline(rec, cal, BaselineConfig(), [Outage(*window)])
    eb = trajectory_errors(base.trajectory, r.truth, [window], pb.first_message_ns)
    s, b = ev["outages"][0]["max_m"], eb["outages"][0]["max_m"]
    return {"smoother": s, "baseline": b, "ratio": s / b}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--config", type=Path, default=SIM_CONFIG)
    args = ap.parse_args()
    scfg = load_smoother_config(args.config)
    print(f"smoother config: {args.config}")
    drives = (
        ("city", False, "level city, correlated GPS error (Gauss-Markov 60 s + white)"),
        ("city", True, "level city, white GPS error"),
        ("hills", False, "hills (2° grades, body roll), correlated GPS error"),
        ("mounted", False, "level city, IMU turned −7° yaw / 1.3° pitch, correlated GPS error"),
    )
    for scenario, white, label in drives:
        print(label)
        for seed in args.seeds:
            m = accuracy(seed, args.minutes, white, scfg, scenario)
            o = outage(seed, args.minutes, white, scfg, scenario)
            print(
                f"  seed {seed}: RMSE {m['rmse']:.2f} m = {m['ratio']:.2f} × raw "
                f"({m['raw']:.2f} m); rel 10 s {m['rel10']:.2f} m; heading {m['heading']:.2f}°; "
                f"x_c err {100 * m['x_c_err']:.1f} cm; hard iron {100 * m['hard_frac']:.1f} % "
                f"of |B|; 60 s outage max {o['smoother']:.2f} m vs baseline "
                f"{o['baseline']:.2f} m ({o['ratio']:.2f}×)",
                flush=True,
            )


if __name__ == "__main__":
    main()
