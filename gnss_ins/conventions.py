"""Frames, units and time: the conventions every module of gnss-ins follows.

Frames
    * **Navigation frame: ENU** (x east, y north, z up), a local tangent plane at an origin
      given in geodetic coordinates (WGS-84 latitude, longitude, ellipsoidal or MSL height,
      stated where used).
    * **Body frame: FLU** (x forward, y left, z up), REP 103. Rotations are named
      ``enu_R_body``: it maps a body-frame vector into ENU.
    * **VN-100 sensor frame: FRD** (x forward, y right, z down). The sensor reports its own
      attitude as 3-2-1 Euler angles (yaw, pitch, roll) of FRD relative to **NED**, yaw from
      *magnetic* north. Data in FRD are converted to FLU once, at the reader boundary, by
      :func:`frd_to_flu`.
    * **Heading**: degrees clockwise from (true, unless named ``magnetic``) north, in
      [0, 360). ENU yaw (counter-clockwise from east) is ``90 - heading``.
    * **Pitch and roll** (``pitch_deg``, ``roll_deg``): the aerospace / VN-100 convention,
      pitch nose-up positive, roll right-side-down positive, of the body relative to level.
    * **Lever arms** are body-frame vectors named ``body_p_<point>``: ``body_p_antenna`` is
      the GNSS antenna's position relative to the IMU; ``x_c`` is the IMU's distance ahead
      of the car's centre of rotation (the rear axle), along body x.
    * **IMU mounting** (``mount_yaw_deg``, ``mount_pitch_deg``): where the car's forward axis
      points in the IMU's axes. Yaw positive: the IMU's x axis points *clockwise* (to the
      right, seen from above) of the car's forward axis, i.e. the car's axis lies yaw
      counter-clockwise of IMU x; pitch positive: IMU x points nose-up of the car's axis.
      Roll about the car's axis leaves a car's motion unchanged and is not estimated. A
      negative yaw (drive1: −7°) is an IMU turned counter-clockwise (to the left) in the car.
      The simulator states the IMU's attitude in the car as the VN-100 states attitude
      (:func:`car_R_imu_from_mounting`); :func:`mount_yaw_pitch_deg` gives the two angles
      above from it (to first order the same yaw and pitch).

Units
    SI everywhere: metres, seconds, radians (``*_deg`` names say degrees), m/s², rad/s;
    magnetic field in **tesla** (the VN-100 reports gauss: 1 G = 1e-4 T).

Time
    Integer nanoseconds since the Unix epoch (``stamp_ns: int`` / ``int64`` arrays) at every
    boundary; float seconds since the first sample only inside the maths
    (:func:`seconds_since`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

GAUSS_TO_TESLA = 1e-4
"""Multiply gauss by this to get tesla."""

STANDARD_GRAVITY_MPS2 = 9.80665
"""Conventional standard gravity, m/s²."""

NS_PER_S = 1_000_000_000

# FRD -> FLU is a rotation of 180 degrees about x: (x, y, z) -> (x, -y, -z).
FLU_R_FRD: NDArray[np.float64] = np.diag([1.0, -1.0, -1.0])
# NED -> ENU swaps x and y and negates z.
ENU_R_NED: NDArray[np.float64] = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def frd_to_flu(vec_frd: ArrayLike) -> NDArray[np.float64]:
    """Convert vectors from the VN-100 frame (x fwd, y right, z down) to body FLU.

    Args:
        vec_frd: one vector, shape (3,), or many, shape (N, 3), in any unit (the unit is
            kept): accelerometer specific force, gyro rate, magnetic field.

    Returns:
        The same vectors in FLU, as float64, same shape.
    """
    v = np.asarray(vec_frd, dtype=np.float64)
    if v.shape[-1:] != (3,):
        raise ValueError(f"frd_to_flu needs vectors of length 3, got shape {v.shape}")
    out: NDArray[np.float64] = v * np.array([1.0, -1.0, -1.0])
    return out


def flu_to_frd(vec_flu: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`frd_to_flu` (the map is its own inverse)."""
    return frd_to_flu(vec_flu)


