r"""The smoothed trajectory: the states as a :class:`Trajectory`, and the pose between them.

States sit at the fixes (1 Hz); ``smooth --rate HZ`` writes the trajectory at HZ. Between
state i (time t_i) and state i+1, the pose at τ comes from state i through the IMU
increments ΔR(τ), ΔV(τ) of :mod:`gnss_ins.factors.dense` (the propagation the
non-holonomic rows use, with state i's optimised bias):

.. math::

    R(τ) = R_i ΔR(τ), \qquad v(τ) = v_i + g (τ − t_i) + R_i ΔV(τ), \qquad
    p(τ_k) = p(τ_{k−1}) + ½ (v(τ_{k−1}) + v(τ_k)) (τ_k − τ_{k−1})

(g = −g·e_z in ENU; τ_{−1} = t_i). The increments are taken on a grid at a whole multiple
of HZ no coarser than the IMU, so each step spans at most two IMU sample pairs; over one
pair the trapezoid is exactly the preintegration's position update (constant specific
force over the pair), over two it differs at third order (½ h₁h₂ Δa, micrometres).

The optimised state i+1 differs from state i's prediction through the interval's
preintegrated IMU (GTSAM's, the IMU factor's own) by the factor's residual: Δp, Δv and
δφ = Log(R̂ᵀ_{i+1} R_{i+1}). It is spread linearly over the interval, α = (τ − t_i) /
(t_{i+1} − t_i):

.. math::

    p ← p + α Δp, \qquad v ← v + α Δv, \qquad R ← R \, \mathrm{Exp}(α δφ),

so the trajectory passes through every state exactly and is continuous at them. The σ
columns are interpolated linearly in time between the states.

``trajectory.csv`` holds this trajectory on the common output grid
(:func:`gnss_ins.io.trajectory.output_grid`, the baseline's too, so evo associates the two
estimators pose for pose): :func:`grid_trajectory` propagates it at (at least) the IMU's
rate and takes each grid stamp between the two propagated rows around it, the position
by cubic Hermite interpolation on their positions and velocities, the velocity linearly,
the attitude along the geodesic R_a Exp(s Log(R_aᵀ R_b)). Over one IMU step (25 ms at
40 Hz) that adds micrometres; on a uniform IMU the grid falls on the propagated rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.conventions import (
    NS_PER_S,
    enu_R_flu_from_vn_ypr,
    heading_deg_from_enu_yaw,
    seconds_since,
    so3_log,
    vn_ypr_from_enu_R_flu,
)
from gnss_ins.errors import ConfigError
from gnss_ins.factors.dense import propagate, so3_exp, sub_samples
from gnss_ins.factors.imu import imu_prediction
from gnss_ins.factors.problem import Problem
from gnss_ins.factors.residuals import ACCEL_SCALE, preintegration_bias
from gnss_ins.io.trajectory import output_grid
from gnss_ins.series import ImuSeries, Trajectory
from gnss_ins.smoother.solve import Solution

FloatArray = NDArray[np.float64]


def trajectory_of(
    pb: Problem, stamp_ns: NDArray[np.int64], R: FloatArray, p: FloatArray, v: FloatArray
) -> Trajectory:
    """A trajectory of the IMU from poses ``enu_R_imu`` (N,3,3), positions and velocities
    (N,3) in the problem's ENU frame at ``stamp_ns`` (heading of the IMU's x axis)."""
    lat, lon, alt = pb.frame.to_geodetic(p)
    yaw, pitch, roll = vn_ypr_from_enu_R_flu(R)
    heading = heading_deg_from_enu_yaw(np.radians(90.0 - yaw))
    origin = (pb.frame.lat_deg, pb.frame.lon_deg, pb.frame.alt_m)
    return Trajectory(stamp_ns, p, lat, lon, alt, v, heading, pitch, roll, origin)


def state_sigmas(sol: Solution) -> dict[str, FloatArray]:
    """The σ columns of trajectory.csv at the states (empty without marginals)."""
    if sol.sigma_p is None or sol.sigma_heading_rad is None:
        return {}
    return {
        "sigma_east_m": sol.sigma_p[:, 0],
        "sigma_north_m": sol.sigma_p[:, 1],
        "sigma_up_m": sol.sigma_p[:, 2],
        "sigma_heading_deg": np.degrees(sol.sigma_heading_rad),
    }


def check_rate(rate_hz: float) -> None:
    """Raise :class:`ConfigError` unless ``rate_hz`` is a positive finite number."""
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ConfigError(f"--rate {rate_hz}: expected a positive number of rows per second")


@dataclass(frozen=True)
class RateTrajectory:
    """The smoothed trajectory at a rate, with its σ columns and where the states are."""

    trajectory: Trajectory
    sigma: dict[str, FloatArray]  # the columns of :func:`state_sigmas`, at every row
    state: NDArray[np.intp]  # (M,) the interval's first state of each row
    at_state: NDArray[np.bool_]  # (M,) the row is a state


def _state_mismatch(pb: Problem, sol: Solution) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Δp, Δv, δφ of each interval: state i+1 against its prediction from state i
    (:func:`gnss_ins.factors.imu.imu_prediction`, GTSAM's ``predict``)."""
    b_pre = preintegration_bias(sol.bias[:-1], sol.calib[ACCEL_SCALE], pb.accel_mean_mps2)
    pred = imu_prediction(sol.R[:-1], sol.p[:-1], sol.v[:-1], b_pre, pb.imu_deltas)
    dphi = so3_log(np.swapaxes(pred.R, 1, 2) @ sol.R[1:])
    return sol.p[1:] - pred.p, sol.v[1:] - pred.v, dphi


