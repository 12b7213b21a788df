"""Smoother accuracy on simulated city drives: several seeds, correlated and white GPS error.

Usage: python benchmarks/smoother_accuracy.py [--seeds 1 2 3] [--minutes 10]
Per seed: horizontal RMSE vs the raw fixes' RMSE (first fixes excluded), relative error over
10 s, heading RMSE, x_c error, hard-iron error as a fraction of the field (calibration
estimated in the graph, no calib.json), and the maximum error in a 60 s GPS outage.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from gnss_ins.conventions import GAUSS_TO_TESLA, frd_to_flu
from gnss_ins.eval.metrics import trajectory_errors
from gnss_ins.recording import Recording
from gnss_ins.series import ImuSeries, MagSeries
from gnss_ins.sim.run import resolve_sim_config
from gnss_ins.sim.simulate import simulate
from gnss_ins.smoother.config import SmootherConfig
from gnss_ins.smoother.run import smooth_recording


def _as_read(rec: Recording) -> Recording:
    """The simulator's output as the reader would give it (FLU, tesla), without a bag."""
    imu, mag = rec.imu, rec.mag
    assert imu is not None and mag is not None
    return dataclasses.replace(
        rec,
        imu=ImuSeries(imu.stamp_ns, frd_to_flu(imu.accel_mps2), frd_to_flu(imu.gyro_radps)),
        mag=MagSeries(mag.stamp_ns, frd_to_flu(mag.field_t) * GAUSS_TO_TESLA),
    )


# IMU noise matched to the simulator (its vibration is oscillatory, so it does not enter
# the preintegrated increments); the shipped defaults are tuned on the real drive1.
SIM_MATCHED = SmootherConfig(
    imu=dataclasses.replace(
        SmootherConfig().imu, accel_noise_density_mps2_rthz=0.01, gyro_noise_density_radps_rthz=5e-4
    )
)


def run(seed: int, minutes: float, white: bool, base: SmootherConfig) -> dict[str, float]:
    cfg = resolve_sim_config("city", duration_s=minutes * 60.0, seed=seed)
    if white:
        cfg = dataclasses.replace(
            cfg,
            gnss=dataclasses.replace(
                cfg.gnss,
                correlated_sigma_h_m=0.0,
                correlated_sigma_v_m=0.0,
                white_sigma_h_m=1.5,
                white_sigma_v_m=3.0,
            ),
        )
    r = simulate(cfg)
    rec = _as_read(r.recording)
    scfg = base
    if white:  # what a user would set for a receiver with white error
        scfg = dataclasses.replace(
            scfg,
            gnss=dataclasses.replace(scfg.gnss, correlated=False, sigma_h_m=1.5, sigma_v_m=3.0),
        )
    outage = [(minutes * 30.0, 60.0)]
    _, sol, traj, _ = smooth_recording(rec, scfg, outages_s=outage)
    ev = trajectory_errors(traj, r.truth, outage)
    err = r.clean.gnss_error_enu_m[cfg.gnss.first_fix_count :]
    raw = float(np.sqrt(np.mean(np.sum(err[:, :2] ** 2, axis=1))))
    field = float(np.linalg.norm(r.params["mag"]["earth_field_enu_t"]))
    hard = np.array(r.params["mag"]["hard_iron_t"])[:2]
    return {
        "rmse": ev["horizontal"]["rmse_m"],
        "raw": raw,
        "rel10": ev["relative_10s_rms_m"],
        "heading": ev["heading_rmse_deg"],
        "x_c_err": abs(sol.calib[4] - r.params["x_c_m"]),
        "hard_frac": float(np.linalg.norm(sol.calib[7:9] - hard) / field),
        "outage_max": ev["outages"][0]["max_m"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--minutes", type=float, default=10.0)
    args = ap.parse_args()
    for label, base in (
        ("shipped defaults", SmootherConfig()),
        ("sim-matched IMU noise", SIM_MATCHED),
    ):
        for white in (False, True):
            print(
                f"{label}: "
                + (
                    "white GPS error"
                    if white
                    else "correlated GPS error (Gauss-Markov 60 s + white)"
                )
            )
            for seed in args.seeds:
                m = run(seed, args.minutes, white, base)
                print(
                    f"  seed {seed}: RMSE {m['rmse']:.2f} m = {m['rmse'] / m['raw']:.2f} × raw "
                    f"({m['raw']:.2f} m); rel 10 s {m['rel10']:.2f} m; "
                    f"heading {m['heading']:.2f}°; "
                    f"x_c err {100 * m['x_c_err']:.1f} cm; hard iron {100 * m['hard_frac']:.1f} % "
                    f"of |B|; 60 s outage max {m['outage_max']:.2f} m"
                )


if __name__ == "__main__":
    main()