def ned_R_frd_from_ypr(
    yaw_deg: ArrayLike, pitch_deg: ArrayLike, roll_deg: ArrayLike
) -> NDArray[np.float64]:
    """Rotation FRD -> NED from 3-2-1 Euler angles (the VN-100's yaw, pitch, roll).

    R = Rz(yaw) @ Ry(pitch) @ Rx(roll). Scalars give shape (3, 3), arrays of N give (N, 3, 3).
    """
    y = np.radians(np.asarray(yaw_deg, dtype=np.float64))
    p = np.radians(np.asarray(pitch_deg, dtype=np.float64))
    r = np.radians(np.asarray(roll_deg, dtype=np.float64))
    cy, sy, cp, sp, cr, sr = np.cos(y), np.sin(y), np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    return np.stack(
        [
            np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], axis=-1),
            np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], axis=-1),
            np.stack([-sp, cp * sr, cp * cr], axis=-1),
        ],
        axis=-2,
    )


def enu_R_flu_from_vn_ypr(
    yaw_deg: ArrayLike, pitch_deg: ArrayLike, roll_deg: ArrayLike
) -> NDArray[np.float64]:
    """Body FLU -> ENU rotation from the VN-100's yaw/pitch/roll (FRD relative to NED).

    enu_R_flu = ENU_R_NED @ ned_R_frd @ FRD_R_FLU. The yaw keeps its reference: magnetic yaw
    gives a rotation relative to magnetic north.
    """
    return ENU_R_NED @ ned_R_frd_from_ypr(yaw_deg, pitch_deg, roll_deg) @ FLU_R_FRD


def car_R_imu_from_mounting(
    yaw_deg: float, pitch_deg: float, roll_deg: float
) -> NDArray[np.float64]:
    """IMU (FLU) -> car (FLU) rotation from the IMU's attitude in the car, VN-100 style.

    Yaw clockwise seen from above, pitch nose-up, roll right side down (3-2-1 of FRD relative
    to the car's forward-right-down): car_R_imu = Rz(−yaw)·Ry(−pitch)·Rx(roll) in FLU.
    """
    out: NDArray[np.float64] = (
        FLU_R_FRD @ ned_R_frd_from_ypr(yaw_deg, pitch_deg, roll_deg) @ FLU_R_FRD
    )
    return out


def mount_yaw_pitch_deg(car_R_imu: NDArray[np.float64]) -> tuple[float, float]:
    """The estimators' mounting (yaw, pitch) in degrees (module docstring) from car_R_imu.

    The car's forward axis in IMU axes, d = car_R_imuᵀ·e_x = (cos θ cos ψ, cos θ sin ψ,
    −sin θ): ψ = atan2(d_y, d_x), θ = −asin(d_z).
    """
    d = np.asarray(car_R_imu, dtype=np.float64)[0]
    yaw = float(np.degrees(np.arctan2(d[1], d[0])))
    pitch = float(np.degrees(-np.arcsin(np.clip(d[2], -1.0, 1.0))))
    return yaw, pitch


def mount_matrix(yaw_rad: float, pitch_rad: float) -> NDArray[np.float64]:
    """M = (Rz(yaw)·Ry(pitch))ᵀ: IMU-frame vectors to vehicle axes (the estimators' mounting).

    Yaw and pitch in radians as :func:`mount_yaw_pitch_deg` reads them back.
    """
    cy, sy, cp, sp = np.cos(yaw_rad), np.sin(yaw_rad), np.cos(pitch_rad), np.sin(pitch_rad)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    out: NDArray[np.float64] = (Rz @ Ry).T
    return out


def heading_deg_from_enu_yaw(enu_yaw_rad: ArrayLike) -> NDArray[np.float64]:
    """Heading (degrees clockwise from north, [0, 360)) from ENU yaw (rad, CCW from east)."""
    return np.mod(90.0 - np.degrees(np.asarray(enu_yaw_rad, dtype=np.float64)), 360.0)


def enu_yaw_rad_from_heading(heading_deg: ArrayLike) -> NDArray[np.float64]:
    """ENU yaw (rad, CCW from east, in (-pi, pi]) from heading (degrees clockwise from north)."""
    yaw = np.radians(90.0 - np.asarray(heading_deg, dtype=np.float64))
    return np.arctan2(np.sin(yaw), np.cos(yaw))


def seconds_since(stamp_ns: NDArray[np.int64], t0_ns: int) -> NDArray[np.float64]:
    """Float seconds since ``t0_ns`` (integer ns), for use inside the maths only."""
    return (np.asarray(stamp_ns, dtype=np.int64) - np.int64(t0_ns)).astype(np.float64) / NS_PER_S


