"""Is the smoother's uncertainty honest? Errors against a simulated truth, divided by σ.

For a consistent estimator the normalised error e/σ of every quantity has unit RMS over a
drive (the states) and lies within ±3 in 99.7 % of drives (the calibration, one number per
drive). Here:

* states: east, north (the IMU position, from the marginal's ENU σ) and heading (the IMU's
  x axis) at every state, RMS(e/σ) per component;
* calibration: each unknown of :data:`gnss_ins.factors.residuals.CALIB` against its true value
  from ``truth.json``: the antenna in the IMU's axes, the latency, x_c, the rear-axle slip
  (0 for drives simulated before it existed), the pitch centre (0: the simulated body
  pitches with the road's grade only, about the rear axle), the mounting in the
  estimators' convention (:func:`gnss_ins.conventions.mount_yaw_pitch_deg`), and the
  magnetometer correction that best explains the truth's noise-free field in the heading
  factor's own terms (fitted with the estimate's soft-iron scale: heading cannot see it),
  and the accelerometer's scale error 1/K_kk − 1 of the simulated f_m = K f (its diagonal;
  the axes' non-orthogonality is not estimated).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins.config.sim import SimConfig, resolve_sim_config
from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.conventions import enu_R_flu_from_vn_ypr
from gnss_ins.eval.metrics import trajectory_at
from gnss_ins.factors.problem import Problem
from gnss_ins.factors.residuals import (
    ACCEL_SCALE,
    ARM,
    CALIB,
    HARD,
    LATENCY,
    MOUNT,
    N_CALIB,
    PITCH_CENTRE,
    SLIP,
    SOFT,
    XC,
    mag_heading_residual,
)
from gnss_ins.series import Trajectory
from gnss_ins.sim.simulate import as_read, simulate
from gnss_ins.smoother.drive import smooth_recording
from gnss_ins.smoother.solve import Solution

FloatArray = NDArray[np.float64]


def state_consistency(pb: Problem, sol: Solution, truth: Trajectory) -> dict[str, float]:
    """RMS(error/σ) of east, north and heading over the states (and the RMS errors)."""
    if sol.sigma_p is None or sol.sigma_heading_rad is None:
        raise ValueError("the solution has no marginals (solver.marginals = false)")
    stamps = pb.stamps_ns
    inside = (stamps >= truth.stamp_ns[0]) & (stamps <= truth.stamp_ns[-1])
    pos, head = trajectory_at(truth, stamps[inside], pb.frame)
    e = sol.p[inside, :2] - pos[:, :2]
    R = sol.R[inside]
    heading = np.degrees(np.arctan2(R[:, 0, 0], R[:, 1, 0]))
    eh = np.radians((heading - head + 180.0) % 360.0 - 180.0)
    zs = {
        "east": e[:, 0] / sol.sigma_p[inside, 0],
        "north": e[:, 1] / sol.sigma_p[inside, 1],
        "heading": eh / sol.sigma_heading_rad[inside],
    }
    out = {f"{k}_nees": float(np.sqrt(np.mean(z**2))) for k, z in zs.items()}
    out |= {
        "east_rmse_m": float(np.sqrt(np.mean(e[:, 0] ** 2))),
        "north_rmse_m": float(np.sqrt(np.mean(e[:, 1] ** 2))),
        "heading_rmse_deg": float(np.degrees(np.sqrt(np.mean(eh**2)))),
        "east_sigma_rms_m": float(np.sqrt(np.mean(sol.sigma_p[inside, 0] ** 2))),
        "north_sigma_rms_m": float(np.sqrt(np.mean(sol.sigma_p[inside, 1] ** 2))),
        "heading_sigma_rms_deg": float(
            np.degrees(np.sqrt(np.mean(sol.sigma_heading_rad[inside] ** 2)))
        ),
    }
    return out


def _mag_truth(pb: Problem, sol: Solution, truth: Trajectory, params: dict[str, Any]) -> FloatArray:
    """(hard x, hard y, s_xx, s_yy, s_xy) that make the truth's noise-free field point to
    magnetic north in the heading factor, at the estimate's soft-iron scale s_xx + s_yy."""
    mag = params["mag"]
    stamps = pb.stamps_ns
    k = np.searchsorted(truth.stamp_ns, stamps).clip(0, len(truth.stamp_ns) - 1)
    R = enu_R_flu_from_vn_ypr(truth.heading_deg[k], truth.pitch_deg[k], truth.roll_deg[k])
    field = np.array(mag["earth_field_enu_t"])
    m_true = np.einsum("nji,j->ni", R, field) @ np.array(mag["soft_iron"]).T + np.array(
        mag["hard_iron_t"]
    )
    A_inv: FloatArray = np.linalg.inv(pb.mag_model.soft_iron).astype(np.float64)
    c = sol.calib.copy()
    hx, hy = range(HARD.start, HARD.stop)
    sxx, syy, sxy = range(SOFT.start, SOFT.stop)
    scale = c[sxx] + c[syy]
    # Unknowns: hard x, hard y, the soft-iron difference d = s_xx − s_yy, and s_xy.
    for _ in range(20):
        r, _, J = mag_heading_residual(
            R, m_true, A_inv, pb.mag_model.hard_iron_t, pb.declination_rad, c
        )
        Jd = np.column_stack(
            [J[:, 0, hx], J[:, 0, hy], (J[:, 0, sxx] - J[:, 0, syy]) / 2, J[:, 0, sxy]]
        )
        step = np.linalg.lstsq(Jd, -r, rcond=None)[0]
        c[hx] += step[0]
        c[hy] += step[1]
        d = c[sxx] - c[syy] + step[2]
        c[sxx], c[syy] = (scale + d) / 2, (scale - d) / 2
        c[sxy] += step[3]
        if np.abs(step).max() < 1e-12:
            break
    out: FloatArray = c[HARD.start : SOFT.stop]
    return out


