"""The project's own factors, vectorised in numpy: residuals and Jacobians.

Each state i holds the IMU's pose (R_i = enu_R_imu, p_i in ENU) and ENU velocity v_i, with
GTSAM's perturbations R ← R·Exp(δθ), p ← p + R·δt, v ← v + δv (Pose3 tangent [δθ, δt]).
One global calibration vector ``c`` (:data:`CALIB`) holds everything constant over a drive:

    c[0:3]  body_p_antenna (m, IMU frame)        c[3]  GNSS latency δ (s)
    c[4]    x_c (m)                              c[5:7] mounting yaw, pitch (rad)
    c[7:9]  hard-iron correction (T, body x, y)  c[9:12] soft-iron correction s_xx, s_yy, s_xy

Factors (residual r; Jacobians J_pose (m×6), J_vel (m×3), J_calib (m×9)):

GNSS with lever arm and latency. A fix stamped t (bag receive time) describes the instant
t − δ; the antenna then was at p + R·l − δ·(v + R·(ω × l)) + ½δ²·a (a: the IMU's ENU acceleration):
    r = p + R l − δ (v + R (ω × l)) + ½ δ² a − z

Non-holonomic (no lateral skid, no lift at the centre of rotation). The vehicle frame is the
IMU frame turned by M = (Rz(ψ_m)·Ry(θ_m))ᵀ; the IMU sits x_c ahead of the centre along the
vehicle's x, so the centre's velocity in vehicle axes is M·u − (M·ω) × (x_c, 0, 0) with
u = Rᵀ v; its y and z components are zero:
    r = S (M Rᵀ v − (M ω) × x_c e_x),   S = rows y, z

Non-holonomic between states (the same constraint at a time τ inside interval i): the IMU
increments from t_i to τ (ΔR, ΔV, bias-corrected) carry state i forward,
R(τ) = R_i ΔR, v(τ) = v_i + g (τ − t_i) + R_i ΔV, and r is the factor above at R(τ), v(τ).
Its Jacobians are taken with respect to state i and c (not the bias: the residual is exact
at the current bias, the step a Gauss-Newton one with that small term left out).

Magnetometer heading. The calibrated field m_c = (I + S) A⁻¹ (m − b − [c7, c8, 0]) (A, b
from the calibration, S the symmetric horizontal correction of c[9:12]) rotated to ENU,
n = R m_c, points to magnetic north, at azimuth D (declination) east of true north:
    r = wrap(atan2(n_E, n_N) − D)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

CALIB = (
    "arm_x_m",
    "arm_y_m",
    "arm_z_m",
    "latency_s",
    "x_c_m",
    "mount_yaw_rad",
    "mount_pitch_rad",
    "hard_iron_dx_t",
    "hard_iron_dy_t",
    "soft_iron_dxx",
    "soft_iron_dyy",
    "soft_iron_dxy",
)
N_CALIB = len(CALIB)
ARM, LATENCY, XC, MOUNT, HARD, SOFT = slice(0, 3), 3, 4, slice(5, 7), slice(7, 9), slice(9, 12)


def soft_iron_correction(c: FloatArray) -> FloatArray:
    """I + S, S the symmetric horizontal soft-iron correction (c[9:12] = s_xx, s_yy, s_xy)."""
    sxx, syy, sxy = c[SOFT]
    out: FloatArray = np.array([[1.0 + sxx, sxy, 0.0], [sxy, 1.0 + syy, 0.0], [0.0, 0.0, 1.0]])
    return out


def skew(v: FloatArray) -> FloatArray:
    """[v]× for vectors of shape (..., 3): (..., 3, 3)."""
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def _mv(M: FloatArray, v: FloatArray) -> FloatArray:
    out: FloatArray = (M @ v[..., None])[..., 0]
    return out


def mount_matrix(yaw_rad: float, pitch_rad: float) -> FloatArray:
    """M = (Rz(yaw)·Ry(pitch))ᵀ: IMU-frame vectors to vehicle axes."""
    cy, sy, cp, sp = np.cos(yaw_rad), np.sin(yaw_rad), np.cos(pitch_rad), np.sin(pitch_rad)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    out: FloatArray = (Rz @ Ry).T
    return out


def gnss_residual(
    R: FloatArray,
    p: FloatArray,
    v: FloatArray,
    omega: FloatArray,
    z: FloatArray,
    c: FloatArray,
    a_nav: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """GNSS factor for N fixes: (r (N,3), J_pose (N,3,6), J_vel (N,3,3), J_calib (N,3,9)).

    ``a_nav`` (N,3), the IMU's ENU acceleration at the state (a constant input), adds the
    second-order latency term ½δ²a (0.1 m for δ = 0.25 s at 3 m/s²).
    """
    n = len(p)
    arm, lat = c[ARM], c[LATENCY]
    wxl = np.cross(omega, arm)
    acc = np.zeros_like(p) if a_nav is None else a_nav
    r = p + _mv(R, arm) - lat * (v + _mv(R, wxl)) + 0.5 * lat**2 * acc - z
    J_pose = np.zeros((n, 3, 6))
    J_pose[:, :, 0:3] = -R @ skew(np.broadcast_to(arm, (n, 3))) + lat * (R @ skew(wxl))
    J_pose[:, :, 3:6] = R
    J_vel = np.broadcast_to(-lat * np.eye(3), (n, 3, 3)).copy()
    J_cal = np.zeros((n, 3, N_CALIB))
    J_cal[:, :, ARM] = R - lat * (R @ skew(omega))
    J_cal[:, :, LATENCY] = -(v + _mv(R, wxl)) + lat * acc
    return r, J_pose, J_vel, J_cal


def nhc_residual(
    R: FloatArray, v: FloatArray, omega: FloatArray, c: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Non-holonomic factor for N states: (r (N,2), J_pose (N,2,6), J_vel (N,2,3), J_calib)."""
    n = len(v)
    RT = np.swapaxes(R, -1, -2)
    u = _mv(RT, v)

    def value(cc: FloatArray, uu: FloatArray) -> FloatArray:
        M = mount_matrix(cc[MOUNT][0], cc[MOUNT][1])
        wv = omega @ M.T
        cor = uu @ M.T - np.cross(wv, np.array([cc[XC], 0.0, 0.0]))
        out: FloatArray = cor[:, 1:3]
        return out

    r = value(c, u)
    M = mount_matrix(c[MOUNT][0], c[MOUNT][1])
    SM = M[1:3]
    J_pose = np.zeros((n, 2, 6))
    J_pose[:, :, 0:3] = SM @ skew(u)
    J_vel = SM @ RT
    J_cal = np.zeros((n, 2, N_CALIB))
    wv = omega @ M.T
    J_cal[:, 0, XC] = -wv[:, 2]
    J_cal[:, 1, XC] = wv[:, 1]
    for k in (5, 6):  # mounting angles: central differences (two small evaluations)
        h = 1e-6
        cp, cm = c.copy(), c.copy()
        cp[k] += h
        cm[k] -= h
        J_cal[:, :, k] = (value(cp, u) - value(cm, u)) / (2 * h)
    return r, J_pose, J_vel, J_cal


