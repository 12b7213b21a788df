"""The accelerometer's scale on simulated city drives: estimated, or held at zero as before.

Usage: python benchmarks/accel_scale.py [--seeds 1,2] [--minutes 10] [--scale-z 0.02]

Each seed's drive (``configs/smoother-sim.toml``, the simulator's drawn scale and axis
errors on, plus a fixed z scale error ``--scale-z``: f_m = (1 + scale_z)·f on z) is smoothed
twice: with the scale held at zero (``imu.accel_scale_prior_sigma`` 1e-8: the model before
the scale was an unknown) and with the default prior. Printed per run: the z scale estimate
± σ against the truth (1/K_zz − 1), the drive-mean z accelerometer bias against the truth,
the effective z bias b_z − s_z·g against the truth's, and the errors of x_c and the hard
iron (x, y; σ in brackets). Measured with the solver's own marginals.

Measured (10 min, seeds 1-4, true s_z −1.98/−1.96/−1.87/−1.88 %): held at zero the z bias
takes 0.19-0.21 m/s² (truth −0.01..0.03); estimated, s_z −1.70/−1.79/−1.80/−2.01 ± 1.41 %,
the z bias 0.022/0.024/0.032/−0.009 m/s², the effective bias b_z − s_z·g 4e-3 → ≤ 8e-4
m/s² off; s_x, s_y within 1σ (σ 0.24-0.29 %) but s_x on seed 4 (−0.55 ± 0.25 %, true
−0.04); x_c and the hard iron unchanged (x_c +0.2..+0.8 cm; hard iron x on seed 2 −0.149
± 0.027 µT either way: that one is the gyro's scale and axis errors, −1.1σ without them).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.config.smoother import SmootherConfig, load_smoother_config
from gnss_ins.factors.residuals import ACCEL_SCALE, HARD, XC
from gnss_ins.sim.simulate import as_read, simulate
from gnss_ins.smoother.consistency import calibration_truth
from gnss_ins.smoother.drive import smooth_recording

SIM_TOML = Path(__file__).resolve().parents[1] / "configs" / "smoother-sim.toml"
HELD = (1e-8, 1e-8, 1e-8)  # the prior σ that holds the scale at zero


def run(seed: int, minutes: float, scale_z: float, scfg: SmootherConfig) -> dict[str, float]:
    cfg = resolve_sim_config("city", duration_s=minutes * 60.0, seed=seed)
    imu = dataclasses.replace(cfg.imu, accel_scale_error=(0.0, 0.0, scale_z))
    r = simulate(dataclasses.replace(cfg, imu=imu))
    pb, sol, _, _ = smooth_recording(as_read(r), scfg)
    truth = calibration_truth(pb, sol, r.truth, r.params)
    sc = sol.sigma_calib if sol.sigma_calib is not None else np.full(len(sol.calib), np.nan)
    sz = ACCEL_SCALE.start + 2
    g = float(r.params["gravity_mps2"])
    b_true = float(r.params["imu_bias"]["accel_mean_mps2"][2])
    b_est = float(sol.bias[:, 2].mean())
    return {
        "scale_z": float(sol.calib[sz]),
        "scale_z_sigma": float(sc[sz]),
        "scale_z_true": float(truth[sz]),
        "bias_z": b_est,
        "bias_z_true": b_true,
        "effective_bias_z_error": (b_est - sol.calib[sz] * g) - (b_true - truth[sz] * g),
        "x_c_error_m": float(sol.calib[XC] - truth[XC]),
        "x_c_sigma_m": float(sc[XC]),
        "hard_x_error_ut": float((sol.calib[HARD][0] - truth[HARD][0]) * 1e6),
        "hard_y_error_ut": float((sol.calib[HARD][1] - truth[HARD][1]) * 1e6),
        "hard_x_sigma_ut": float(sc[HARD][0] * 1e6),
        "hard_y_sigma_ut": float(sc[HARD][1] * 1e6),
        "scale_x": float(sol.calib[ACCEL_SCALE.start]),
        "scale_x_sigma": float(sc[ACCEL_SCALE.start]),
        "scale_x_true": float(truth[ACCEL_SCALE.start]),
        "scale_y": float(sol.calib[ACCEL_SCALE.start + 1]),
        "scale_y_sigma": float(sc[ACCEL_SCALE.start + 1]),
        "scale_y_true": float(truth[ACCEL_SCALE.start + 1]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--scale-z", type=float, default=0.02)
    args = ap.parse_args()
    base = load_smoother_config(SIM_TOML)
    held = dataclasses.replace(
        base, imu=dataclasses.replace(base.imu, accel_scale_prior_sigma=HELD)
    )
    for seed in (int(s) for s in args.seeds.split(",")):
        for name, scfg in (("held at 0", held), ("estimated", base)):
            m = run(seed, args.minutes, args.scale_z, scfg)
            print(
                f"seed {seed} scale {name}: s_z {100 * m['scale_z']:+.3f} ± "
                f"{100 * m['scale_z_sigma']:.3f} % (true {100 * m['scale_z_true']:+.3f}); "
                f"s_x {100 * m['scale_x']:+.3f} ± {100 * m['scale_x_sigma']:.3f} % "
                f"(true {100 * m['scale_x_true']:+.3f}); s_y {100 * m['scale_y']:+.3f} ± "
                f"{100 * m['scale_y_sigma']:.3f} % (true {100 * m['scale_y_true']:+.3f}); "
                f"b_z {m['bias_z']:+.4f} (true {m['bias_z_true']:+.4f}) m/s²; "
                f"b_z − s_z g error {m['effective_bias_z_error']:+.4f} m/s²; "
                f"x_c error {100 * m['x_c_error_m']:+.2f} cm (σ {100 * m['x_c_sigma_m']:.2f}); "
                f"hard iron error x {m['hard_x_error_ut']:+.3f} (σ {m['hard_x_sigma_ut']:.3f}), "
                f"y {m['hard_y_error_ut']:+.3f} (σ {m['hard_y_sigma_ut']:.3f}) µT",
                flush=True,
            )


if __name__ == "__main__":
    main()
