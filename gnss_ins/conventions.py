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