def calibration_truth(
    pb: Problem, sol: Solution, truth: Trajectory, params: dict[str, Any]
) -> FloatArray:
    """The true value of every calibration unknown (:data:`CALIB`), see the docstring."""
    c = np.full(N_CALIB, np.nan)
    c[ARM] = params["imu_p_antenna_m"]
    c[LATENCY] = params["gnss"]["latency_s"]
    c[XC] = params["x_c_m"]
    c[SLIP] = params.get("rear_slip_s", 0.0)  # drives simulated before the slip had none
    c[PITCH_CENTRE] = 0.0  # the simulated body pitches with the road only: about the rear axle
    m = params["imu_mounting"]
    c[MOUNT] = np.radians([m["mount_yaw_deg"], m["mount_pitch_deg"]])
    c[HARD.start : SOFT.stop] = _mag_truth(pb, sol, truth, params)
    if "imu_errors" in params:  # measured = K true: f = (1 + s) f_m with 1 + s = 1 / K_kk
        c[ACCEL_SCALE] = 1.0 / np.diag(np.array(params["imu_errors"]["accel_K"])) - 1.0
    return c


def calibration_z(
    pb: Problem, sol: Solution, truth: Trajectory, params: dict[str, Any]
) -> dict[str, float]:
    """(estimate − truth) / σ for every calibration unknown, by name."""
    if sol.sigma_calib is None:
        raise ValueError("the solution has no marginals (solver.marginals = false)")
    z = (sol.calib - calibration_truth(pb, sol, truth, params)) / sol.sigma_calib
    return {name: float(z[k]) for k, name in enumerate(CALIB)}


def pooled(values: list[float]) -> float:
    """RMS of several drives' RMS(e/σ) (each drive weighted alike)."""
    return float(np.sqrt(np.mean(np.square(values))))


def without_imu_errors(cfg: SimConfig) -> SimConfig:
    """The drive with the IMU's scale-factor and axis errors switched off."""
    imu = dataclasses.replace(
        cfg.imu,
        gyro_scale_sigma=0.0,
        accel_scale_sigma=0.0,
        gyro_misalignment_sigma_deg=0.0,
        accel_misalignment_sigma_deg=0.0,
    )
    return dataclasses.replace(cfg, imu=imu)


def simulated_consistency(
    seed: int, minutes: float, scfg: SmootherConfig, imu_errors: bool = False
) -> tuple[dict[str, float], dict[str, float]]:
    """Smooth a simulated city drive (no calibration file): :func:`state_consistency` and
    :func:`calibration_z`. ``imu_errors`` keeps the IMU's scale-factor and axis errors,
    which the smoother does not model."""
    cfg = resolve_sim_config("city", duration_s=minutes * 60.0, seed=seed)
    cfg = cfg if imu_errors else without_imu_errors(cfg)
    r = simulate(cfg)
    pb, sol, _, _ = smooth_recording(as_read(r), scfg)
    return state_consistency(pb, sol, r.truth), calibration_z(pb, sol, r.truth, r.params)
