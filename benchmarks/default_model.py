"""The shipped defaults on cars the tests never saw: issue 19's targets.

Usage: python benchmarks/default_model.py [--seeds 301 302] [--minutes 10]
    [--noise config auto] [--config configs/smoother.toml]

Four simulated cars (seeds the tests do not use), each smoothed with the shipped
configuration (``configs/smoother.toml``: what ``gnss-ins smooth drive.bag`` uses) and,
with ``--noise``, with the noise mode forced to ``config`` or ``auto``:

* A: the level ``city`` car (x_c 0.3 m);
* B: ``hills`` (2° grades, body roll);
* C: ``mounted`` (the IMU turned −7° yaw / 1.3° pitch, as on drive1), with rear-axle slip
  (0.03 s × lateral acceleration, turns at 3–7 m/s) and 8 in-range accelerometer glitches;
* D: a long car (x_c 1.2 m, the IMU 0.2 m left of the centre line, the antenna 1.5 m
  behind it and 1.2 m up) on the city blocks, with slip and glitches as C.

Per drive (no calibration file: hard and soft iron fitted in the graph; the IMU's
scale and axis errors on, as the simulator makes them): relative error over 10 s,
horizontal RMSE as a multiple of the raw fixes' (first fixes excluded), heading RMSE,
|x_c − truth|, and RMS(error/σ) of east and north pooled and of heading
(:func:`gnss_ins.smoother.consistency.state_consistency`), then every column pooled over the
drives (RMS for the ratios of error to σ, mean otherwise). Targets (issue 19): relative
10 s ≤ 0.25 m, RMSE ≤ 0.5× raw, heading ≤ 0.15°, x_c within 3 cm, error/σ 0.7–1.4.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gnss_ins.config.sim import SimConfig, resolve_sim_config
from gnss_ins.config.smoother import SmootherConfig, load_smoother_config
from gnss_ins.eval.metrics import trajectory_errors
from gnss_ins.factors.residuals import XC
from gnss_ins.sim.simulate import as_read, simulate
from gnss_ins.smoother.consistency import state_consistency
from gnss_ins.smoother.drive import smooth_recording

SHIPPED = Path(__file__).resolve().parents[1] / "configs" / "smoother.toml"
SLIP_S = 0.03
GLITCHES = 8


def slip_and_glitches(cfg: SimConfig) -> SimConfig:
    """Rear-axle slip of :data:`SLIP_S` × lateral acceleration, turns taken at 3–7 m/s (at
    one speed the slip and x_c are one number, x_c − v·k) and :data:`GLITCHES` single
    accelerometer samples of 140 m/s²."""
    vehicle = dataclasses.replace(cfg.vehicle, rear_slip_s=SLIP_S)
    imu = dataclasses.replace(cfg.imu, glitch_count=GLITCHES)
    city = dataclasses.replace(cfg.scenario.city, turn_speed_mps=3.0, turn_speed_max_mps=7.0)
    scenario = dataclasses.replace(cfg.scenario, city=city)
    return dataclasses.replace(cfg, vehicle=vehicle, imu=imu, scenario=scenario)


def long_car(cfg: SimConfig) -> SimConfig:
    vehicle = dataclasses.replace(
        cfg.vehicle, x_c_m=1.2, imu_y_m=0.2, body_p_antenna_m=(-1.5, 0.0, 1.2)
    )
    return slip_and_glitches(dataclasses.replace(cfg, vehicle=vehicle))


CARS: tuple[tuple[str, str, Callable[[SimConfig], SimConfig]], ...] = (
    ("A", "city", lambda c: c),
    ("B", "hills", lambda c: c),
    ("C", "mounted", slip_and_glitches),
    ("D", "city", long_car),
)


def drive_metrics(
    scenario: str, change: Callable[[SimConfig], SimConfig], seed: int, minutes: float,
    scfg: SmootherConfig,
) -> dict[str, float]:  # fmt: skip
    cfg = change(resolve_sim_config(scenario, duration_s=minutes * 60.0, seed=seed))
    r = simulate(cfg)
    pb, sol, traj, _ = smooth_recording(as_read(r), scfg)
    ev = trajectory_errors(traj, r.truth)
    err = r.clean.gnss_error_enu_m[cfg.gnss.first_fix_count :]
    raw = float(np.sqrt(np.mean(np.sum(err[:, :2] ** 2, axis=1))))
    st = state_consistency(pb, sol, r.truth)
    return {
        "rel10": ev["relative_10s_rms_m"],
        "ratio": ev["horizontal"]["rmse_m"] / raw,
        "heading": ev["heading_rmse_deg"],
        "x_c_cm": 100.0 * abs(float(sol.calib[XC]) - r.params["x_c_m"]),
        "nees_h": float(np.sqrt((st["east_nees"] ** 2 + st["north_nees"] ** 2) / 2.0)),
        "nees_heading": st["heading_nees"],
    }


COLUMNS = ("rel10", "ratio", "heading", "x_c_cm", "nees_h", "nees_heading")
HEADER = "rel 10 s m | RMSE × raw | heading ° | x_c err cm | e/σ horiz | e/σ heading"


def row(m: dict[str, float]) -> str:
    return " | ".join(f"{m[k]:.3g}" for k in COLUMNS)


def pooled(ms: list[dict[str, float]]) -> dict[str, float]:
    out = {k: float(np.mean([m[k] for m in ms])) for k in COLUMNS}
    for k in ("nees_h", "nees_heading"):
        out[k] = float(np.sqrt(np.mean([m[k] ** 2 for m in ms])))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, nargs="+", default=[301, 302])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--config", type=Path, default=SHIPPED)
    ap.add_argument("--noise", nargs="+", choices=["shipped", "config", "auto"],
                    default=["shipped"])  # fmt: skip
    args = ap.parse_args()
    base = load_smoother_config(args.config)
    for mode in args.noise:
        scfg = base
        if mode != "shipped":
            scfg = dataclasses.replace(base, noise=dataclasses.replace(base.noise, mode=mode))
        print(f"{args.config.name}, noise mode {scfg.noise.mode} ({mode}); car seed: {HEADER}")
        every = []
        for name, scenario, change in CARS:
            for seed in args.seeds:
                m = drive_metrics(scenario, change, seed, args.minutes, scfg)
                every.append(m)
                print(f"  {name} {seed}: {row(m)}", flush=True)
        print(f"  pooled: {row(pooled(every))}", flush=True)


if __name__ == "__main__":
    main()
