"""Heading four ways: raw and calibrated magnetometer, integrated gyro, complementary filter.

Heading ψ is clockwise from north, so with the yaw rate ω about the vertical (counter-
clockwise seen from above, +gyro z in FLU) ψ̇ = −ω. The gyro heading is
``ψ_g(t) = ψ₀ − ∫ (ω − b_ω) dt`` with the rate bias ``b_ω`` measured on the stationary
intervals and ``ψ₀`` the calibrated magnetometer heading at the start.

The complementary filter (all angles unwrapped, degrees)::

    ψ_c = LP_m(ψ_m) + HP_g(ψ_g),   HP_g = 1 − LP_g,

with zero-phase first-order low-passes LP at ``mag_lowpass_hz`` and ``gyro_highpass_hz``
(:mod:`gnss_ins.baseline.filters`). With equal cut-offs this is ``ψ_g + LP(ψ_m − ψ_g)``.
The difference ``d = ψ_m − ψ_g`` is an angle, and it is low-passed as one: the filter runs
on its unit vector (cos d, sin d) and the result is ``atan2`` of the filtered vector, never
on an unwrapped ``d``. Unwrapping cannot tell a disturbance that swings the magnetometer
heading once around (a truck beside the car at a stop, a field near zero after a poor
calibration: drive1 without ``--calib`` at 283 s) from a real turn the gyro missed: it keeps
the 360° and the filter then slides the heading a whole turn over the next minutes (drive1:
62° RMS against the GPS course where both inputs are 9°). The filtered vector
turns slowly, so its angle is unwrapped (a gyro that drifts from the magnetometer by more
than a half turn stays continuous).

True heading = magnetic heading + declination (east positive).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gnss_ins.baseline.filters import lowpass

FloatArray = NDArray[np.float64]


def wrap180(angle_deg: FloatArray) -> FloatArray:
    """Angles wrapped to (−180, 180]."""
    out: FloatArray = 180.0 - np.mod(180.0 - np.asarray(angle_deg, dtype=np.float64), 360.0)
    return out


def unwrap_deg(angle_deg: FloatArray) -> FloatArray:
    """Unwrapped angles (no step larger than 180° between samples)."""
    out: FloatArray = np.degrees(np.unwrap(np.radians(angle_deg)))
    return out


def integrate(t_s: FloatArray, rate: FloatArray, x0: float = 0.0) -> FloatArray:
    """Trapezoidal integral of ``rate`` over ``t_s`` starting at ``x0``."""
    steps = 0.5 * (rate[1:] + rate[:-1]) * np.diff(t_s)
    out: FloatArray = x0 + np.concatenate([[0.0], np.cumsum(steps)])
    return out


def gyro_heading_deg(
    t_s: FloatArray, yaw_rate_radps: FloatArray, heading0_deg: float
) -> FloatArray:
    """Unwrapped heading from the bias-free yaw rate about the vertical (ψ̇ = −ω)."""
    return integrate(t_s, -np.degrees(yaw_rate_radps), heading0_deg)


def complementary_heading_deg(
    mag_heading_deg: FloatArray,
    gyro_heading_deg: FloatArray,
    fs_hz: float,
    mag_lowpass_hz: float,
    gyro_highpass_hz: float,
) -> FloatArray:
    """Complementary heading (unwrapped, degrees) from magnetometer and gyro headings.

    Args:
        mag_heading_deg: (N,) magnetometer heading, any wrapping.
        gyro_heading_deg: (N,) unwrapped gyro heading, same reference (true or magnetic).
        fs_hz: sample rate.
        mag_lowpass_hz, gyro_highpass_hz: cut-offs (equal: exactly complementary).
    """
    g = np.asarray(gyro_heading_deg, dtype=np.float64)
    d = np.radians(np.asarray(mag_heading_deg, dtype=np.float64) - g)
    smooth = lowpass(np.column_stack([np.cos(d), np.sin(d)]), fs_hz, mag_lowpass_hz)
    out = g + np.degrees(np.unwrap(np.arctan2(smooth[:, 1], smooth[:, 0])))
    if mag_lowpass_hz != gyro_highpass_hz:
        out = out + lowpass(g, fs_hz, mag_lowpass_hz) - lowpass(g, fs_hz, gyro_highpass_hz)
    return out


def mag_unwrapped_like(mag_heading_deg: FloatArray, reference_deg: FloatArray) -> FloatArray:
    """The magnetometer heading unwrapped along a continuous reference (for plots)."""
    ref = np.asarray(reference_deg, dtype=np.float64)
    return ref + wrap180(np.asarray(mag_heading_deg) - ref)
