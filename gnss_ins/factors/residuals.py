"""The project's own factors, vectorised in numpy: residuals and Jacobians.

Each state i holds the IMU's pose (R_i = enu_R_imu, p_i in ENU) and ENU velocity v_i, with
GTSAM's perturbations R ← R·Exp(δθ), p ← p + R·δt, v ← v + δv (Pose3 tangent [δθ, δt]),
and the IMU bias b = (b_a, b_g) (GTSAM's ConstantBias, b ← b + δb): the body rate is
ω = ω_m − b_g and the ENU acceleration a = R (f_m − b_a) + g for the measured ω_m, f_m.
One global calibration vector ``c`` (:data:`CALIB_LAYOUT`: names, units and labels; the names
:data:`CALIB`) holds everything constant over a drive:

    c[0:3]  body_p_antenna (m, IMU frame)        c[3]  GNSS latency δ (s)
    c[4]    x_c (m)                              c[5:7] mounting yaw, pitch (rad)
    c[7:9]  hard-iron correction (T, body x, y)  c[9:12] soft-iron correction s_xx, s_yy, s_xy
    c[12]   rear-axle slip k (s; SLIP)           c[13:16] accelerometer scale error s per
                                                         IMU axis (ACCEL_SCALE, by name)
    c[16]   pitch centre d (m ahead of the rear axle; PITCH_CENTRE, by name)

The accelerometer's scale: the true specific force is f = (1 + s) ⊙ f_m − b_a, so wherever
the specific force enters (the antenna prediction's ½δ² a, the increments to the
non-holonomic sub-samples) it is f_m + s ⊙ f_m − b_a, with ∂f/∂s = diag(f_m). GTSAM's
preintegration between states sees the scale as an effective bias b_a − s ⊙ f̄, f̄ the
interval's mean measured specific force (:mod:`gnss_ins.smoother.solve`).

Factors (residual r; Jacobians J_pose (m×6), J_vel (m×3), J_bias (m×6), J_calib (m×N_CALIB),
each row with a Jacobian for every variable it depends on):

GNSS with lever arm and latency. A fix stamped t (bag receive time) describes the instant
t − δ; the antenna then was at p + R·l − δ·(v + R·(ω × l)) + ½δ²·a (:func:`antenna_enu`,
the one antenna prediction); e is the fix's correlated GNSS error state:
    r = p + R l − δ (v + R (ω × l)) + ½ δ² a − z + e
so ∂r/∂v = −δ I, ∂r/∂b_a = −½δ² R, ∂r/∂b_g = −δ R [l]×, ∂r/∂δθ = R (−[l]× + δ [ω × l]× −
½δ² [f]×) with f = (1 + s) ⊙ f_m − b_a, ∂r/∂s = ½δ² R diag(f_m).

Non-holonomic (no lift at the centre of rotation; sideways only by the rear tyres' slip).
The vehicle frame is the IMU frame turned by M = (Rz(ψ_m)·Ry(θ_m))ᵀ; the IMU sits x_c ahead
of the centre along the vehicle's x, so the centre's velocity in vehicle axes is
w = M·u − (M·ω) × (x_c, 0, 0) with u = Rᵀ v. Its z component is zero; its y component is
the rear axle's slip outward of the turn, −k·a_lat, in proportion to the lateral acceleration
a_lat (positive to the left, the way a left turn accelerates the car):
    r = S (M Rᵀ v − (M ω) × x_c e_x) + k a_lat e_y,   S = rows y, z,
    a_lat = (M u)_x (M ω)_z   (forward speed × yaw rate, vehicle axes)
so the IMU's lateral velocity is (M ω)_z (x_c − k (M u)_x): a slip the model lacked would be
an x_c falling with speed. The vertical row's lever is x_c − d: the body pitches about a
point d ahead of the rear axle (d = 0 where only the road's grade pitches the car; on its
springs it pitches about a point between the axles), so its z component is
    r_z = (M u)_z + (M ω)_y (x_c − d)
with ∂r_z/∂x_c = (M ω)_y, ∂r_z/∂d = −(M ω)_y, ∂r_z/∂b_g = −(x_c − d) M[1]. d is held at 0
unless ``nhc.estimate_pitch_centre``; estimated, x_c is seen by the lateral row alone and d
by the vertical row. The lateral acceleration is taken as forward speed × yaw rate rather
than the measured lateral specific force: that one also holds gravity through roll and road
camber, the accelerometer bias, ω̇ × r and the vibration (~0.25 m/s² per sample on
drive1), while u_x ω_z is smooth, and k u_x ω_z is the slip k s²κ of a car on a path of
curvature κ at speed s up to terms in k² (the body's yaw rate differs from the path's by the
slip angle's rate, u_x from s by its cosine). Jacobians of the slip term, with A = M[0]·u
and W = M[2]·ω:
    ∂/∂δθ = k W M[0] [u]×,  ∂/∂v = k W M[0] Rᵀ,  ∂/∂b_g = −k A M[2],  ∂/∂k = A W
(M[i] the i-th row of M), and the mounting angles through M (central differences, as for
the rest of the factor).

Non-holonomic between states (the same constraint at a time τ inside interval i): the IMU
increments from t_i to τ (ΔR, ΔV, bias-corrected) carry state i forward,
R(τ) = R_i ΔR, v(τ) = v_i + g (τ − t_i) + R_i ΔV, and r is the factor above at R(τ), v(τ).
Its Jacobians are taken with respect to state i, its bias (through ω(τ) and through the
increments: ΔR·Exp(∂ΔR/∂b_g δb_g), ΔV + ∂ΔV/∂b δb, :class:`Increments`) and c (the
accelerometer's scale through ΔV + ∂ΔV/∂s δs).

Magnetometer heading. The calibrated field m_c = (I + S) A⁻¹ (m − b − [c7, c8, 0]) (A, b
from the calibration, S the symmetric horizontal correction of c[9:12]) rotated to ENU,
n = R m_c, points to magnetic north, at azimuth D (declination) east of true north:
    r = wrap(atan2(n_E, n_N) − D)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.conventions import mount_matrix

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.intp] | NDArray[np.bool_]


@dataclass(frozen=True)
class CalibUnknown:
    """One entry of the calibration vector: its name, unit, how it is shown and written.

    ``name`` is the vector's name for it, the state's unit as its suffix (the keys of
    summary.json's ``calibration_observability`` and ``calibration_correlations``); ``unit``
    that unit ("" for a pure number). Shown, it is ``scale`` × the state's value in
    ``shown`` ("°", "µT", "%"), with ``decimals`` in a table. ``label`` names it in a
    sentence (the warnings), ``short`` in a correlated pair, ``row`` in the report's
    calibration table (:attr:`table_row`: the label where empty). ``summary``: summary.json's
    key for it (σ under :func:`sigma_key`), its value ``summary_scale`` × the state's in the
    key's unit; "" where summary.json writes it inside a vector. ``switches``: the smoother
    config's booleans (dotted keys) that must all be on for a run to estimate it (the
    magnetometer's unknowns also need its samples).
    """

    name: str
    unit: str
    shown: str
    scale: float
    decimals: int
    label: str
    short: str
    row: str = ""
    summary: str = ""
    summary_scale: float = 1.0
    switches: tuple[str, ...] = ()

    @property
    def table_row(self) -> str:
        """Its row's text in the report's calibration table."""
        return self.row or self.label

    def shown_from_summary(self, value: object) -> object:
        """A value read at its summary key, in the shown unit (anything not a number as is)."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            return value
        ratio = self.scale / self.summary_scale
        return value if ratio == 1.0 else value * ratio


_DEG = float(np.degrees(1.0))
_U = CalibUnknown
_NHC, _MAG = ("nhc.enabled",), ("mag.enabled",)
# The calibration vector c, in order (name, unit, shown unit, scale, decimals, label, short):
# every reader of c takes its layout, names, units and labels here.
# fmt: off
CALIB_LAYOUT = (
    *(_U(f"arm_{a}_m", "m", "m", 1.0, 3, f"antenna arm {a}", f"lever arm {a}",
         row=f"antenna lever arm {a} ({d})", switches=("gnss.estimate_arm",))
      for a, d in zip("xyz", ("forward", "left", "up"), strict=True)),
    _U("latency_s", "s", "s", 1.0, 3, "GNSS latency", "latency", summary="gnss_latency_s",
       switches=("gnss.estimate_latency",)),
    _U("x_c_m", "m", "m", 1.0, 3, "x_c", "x_c", summary="x_c_m",
       row="x_c (IMU ahead of the centre of rotation)", switches=_NHC),
    _U("mount_yaw_rad", "rad", "°", _DEG, 2, "IMU mounting yaw", "mounting yaw",
       summary="imu_mounting_yaw_deg", summary_scale=_DEG, switches=_NHC),
    _U("mount_pitch_rad", "rad", "°", _DEG, 2, "IMU mounting pitch", "mounting pitch",
       switches=_NHC),
    *(_U(f"hard_iron_d{a}_t", "T", "µT", 1e6, 3, f"hard-iron correction {a}", f"hard iron {a}",
         switches=_MAG) for a in "xy"),
    *(_U(f"soft_iron_d{a}", "", "", 1.0, 4, f"soft-iron correction s_{a}", f"soft iron s_{a}",
         switches=_MAG) for a in ("xx", "yy", "xy")),
    _U("rear_slip_s", "s", "ms", 1e3, 1, "rear-axle slip", "rear slip", summary="rear_slip_s",
       row="rear-axle slip (lateral velocity outward per lateral acceleration)", switches=_NHC),
    *(_U(f"accel_scale_{a}", "", "%", 100.0, 2, f"accelerometer scale error {a}",
         f"accel scale {a}") for a in "xyz"),
    _U("pitch_centre_m", "m", "m", 1.0, 3, "pitch centre ahead of the rear axle", "pitch centre",
       summary="pitch_centre_m",
       row="pitch centre (ahead of the rear axle: the vertical row's pivot)",
       switches=(*_NHC, "nhc.estimate_pitch_centre")),
)
# fmt: on
CALIB = tuple(u.name for u in CALIB_LAYOUT)
N_CALIB = len(CALIB)
CALIB_UNKNOWN = {u.name: u for u in CALIB_LAYOUT}


def sigma_key(key: str) -> str:
    """summary.json's key for the σ of the value under ``key``: "x_c_m" -> "x_c_sigma_m"."""
    stem, _, unit = key.rpartition("_")
    return f"{stem}_sigma_{unit}"


def calib_summary(
    c: FloatArray, sigma: FloatArray, names: tuple[str, ...], held: tuple[str, ...] = ()
) -> dict[str, float | None]:
    """summary.json's entries of the named unknowns: value and σ (None for one ``held``)
    under their :attr:`CalibUnknown.summary` keys, in those keys' units."""
    out: dict[str, float | None] = {}
    for name in names:
        u, k = CALIB_UNKNOWN[name], CALIB.index(name)
        f = u.summary_scale
        out[u.summary] = float(c[k] * f)
        out[sigma_key(u.summary)] = None if name in held else float(sigma[k] * f)
    return out


def _span(first: str, last: str) -> slice:
    return slice(CALIB.index(first), CALIB.index(last) + 1)


ARM = _span("arm_x_m", "arm_z_m")  # body_p_antenna (m, IMU frame)
LATENCY = CALIB.index("latency_s")  # the GNSS latency δ (s)
XC = CALIB.index("x_c_m")  # x_c (m)
MOUNT = _span("mount_yaw_rad", "mount_pitch_rad")  # the IMU's mounting yaw, pitch (rad)
MOUNT_YAW, MOUNT_PITCH = MOUNT.start, MOUNT.start + 1
HARD = _span("hard_iron_dx_t", "hard_iron_dy_t")  # hard-iron correction (T, body x, y)
SOFT = _span("soft_iron_dxx", "soft_iron_dxy")  # soft-iron correction s_xx, s_yy, s_xy
# The rear axle's slip coefficient k (s): lateral velocity −k·a_lat.
SLIP = CALIB.index("rear_slip_s")
# The accelerometer's scale error per IMU axis (x, y, z).
ACCEL_SCALE = _span("accel_scale_x", "accel_scale_z")
# The point the body pitches about, d m ahead of the rear axle (the non-holonomic factor's
# vertical row: the IMU is x_c − d ahead of it); 0 where only the road pitches the car.
PITCH_CENTRE = CALIB.index("pitch_centre_m")
# The IMU bias of a state, as GTSAM's ConstantBias vector: accelerometer, then gyro.
ACCEL_BIAS, GYRO_BIAS = slice(0, 3), slice(3, 6)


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


def mv(M: FloatArray, v: FloatArray) -> FloatArray:
    """M·v for stacks of matrices (..., 3, 3) and vectors (..., 3)."""
    out: FloatArray = (M @ v[..., None])[..., 0]
    return out


def imu_rate_and_acceleration(
    R: FloatArray,
    omega_meas_radps: FloatArray,
    accel_meas_mps2: FloatArray,
    bias: FloatArray,
    gravity_mps2: float,
    accel_scale: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Bias-corrected body rate ω (N,3) and the IMU's ENU acceleration a = R f + g.

    ``bias`` (N,6) is (accel, gyro), as GTSAM's ConstantBias; g = (0, 0, −gravity_mps2);
    f = (1 + s) ⊙ f_m − b_a (:func:`specific_force`, s = ``accel_scale`` (3,)).
    """
    omega: FloatArray = omega_meas_radps - bias[:, GYRO_BIAS]
    accel: FloatArray = mv(R, specific_force(accel_meas_mps2, bias, accel_scale))
    accel[:, 2] -= gravity_mps2
    return omega, accel


def preintegration_bias(
    bias: FloatArray, accel_scale: FloatArray, accel_mean_mps2: FloatArray
) -> FloatArray:
    """The bias GTSAM's preintegration of an interval sees: (b_a − s ⊙ f̄, b_g) for the
    state's bias (N,6), the accelerometer's scale error s (3,) and the interval's mean
    measured specific force f̄ (N,3) — the scale as a bias, exact for a constant f."""
    out: FloatArray = np.array(bias, dtype=np.float64, copy=True)
    out[:, ACCEL_BIAS] -= accel_scale * accel_mean_mps2
    return out


def specific_force(
    accel_meas_mps2: FloatArray, bias: FloatArray, accel_scale: FloatArray
) -> FloatArray:
    """The true specific force f = (1 + s) ⊙ f_m − b_a (m/s², IMU frame) of measured ones
    (N,3), ``bias`` (N,6) (accel, gyro) and the accelerometer's scale error s (3,)."""
    out: FloatArray = (1.0 + accel_scale) * accel_meas_mps2 - bias[:, ACCEL_BIAS]
    return out


def antenna_enu(
    R: FloatArray,
    p: FloatArray,
    v: FloatArray,
    omega_radps: FloatArray,
    accel_enu_mps2: FloatArray,
    body_p_antenna_m: FloatArray,
    latency_s: float,
) -> FloatArray:
    """The antenna (ENU, m) at the fix instant t − δ of states stamped t: the one prediction.

    p + R l − δ (v + R (ω × l)) + ½ δ² a, with R, p, v the IMU's attitude, position and
    velocity at t (N,3,3), (N,3), (N,3); ω the bias-corrected body rate (rad/s, IMU frame)
    and a the IMU's ENU acceleration (m/s²) at t (:func:`imu_rate_and_acceleration`);
    l = ``body_p_antenna_m`` (IMU frame) and δ = ``latency_s``. The GNSS factor, the
    gross-error check and the withheld-fix error all use this function.
    """
    wxl = np.cross(omega_radps, body_p_antenna_m)
    out: FloatArray = (
        p
        + mv(R, np.broadcast_to(body_p_antenna_m, p.shape))
        - latency_s * (v + mv(R, wxl))
        + 0.5 * latency_s**2 * accel_enu_mps2
    )
    return out


def gnss_residual(
    R: FloatArray,
    p: FloatArray,
    v: FloatArray,
    bias: FloatArray,
    omega_meas_radps: FloatArray,
    accel_meas_mps2: FloatArray,
    gravity_mps2: float,
    z: FloatArray,
    c: FloatArray,
    gnss_error: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """GNSS factor for N fixes: (r (N,3), J_pose (N,3,6), J_vel, J_bias (N,3,6), J_calib).

    r = antenna − z (+ e, the correlated GNSS error state, whose Jacobian is I). ω and a
    come from the measured rate and specific force at the state and the state's bias.
    """
    n = len(p)
    arm, lat = c[ARM], c[LATENCY]
    omega, a_nav = imu_rate_and_acceleration(
        R, omega_meas_radps, accel_meas_mps2, bias, gravity_mps2, c[ACCEL_SCALE]
    )
    f = specific_force(accel_meas_mps2, bias, c[ACCEL_SCALE])
    r = antenna_enu(R, p, v, omega, a_nav, arm, lat) - z
    if gnss_error is not None:
        r = r + gnss_error
    wxl = np.cross(omega, arm)
    J_pose = np.zeros((n, 3, 6))
    J_pose[:, :, 0:3] = R @ (
        -skew(np.broadcast_to(arm, (n, 3))) + lat * skew(wxl) - 0.5 * lat**2 * skew(f)
    )
    J_pose[:, :, 3:6] = R
    J_vel = np.broadcast_to(-lat * np.eye(3), (n, 3, 3)).copy()
    J_bias = np.zeros((n, 3, 6))
    J_bias[:, :, ACCEL_BIAS] = -0.5 * lat**2 * R  # a = R (f_m − b_a) + g
    J_bias[:, :, GYRO_BIAS] = -lat * (R @ skew(np.broadcast_to(arm, (n, 3))))  # ω = ω_m − b_g
    J_cal = np.zeros((n, 3, N_CALIB))
    J_cal[:, :, ARM] = R - lat * (R @ skew(omega))
    J_cal[:, :, LATENCY] = -(v + mv(R, wxl)) + lat * a_nav
    J_cal[:, :, ACCEL_SCALE] = 0.5 * lat**2 * R * accel_meas_mps2[:, None, :]  # R diag(f_m)
    return r, J_pose, J_vel, J_bias, J_cal


def _nhc_value(u: FloatArray, omega: FloatArray, c: FloatArray) -> FloatArray:
    """The non-holonomic residual (N, 2) from the body velocity u and rate ω (N, 3)."""
    M = mount_matrix(c[MOUNT_YAW], c[MOUNT_PITCH])
    wv = omega @ M.T
    uv = u @ M.T
    cor = uv - np.cross(wv, np.array([c[XC], 0.0, 0.0]))
    cor[:, 2] -= wv[:, 1] * c[PITCH_CENTRE]  # the vertical row: about the pitch centre
    cor[:, 1] += c[SLIP] * uv[:, 0] * wv[:, 2]  # k a_lat, a_lat = (M u)_x (M ω)_z
    out: FloatArray = cor[:, 1:3]
    return out


def nhc_value(
    R: FloatArray, v: FloatArray, bias: FloatArray, omega_meas_radps: FloatArray, c: FloatArray
) -> FloatArray:
    """:func:`nhc_residual`'s r alone (N, 2), without the Jacobians (a trial point's cost)."""
    u = mv(np.swapaxes(R, -1, -2), v)
    return _nhc_value(u, omega_meas_radps - bias[:, GYRO_BIAS], c)


def nhc_residual(
    R: FloatArray, v: FloatArray, bias: FloatArray, omega_meas_radps: FloatArray, c: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Non-holonomic factor for N states: (r (N,2), J_pose (N,2,6), J_vel, J_bias, J_calib).

    ω = ω_m − b_g (``bias`` (N,6): accel, gyro); the lateral row holds the rear axle's slip
    k·a_lat (module docstring). ω_m should be a rate averaged over a fraction of a second
    (:func:`gnss_ins.factors.dense.window_mean`): vibration in one sample is an error in the
    variables ω and u_x·ω that x_c and k are fitted on, and biases both.
    """
    n = len(v)
    RT = np.swapaxes(R, -1, -2)
    u = mv(RT, v)
    omega = omega_meas_radps - bias[:, GYRO_BIAS]

    r = _nhc_value(u, omega, c)
    M = mount_matrix(c[MOUNT_YAW], c[MOUNT_PITCH])
    SM = M[1:3]
    J_pose = np.zeros((n, 2, 6))
    J_pose[:, :, 0:3] = SM @ skew(u)
    J_vel = SM @ RT
    # −(M ω) × x_c e_x = x_c [e_x]× M ω, rows y, z: x_c (−(M ω)_z, (M ω)_y).
    J_bias = np.zeros((n, 2, 6))
    J_bias[:, 0, GYRO_BIAS] = c[XC] * M[2]
    J_bias[:, 1, GYRO_BIAS] = -(c[XC] - c[PITCH_CENTRE]) * M[1]
    # The slip k (M u)_x (M ω)_z on the lateral row.
    wv = omega @ M.T
    w_slip = wv[:, 2]
    uv_x = u @ M[0]
    slip = c[SLIP]
    J_pose[:, 0, 0:3] += slip * w_slip[:, None] * (M[0] @ skew(u))
    J_vel[:, 0, :] += slip * w_slip[:, None] * (M[0] @ RT)
    J_bias[:, 0, GYRO_BIAS] -= slip * uv_x[:, None] * M[2]
    J_cal = np.zeros((n, 2, N_CALIB))
    J_cal[:, 0, XC] = -wv[:, 2]
    J_cal[:, 1, XC] = wv[:, 1]
    J_cal[:, 1, PITCH_CENTRE] = -wv[:, 1]
    J_cal[:, 0, SLIP] = uv_x * w_slip
    for k in (MOUNT_YAW, MOUNT_PITCH):  # mounting angles: central differences
        h = 1e-6
        cp, cm = c.copy(), c.copy()
        cp[k] += h
        cm[k] -= h
        J_cal[:, :, k] = (_nhc_value(u, omega, cp) - _nhc_value(u, omega, cm)) / (2 * h)
    return r, J_pose, J_vel, J_bias, J_cal


def nhc_between_state(
    R: FloatArray, v: FloatArray, inc: Increments, dt: FloatArray, gravity: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """R(τ) = R_i ΔR and v(τ) = v_i + Δt g + R_i ΔV at the sub-samples of
    :func:`nhc_between_residual` (its arguments)."""
    R_tau: FloatArray = R @ inc.dR
    v_tau: FloatArray = v + dt[:, None] * gravity[None, :] + mv(R, inc.dV)
    return R_tau, v_tau


def nhc_between_residual(
    R: FloatArray,
    v: FloatArray,
    bias: FloatArray,
    inc: Increments,
    dt: FloatArray,
    gravity: FloatArray,
    omega_meas_radps: FloatArray,
    c: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Non-holonomic factor at times τ inside intervals (module docstring), w.r.t. state i.

    Args:
        R, v, bias: state i's attitude (N,3,3), velocity (N,3) and bias (N,6) for each
            sub-sample.
        inc: the IMU increments from t_i to τ at that bias, with their bias Jacobians.
        dt: τ − t_i (N,); gravity: the ENU gravity vector (3,); omega_meas_radps: the
            measured rate at τ (N,3).

    Returns (r (N,2), J_pose (N,2,6), J_vel (N,2,3), J_bias (N,2,6), J_calib (N,2,N_CALIB)).
    """
    R_tau, v_tau = nhc_between_state(R, v, inc, dt, gravity)
    r, Jp_tau, Jv_tau, Jb_tau, J_cal = nhc_residual(R_tau, v_tau, bias, omega_meas_radps, c)
    Jrot_tau = Jp_tau[:, :, 0:3]
    J_pose = np.zeros_like(Jp_tau)
    # R_i Exp(φ) ΔR = R(τ) Exp(ΔRᵀ φ); and v(τ) moves by −R_i [ΔV]× φ.
    J_pose[:, :, 0:3] = Jrot_tau @ np.swapaxes(inc.dR, -1, -2) - Jv_tau @ R @ skew(inc.dV)
    # Through the increments: R(τ) = R_i ΔR Exp(∂ΔR/∂b_g δb_g), v(τ) += R_i ∂ΔV/∂b δb.
    J_bias = Jb_tau.copy()
    JvR = Jv_tau @ R
    J_bias[:, :, ACCEL_BIAS] += JvR @ inc.dV_dba
    J_bias[:, :, GYRO_BIAS] += Jrot_tau @ inc.dR_dbg + JvR @ inc.dV_dbg
    J_cal[:, :, ACCEL_SCALE] += JvR @ inc.dV_ds
    return r, J_pose, Jv_tau, J_bias, J_cal


@dataclass(frozen=True)
class Increments:
    """IMU increments from a state to later instants, and their bias Jacobians.

    ΔR (N,3,3), ΔV (N,3) integrated with the state's bias and the accelerometer's scale s;
    ΔR moves as ΔR·Exp(∂ΔR/∂b_g δb_g), ΔV as ΔV + ∂ΔV/∂b_a δb_a + ∂ΔV/∂b_g δb_g + ∂ΔV/∂s δs
    (each (N,3,3)).
    """

    dR: FloatArray
    dV: FloatArray
    dR_dbg: FloatArray
    dV_dba: FloatArray
    dV_dbg: FloatArray
    dV_ds: FloatArray

    def select(self, rows: IndexArray) -> Increments:
        """The increments of some sub-samples (an index or mask on the first axis)."""
        return Increments(
            self.dR[rows],
            self.dV[rows],
            self.dR_dbg[rows],
            self.dV_dba[rows],
            self.dV_dbg[rows],
            self.dV_ds[rows],
        )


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
    """Magnetometer heading factor for N states: (r (N,), J_pose (N,1,6), J_calib (N,1,N_CALIB))."""
    n = len(m_t)
    b = b_t + np.array([c[HARD][0], c[HARD][1], 0.0])
    K = soft_iron_correction(c) @ A_inv
    mc = (m_t - b) @ K.T
    nav = mv(R, mc)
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
        dn = mv(R, u @ np.array(dS, dtype=np.float64).T)
        J_cal[:, 0, k] = np.sum(g * dn, axis=1)
    return r, J_pose, J_cal