def vn_ypr_from_enu_R_flu(
    enu_R_flu: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The VN-100 convention's (yaw, pitch, roll) in degrees from body FLU -> ENU rotations.

    Inverse of :func:`enu_R_flu_from_vn_ypr`: yaw is clockwise from the reference north in
    (-180, 180], pitch nose-up positive, roll right-side-down positive. Accepts (3, 3) or
    (N, 3, 3).
    """
    ned_R_frd = ENU_R_NED.T @ np.asarray(enu_R_flu, dtype=np.float64) @ FLU_R_FRD.T
    yaw = np.degrees(np.arctan2(ned_R_frd[..., 1, 0], ned_R_frd[..., 0, 0]))
    pitch = np.degrees(np.arcsin(np.clip(-ned_R_frd[..., 2, 0], -1.0, 1.0)))
    roll = np.degrees(np.arctan2(ned_R_frd[..., 2, 1], ned_R_frd[..., 2, 2]))
    return yaw, pitch, roll


def so3_log(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Log of rotation matrices (N, 3, 3) → rotation vectors (N, 3); NaN in, NaN out.

    θ = atan2(|w|, c) from w = vee(R − Rᵀ)/2 = sin θ·a and c = (tr R − 1)/2; the axis from w
    (θ/sin θ by its series near 0), near π (c < −0.5, where w is small) from the symmetric
    part (R + Rᵀ)/2 − c·I = (1 − c)·a aᵀ, its largest column, signed by w."""
    w = 0.5 * np.stack(
        [R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=-1
    )
    c = 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0)
    s = np.linalg.norm(w, axis=-1)
    theta = np.arctan2(s, c)
    small = theta < 1e-4
    k = np.where(small, 1.0 + theta**2 / 6.0, theta / np.where(small, 1.0, s))
    out: NDArray[np.float64] = k[:, None] * w
    far = np.flatnonzero(c < -0.5)
    if far.size:
        Rf = R[far]
        Bm = 0.5 * (Rf + np.swapaxes(Rf, 1, 2)) - c[far, None, None] * np.eye(3)
        col = np.argmax(np.diagonal(Bm, axis1=1, axis2=2), axis=1)
        a = Bm[np.arange(far.size), :, col]
        a /= np.linalg.norm(a, axis=-1, keepdims=True)
        a *= np.where(np.sum(a * w[far], axis=-1) < 0, -1.0, 1.0)[:, None]
        out[far] = theta[far, None] * a
    return out


def quat_xyzw_from_matrix(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternions (x, y, z, w), w >= 0, of rotation matrices of shape (N, 3, 3).

    Shepperd's method: each row is computed from the largest of the trace and the diagonal
    elements, so it stays accurate near 180° rotations.
    """
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    d21, d02, d10 = R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]
    s01, s02, s12 = R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1]
    trace = m00 + m11 + m22
    candidates = np.stack(
        [  # each row: the quaternion scaled by 4w, 4x, 4y or 4z
            np.stack([d21, d02, d10, 1.0 + trace], axis=1),
            np.stack([1.0 + m00 - m11 - m22, s01, s02, d21], axis=1),
            np.stack([s01, 1.0 - m00 + m11 - m22, s12, d02], axis=1),
            np.stack([s02, s12, 1.0 - m00 - m11 + m22, d10], axis=1),
        ]
    )
    best = np.argmax(np.stack([trace, m00, m11, m22], axis=1), axis=1)
    q: NDArray[np.float64] = candidates[best, np.arange(len(R))]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1.0
    return q


def normal_gravity_mps2(lat_deg: float, height_m: float = 0.0) -> float:
    """Magnitude of normal gravity on the WGS-84 ellipsoid (Somigliana, with the free-air
    height correction), m/s². About 9.8035 at 42.3° N: the value the simulator uses and the
    estimators must assume. Source: NIMA TR8350.2, eqs. 4-1 and 4-3.
    """
    s2 = np.sin(np.radians(lat_deg)) ** 2
    g0 = 9.7803253359 * (1 + 0.00193185265241 * s2) / np.sqrt(1 - 0.00669437999013 * s2)
    return float(g0 - 3.086e-6 * height_m)
