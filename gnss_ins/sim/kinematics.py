"""Vehicle kinematics: the rigid-body motion of the car and what the IMU point feels.

The car's centre of rotation (rear axle) moves along the path with speed s and without lift.
Its velocity is s·T, T the path's unit tangent. The attitude is R = Rz(ψ_b)·Ry(−θ)·Rx(φ)
(body FLU to ENU) with θ the road grade (nose up positive) and φ the body roll (right side
down positive; the car leans out of turns by ``roll_per_lateral_accel_deg`` per m/s² of
lateral acceleration a_lat = s²κ, κ the path curvature, positive to the left).

Rear-axle slip (``vehicle.rear_slip_s`` = k, s): the rear tyres slide outward of a turn, the
axle's lateral velocity (body y) being −k·a_lat = −k s²κ (to the right in a left turn). The
body then points into the turn of its course by the slip angle χ = −arcsin(k s κ): the body
yaw is ψ_b = ψ − χ with ψ the path heading, so that on level ground the centre's velocity in
body axes is s (cos χ, sin χ, 0) = (s cos χ, −k s²κ, 0). Without slip (k = 0) χ = 0, the body
follows the path heading and the centre has no lateral velocity. For a body point r (the IMU
at (x_c, y, z)), with P = Rz(ψ)·Ry(−θ)·Rx(φ) the path's frame (P = R without slip), ω_P its
rate and ω_b the body's:

    ω_b   from the Euler rates:  [φ̇,0,0] + Rx(φ)ᵀ[0,−θ̇,0] + Rx(φ)ᵀRy(−θ)ᵀ[0,0,ψ̇_b]
    a_cor = P (ṡ e_x + s ω_P × e_x)        (the centre's ENU acceleration; v_cor = s P e_x)
    f_imu = Rᵀ a_cor + ω̇_b × r + ω_b × (ω_b × r) + Rᵀ [0, 0, g]   (specific force)
    v_imu = v_cor + R (ω_b × r),   p_imu = p_cor + R r

ψ̇ = sκ, ψ̇_b = ψ̇ − χ̇ with χ̇ = −k (ṡκ + s²κ') / √(1 − (k s κ)²), θ̇ = sθ', φ̇ follow
analytically; ω̇_b is a central difference of the analytic ω_b (step 1e-4 s, error ~1e-9).
The centre's position is the only numerical integral: p(σ) = ∫ (cos θ cos ψ, cos θ sin ψ,
sin θ) dσ by Simpson's rule on a 0.25 m grid, read back by cubic Hermite interpolation with
the exact derivative (error < 1e-7 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.config.sim import SimConfig
from gnss_ins.errors import ConfigError
from gnss_ins.sim.scenario import Path, SpeedPlan

FloatArray = NDArray[np.float64]
_H_S = 1e-4  # time step of the ω̇ central difference
_GRID_M = 0.25  # arc-length grid of the position integral
MAX_SLIP_SINE = 0.25  # sin of the largest slip angle (14°) a rear_slip_s may give


@dataclass(frozen=True)
class Motion:
    """Truth at sample times t (s since start)."""

    t_s: FloatArray
    enu_R_body: NDArray[np.float64]  # (N, 3, 3)
    omega_body_radps: FloatArray  # (N, 3)
    omega_dot_body_radps2: FloatArray  # (N, 3)
    p_cor_enu_m: FloatArray  # (N, 3) centre of rotation
    v_cor_enu_mps: FloatArray
    speed_mps: FloatArray
    accel_body_mps2: FloatArray  # (N, 3) acceleration of the centre of rotation, body axes


class Kinematics:
    """Evaluates the configured scenario's motion at any times."""

    def __init__(self, cfg: SimConfig, path: Path, plan: SpeedPlan) -> None:
        self.cfg = cfg
        self.path = path
        self.plan = plan
        self.theta_max = float(np.radians(cfg.terrain.grade_max_deg))
        self.wavelength = cfg.terrain.grade_wavelength_m
        self.k_roll = float(np.radians(cfg.terrain.roll_per_lateral_accel_deg))
        self.slip_s = float(cfg.vehicle.rear_slip_s)
        self._build_position_table()

    # grade θ(σ) and its derivative
    def _grade(self, sigma: FloatArray) -> tuple[FloatArray, FloatArray]:
        if self.theta_max == 0.0:
            z = np.zeros_like(sigma)
            return z, z
        w = 2 * np.pi / self.wavelength
        return self.theta_max * np.sin(w * sigma), self.theta_max * w * np.cos(w * sigma)

    def _tangent(self, sigma: FloatArray) -> FloatArray:
        psi, _, _ = self.path.evaluate(sigma)
        theta, _ = self._grade(sigma)
        c = np.cos(theta)
        return np.stack([c * np.cos(psi), c * np.sin(psi), np.sin(theta)], axis=-1)

    def _build_position_table(self) -> None:
        n = max(2, int(np.ceil(self.path.length_m / _GRID_M)) + 1)
        grid = np.linspace(0.0, self.path.length_m, n)
        h = grid[1] - grid[0]
        f0 = self._tangent(grid)
        fm = self._tangent(grid[:-1] + h / 2)
        steps = h / 6 * (f0[:-1] + 4 * fm + f0[1:])
        self._grid = grid
        self._h = h
        self._pos = np.vstack([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
        self._der = f0

    def _position(self, sigma: FloatArray) -> FloatArray:
        """Cubic Hermite interpolation of the integrated path at σ."""
        s = np.clip(sigma, 0.0, self.path.length_m)
        i = np.clip((s / self._h).astype(np.int64), 0, len(self._grid) - 2)
        u = ((s - self._grid[i]) / self._h)[:, None]
        h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
        h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
        p: FloatArray = (
            h00 * self._pos[i]
            + h10 * self._h * self._der[i]
            + h01 * self._pos[i + 1]
            + h11 * self._h * self._der[i + 1]
        )
        return p

    def _attitude_and_rate(
        self, t: FloatArray, path_frame: bool = True
    ) -> tuple[NDArray[np.float64], FloatArray, dict[str, FloatArray]]:
        """Body attitude R and rate ω_b at t; ``aux`` holds σ, s, ṡ and, with slip and
        ``path_frame``, the path's frame P and rate ω_P (module docstring)."""
        sigma, s, sdot = self.plan.evaluate(t)
        psi, kappa, dkappa = self.path.evaluate(sigma)
        theta, dtheta = self._grade(sigma)
        phi = self.k_roll * s**2 * kappa
        phidot = self.k_roll * (2 * s * sdot * kappa + s**3 * dkappa)
        psidot = s * kappa
        thetadot = s * dtheta
        aux = {"sigma": sigma, "s": s, "sdot": sdot}
        if self.slip_s == 0.0:
            R, w = _euler_attitude_and_rate(psi, psidot, theta, thetadot, phi, phidot)
            return R, w, aux
        ks = self.slip_s * s * kappa
        if np.abs(ks).max() > MAX_SLIP_SINE:
            raise ConfigError(
                f"vehicle.rear_slip_s = {self.slip_s:g} s gives a slip angle of "
                f"{np.degrees(np.arcsin(min(float(np.abs(ks).max()), 1.0))):.0f}° in this "
                f"scenario's tightest turn (more than {np.degrees(np.arcsin(MAX_SLIP_SINE)):.0f}°"
                "): not a car on its tyres; use a few hundredths of a second"
            )
        chi = -np.arcsin(ks)
        chidot = -self.slip_s * (sdot * kappa + s**2 * dkappa) / np.sqrt(1.0 - ks**2)
        R, w = _euler_attitude_and_rate(psi - chi, psidot - chidot, theta, thetadot, phi, phidot)
        if path_frame:
            P, w_path = _euler_attitude_and_rate(psi, psidot, theta, thetadot, phi, phidot)
            aux.update(path_R=P, path_omega=w_path)
        return R, w, aux

    def motion(self, t_s: FloatArray) -> Motion:
        t = np.asarray(t_s, dtype=np.float64)
        R, w, aux = self._attitude_and_rate(t)
        _, w_plus, _ = self._attitude_and_rate(t + _H_S, path_frame=False)  # ω̇ by differences
        _, w_minus, _ = self._attitude_and_rate(t - _H_S, path_frame=False)
        wdot = (w_plus - w_minus) / (2 * _H_S)
        s, sdot = aux["s"], aux["sdot"]
        ex = np.zeros_like(w)
        ex[:, 0] = 1.0
        p = self._position(aux["sigma"])
        if self.slip_s == 0.0:  # no slip: the body is the path's frame
            accel_body = sdot[:, None] * ex + s[:, None] * np.cross(w, ex)
            v = s[:, None] * R[:, :, 0]
            return Motion(t, R, w, wdot, p, v, s, accel_body)
        P, w_path = aux["path_R"], aux["path_omega"]
        accel_path = sdot[:, None] * ex + s[:, None] * np.cross(w_path, ex)
        RT_P = np.swapaxes(R, -1, -2) @ P
        accel_body = (RT_P @ accel_path[..., None])[..., 0]
        v = s[:, None] * P[:, :, 0]
        return Motion(t, R, w, wdot, p, v, s, accel_body)


def _euler_attitude_and_rate(
    psi: FloatArray,
    psidot: FloatArray,
    theta: FloatArray,
    thetadot: FloatArray,
    phi: FloatArray,
    phidot: FloatArray,
) -> tuple[NDArray[np.float64], FloatArray]:
    """R = Rz(ψ)·Ry(−θ)·Rx(φ) and its body rate from the Euler angles' rates (rad, rad/s)."""
    beta, betadot = -theta, -thetadot
    ca, sa, cb, sb, cp, sp = (
        np.cos(phi),
        np.sin(phi),
        np.cos(beta),
        np.sin(beta),
        np.cos(psi),
        np.sin(psi),
    )
    z, o = np.zeros_like(psi), np.ones_like(psi)
    Rz = np.stack(
        [np.stack([cp, -sp, z], -1), np.stack([sp, cp, z], -1), np.stack([z, z, o], -1)], -2
    )
    Ry = np.stack(
        [np.stack([cb, z, sb], -1), np.stack([z, o, z], -1), np.stack([-sb, z, cb], -1)], -2
    )
    Rx = np.stack(
        [np.stack([o, z, z], -1), np.stack([z, ca, -sa], -1), np.stack([z, sa, ca], -1)], -2
    )
    R = Rz @ Ry @ Rx
    # ω_b = [φ̇,0,0] + Rxᵀ[0,β̇,0] + Rxᵀ Ryᵀ [0,0,ψ̇]
    RxT = np.swapaxes(Rx, -1, -2)
    RyT = np.swapaxes(Ry, -1, -2)
    w = np.stack([phidot, z, z], -1)
    w = w + (RxT @ np.stack([z, betadot, z], -1)[..., None])[..., 0]
    w = w + (RxT @ RyT @ np.stack([z, z, psidot], -1)[..., None])[..., 0]
    return R, w


def point_kinematics(
    m: Motion, body_p_point_m: FloatArray, gravity_mps2: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(specific force in body axes, ENU velocity, ENU position) of a body point.

    ``body_p_point_m`` is the point relative to the centre of rotation, body FLU.
    """
    r = np.broadcast_to(np.asarray(body_p_point_m, dtype=np.float64), m.omega_body_radps.shape)
    w, wd = m.omega_body_radps, m.omega_dot_body_radps2
    RT = np.swapaxes(m.enu_R_body, -1, -2)
    g_body = RT @ np.array([0.0, 0.0, gravity_mps2])
    f = m.accel_body_mps2 + np.cross(wd, r) + np.cross(w, np.cross(w, r)) + g_body
    v = m.v_cor_enu_mps + (m.enu_R_body @ np.cross(w, r)[..., None])[..., 0]
    p = m.p_cor_enu_m + (m.enu_R_body @ r[..., None])[..., 0]
    return f, v, p