def rate_trajectory(pb: Problem, sol: Solution, imu: ImuSeries, rate_hz: float) -> RateTrajectory:
    """The smoothed trajectory at ``rate_hz`` (rows at each state and at t_i + k/rate_hz in
    between, module docstring); at or below the state rate, the states alone.

    Args:
        pb, sol: the solved problem.
        imu: the IMU series the problem was built from (body FLU).
        rate_hz: rows per second between the states, > 0.

    Raises:
        ConfigError: ``rate_hz`` is not a positive finite number.
    """
    check_rate(rate_hz)
    n = len(pb.t_s)
    t = pb.t_s
    sig_states = state_sigmas(sol)
    gaps = np.diff(t)
    if n < 2 or rate_hz * float(np.max(gaps)) < 1.25:  # no room for a row between states
        idx = np.arange(n)
        return RateTrajectory(
            trajectory_of(pb, pb.stamps_ns, sol.R, sol.p, sol.v),
            sig_states,
            idx,
            np.ones(n, dtype=bool),
        )
    imu_t = seconds_since(imu.stamp_ns, pb.t0_ns)
    imu_rate = 1.0 / float(np.median(np.diff(imu_t)))
    per_row = max(1, int(np.ceil(imu_rate / rate_hz - 1e-6)))  # grid steps per output row
    ss = sub_samples(
        imu_t, imu.gyro_radps, imu.accel_mps2, t, per_row * rate_hz, np.ones(n - 1, dtype=bool)
    )
    dR, dV = propagate(ss, sol.bias[:, 0:3], sol.bias[:, 3:6], sol.calib[ACCEL_SCALE])
    i = ss.state
    dt = ss.dt_s
    gravity = np.array([0.0, 0.0, -pb.gravity_mps2])
    R = sol.R[i] @ dR
    v = sol.v[i] + dt[:, None] * gravity + np.einsum("kij,kj->ki", sol.R[i], dV)
    # Positions: the trapezoid along each interval, composed in the increments' order.
    first = ss.prev < 0
    v_prev = np.where(first[:, None], sol.v[i], v[ss.prev])
    h = dt - np.where(first, 0.0, dt[ss.prev])
    step = 0.5 * (v_prev + v) * h[:, None]
    p = np.empty_like(v)
    for level in ss.levels:
        back = ss.prev[level]
        base = np.where((back < 0)[:, None], sol.p[i[level]], p[np.maximum(back, 0)])
        p[level] = base + step[level]
    # Spread each interval's mismatch with the next state linearly over it.
    dp, dv, dphi = _state_mismatch(pb, sol)
    alpha = dt / gaps[i]
    p = p + alpha[:, None] * dp[i]
    v = v + alpha[:, None] * dv[i]
    R = R @ so3_exp(alpha[:, None] * dphi[i])
    # The output rows: every per_row-th grid point, not within a quarter row of the next state.
    k = np.round(dt * per_row * rate_hz).astype(np.int64)
    keep = (k % per_row == 0) & (t[i] + dt < t[i + 1] - 0.25 / rate_hz)
    i, dt, alpha, R, p, v = i[keep], dt[keep], alpha[keep], R[keep], p[keep], v[keep]
    # States and rows between them, in time order.
    all_i = np.concatenate([np.arange(n), i])
    all_dt = np.concatenate([np.zeros(n), dt])
    order = np.lexsort((all_dt, all_i))
    all_i, all_dt = all_i[order], all_dt[order]
    R_all = np.concatenate([sol.R, R])[order]
    p_all = np.concatenate([sol.p, p])[order]
    v_all = np.concatenate([sol.v, v])[order]
    stamps = pb.t0_ns + np.round((t[all_i] + all_dt) * NS_PER_S).astype(np.int64)
    a_all = np.concatenate([np.zeros(n), alpha])[order]
    nxt = np.minimum(all_i + 1, n - 1)
    sigma = {
        name: (1.0 - a_all) * col[all_i] + a_all * col[nxt] for name, col in sig_states.items()
    }
    return RateTrajectory(
        trajectory_of(pb, stamps, R_all, p_all, v_all), sigma, all_i, all_dt == 0.0
    )