def nhc_between_residual(
    R: FloatArray,
    v: FloatArray,
    dR: FloatArray,
    dV: FloatArray,
    dt: FloatArray,
    gravity: FloatArray,
    omega: FloatArray,
    c: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Non-holonomic factor at times inside intervals (module docstring), w.r.t. state i.

    Args:
        R, v: state i's attitude (N,3,3) and velocity (N,3) for each sub-sample.
        dR, dV: IMU increments from t_i to the sub-sample (N,3,3), (N,3).
        dt: τ − t_i (N,); gravity: the ENU gravity vector (3,); omega: the rate at τ.
    """
    R_tau = R @ dR
    v_tau = v + dt[:, None] * gravity[None, :] + _mv(R, dV)
    r, Jp_tau, Jv_tau, J_cal = nhc_residual(R_tau, v_tau, omega, c)
    J_pose = np.zeros_like(Jp_tau)
    # R_i Exp(φ) ΔR = R(τ) Exp(ΔRᵀ φ); and v(τ) moves by −R_i [ΔV]× φ.
    J_pose[:, :, 0:3] = Jp_tau[:, :, 0:3] @ np.swapaxes(dR, -1, -2) - Jv_tau @ R @ skew(dV)
    return r, J_pose, Jv_tau, J_cal


def wrap_rad(a: FloatArray) -> FloatArray:
    out: FloatArray = (a + np.pi) % (2 * np.pi) - np.pi
    return out


def mag_heading_residual(
    R: FloatArray,
    m_t: FloatArray,
    A_inv: FloatArray,
    b_t: FloatArray,
    declination_rad: float,
    c: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Magnetometer heading factor for N states: (r (N,), J_pose (N,1,6), J_calib (N,1,12))."""
    n = len(m_t)
    b = b_t + np.array([c[HARD][0], c[HARD][1], 0.0])
    K = soft_iron_correction(c) @ A_inv
    mc = (m_t - b) @ K.T
    nav = _mv(R, mc)
    e, nn = nav[:, 0], nav[:, 1]
    r = wrap_rad(np.arctan2(e, nn) - declination_rad)
    h2 = e**2 + nn**2
    g = np.stack([nn / h2, -e / h2, np.zeros(n)], axis=-1)  # d atan2(E, N) / d(E, N, U)
    J_pose = np.zeros((n, 1, 6))
    J_pose[:, 0, 0:3] = (g[:, None, :] @ (-R @ skew(mc)))[:, 0, :]
    J_cal = np.zeros((n, 1, N_CALIB))
    dn_db = -R @ K  # (N, 3, 3)
    J_cal[:, 0, HARD] = (g[:, None, :] @ dn_db)[:, 0, 0:2]
    # Soft-iron correction: n = R (I + S) u with u = A⁻¹ (m − b); ∂S/∂(sxx, syy, sxy) below.
    u = (m_t - b) @ A_inv.T
    for k, dS in (
        (9, [[1, 0, 0], [0, 0, 0], [0, 0, 0]]),
        (10, [[0, 0, 0], [0, 1, 0], [0, 0, 0]]),
        (11, [[0, 1, 0], [1, 0, 0], [0, 0, 0]]),
    ):
        dn = _mv(R, u @ np.array(dS, dtype=np.float64).T)
        J_cal[:, 0, k] = np.sum(g * dn, axis=1)
    return r, J_pose, J_cal