@dataclass(frozen=True)
class GridTrajectory:
    """The smoothed trajectory on the output grid, with its σ columns."""

    trajectory: Trajectory
    sigma: dict[str, FloatArray]


def grid_trajectory(pb: Problem, sol: Solution, imu: ImuSeries, rate_hz: float) -> GridTrajectory:
    """The smoothed trajectory at the stamps of :func:`output_grid` (``rate_hz`` rows per s
    from the first IMU stamp; module docstring) that lie between the first and last state.

    Raises:
        ConfigError: ``rate_hz`` is not a positive finite number.
    """
    check_rate(rate_hz)
    imu_rate = 1.0 / float(np.median(np.diff(imu.stamp_ns))) * NS_PER_S
    fine = rate_trajectory(pb, sol, imu, max(rate_hz, imu_rate))
    ft = fine.trajectory
    grid = output_grid(imu.stamp_ns, rate_hz)
    grid = grid[(grid >= ft.stamp_ns[0]) & (grid <= ft.stamp_ns[-1])]
    a = np.clip(np.searchsorted(ft.stamp_ns, grid, side="right") - 1, 0, len(ft) - 2)
    b = a + 1
    h = (ft.stamp_ns[b] - ft.stamp_ns[a]).astype(np.float64) / NS_PER_S
    s = (grid - ft.stamp_ns[a]).astype(np.float64) / NS_PER_S / h
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    p, v = ft.enu_m, ft.vel_enu_mps
    pos = (
        h00[:, None] * p[a]
        + (h10 * h)[:, None] * v[a]
        + h01[:, None] * p[b]
        + (h11 * h)[:, None] * v[b]
    )
    vel = (1.0 - s)[:, None] * v[a] + s[:, None] * v[b]
    R = enu_R_flu_from_vn_ypr(ft.heading_deg, ft.pitch_deg, ft.roll_deg)  # heading = VN yaw
    Rg = R[a] @ so3_exp(s[:, None] * so3_log(np.swapaxes(R[a], 1, 2) @ R[b]))
    sigma = {k: (1.0 - s) * col[a] + s * col[b] for k, col in fine.sigma.items()}
    return GridTrajectory(trajectory_of(pb, grid, Rg, pos, vel), sigma)
