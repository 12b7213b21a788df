"""How long can the IMU navigate alone? Free-inertial horizontal error from a noise model.

After a fix is lost, a strapdown solution drifts. Per horizontal axis, with g the gravity,
the 1-σ position error after t seconds of free inertial navigation adds (in variance) the
double integral of each error source (the accelerometer directly, the gyro through the tilt
error times g):

    accelerometer white noise N_a      (velocity random walk)   N_a² t³ / 3
    accelerometer rate random walk K_a                           K_a² t⁵ / 20
    accelerometer residual bias b_a    (constant)               (b_a t² / 2)²
    gyro white noise N_g               (angle random walk)       g² N_g² t⁵ / 20
    gyro rate random walk K_g                                    g² K_g² t⁷ / 252
    gyro residual bias b_g             (constant)               (g b_g t³ / 6)²

(p'' = a-error; the tilt error θ' = gyro error; p'' = g·θ; e.g. a random walk bias
K·W(t) gives p = g K ∫(t−u)³/3! dW(u), variance g² K² t⁷ / 252.) The residual bias after a
fix is lost is the bias instability B (the part of the bias an aided filter cannot follow);
without B the prediction leaves it out and says so. The horizontal error is the radius of
both axes, √2·σ. Initial velocity and attitude errors, Earth rotation and Schuler
oscillation (period 84 min) are left out: the answer is for the first minutes, where a car's
outages are.

Held to the road (the non-holonomic constraint: a car does not slide sideways or lift), the
velocity stays along the car's heading, so the cross-track error is the heading error
times the distance driven instead of a double integral, at speed v (gyro z, per unit
heading error ψ: ψ' = gyro error):

    gyro white noise N_g                v² N_g² t³ / 3
    gyro rate random walk K_g           v² K_g² t⁵ / 20
    gyro residual bias b_g              (v b_g t² / 2)²

while the along-track error is the free-inertial one of a single axis (the forward
accelerometer and gravity through the pitch error). The horizontal error is then
√(σ_along² + σ_cross²) (:func:`horizontal_error_nhc_m`). The bound leaves out what the
smoother adds beyond it (the zero-velocity updates at stops, the magnetometer, the speed
the constraint carries through turns), so a smoother is at or below it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.config.smoother import ImuNoise

G_MPS2 = 9.80665


@dataclass(frozen=True)
class ImuNoiseTerms:
    """An IMU's noise model: white noise N, rate random walk K, residual bias b (per axis)."""

    gyro_white_radps_rthz: float
    accel_white_mps2_rthz: float
    gyro_walk_radps_rts: float = 0.0
    accel_walk_mps2_rts: float = 0.0
    gyro_bias_radps: float = 0.0
    accel_bias_mps2: float = 0.0


def horizontal_error_m(
    terms: ImuNoiseTerms, t_s: float | NDArray[np.float64]
) -> NDArray[np.float64]:
    """The 1-σ horizontal (radial) free-inertial position error after ``t_s`` seconds."""
    t = np.asarray(t_s, dtype=float)
    var = (
        terms.accel_white_mps2_rthz**2 * t**3 / 3.0
        + terms.accel_walk_mps2_rts**2 * t**5 / 20.0
        + (terms.accel_bias_mps2 * t**2 / 2.0) ** 2
        + (G_MPS2 * terms.gyro_white_radps_rthz) ** 2 * t**5 / 20.0
        + (G_MPS2 * terms.gyro_walk_radps_rts) ** 2 * t**7 / 252.0
        + (G_MPS2 * terms.gyro_bias_radps * t**3 / 6.0) ** 2
    )
    out: NDArray[np.float64] = np.sqrt(2.0 * var)
    return out


def horizontal_error_nhc_m(
    terms: ImuNoiseTerms, t_s: float | NDArray[np.float64], speed_mps: float
) -> NDArray[np.float64]:
    """The 1-σ horizontal error after ``t_s`` seconds of inertial navigation held to the
    road by the non-holonomic constraint at ``speed_mps`` (module docstring)."""
    t = np.asarray(t_s, dtype=float)
    along_var = horizontal_error_m(terms, t) ** 2 / 2.0  # one axis of the free-inertial
    v = float(speed_mps)
    cross_var = (
        v**2 * terms.gyro_white_radps_rthz**2 * t**3 / 3.0
        + v**2 * terms.gyro_walk_radps_rts**2 * t**5 / 20.0
        + (v * terms.gyro_bias_radps * t**2 / 2.0) ** 2
    )
    out: NDArray[np.float64] = np.sqrt(along_var + cross_var)
    return out


def time_within_s(terms: ImuNoiseTerms, limit_m: float, longest_s: float = 3600.0) -> float:
    """The time (s) until the 1-σ horizontal error reaches ``limit_m`` (``longest_s`` cap)."""
    if float(horizontal_error_m(terms, longest_s)) <= limit_m:
        return longest_s
    # bisection on the monotonic error curve, to 1e-9 relative (no scipy.optimize: it costs
    # 0.4 s to import, and every smooth asks this once)
    lo, hi = 1e-6, longest_s
    while hi - lo > 1e-9 * hi:
        mid = 0.5 * (lo + hi)
        if float(horizontal_error_m(terms, mid)) < limit_m:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def budget(terms: ImuNoiseTerms, t_s: float) -> dict[str, float]:
    """Each source's share of the 1-σ horizontal error at ``t_s`` (m, as if alone)."""
    one = {
        "accelerometer white noise": ImuNoiseTerms(0.0, terms.accel_white_mps2_rthz),
        "accelerometer bias walk": ImuNoiseTerms(
            0.0, 0.0, accel_walk_mps2_rts=terms.accel_walk_mps2_rts
        ),
        "accelerometer residual bias": ImuNoiseTerms(
            0.0, 0.0, accel_bias_mps2=terms.accel_bias_mps2
        ),
        "gyro white noise": ImuNoiseTerms(terms.gyro_white_radps_rthz, 0.0),
        "gyro bias walk": ImuNoiseTerms(0.0, 0.0, gyro_walk_radps_rts=terms.gyro_walk_radps_rts),
        "gyro residual bias": ImuNoiseTerms(0.0, 0.0, gyro_bias_radps=terms.gyro_bias_radps),
    }
    return {k: float(horizontal_error_m(v, t_s)) for k, v in one.items()}


def prediction(
    terms: ImuNoiseTerms, limits_m: tuple[float, ...] = (2.0, 10.0)
) -> dict[str, object]:
    """The free-inertial times within each limit, with the error budget at the first."""
    times = {f"{lim:g}": time_within_s(terms, lim) for lim in limits_m}
    first = times[f"{limits_m[0]:g}"]
    return {
        "time_within_s": times,
        "budget_at_first_limit_m": budget(terms, first),
        "bias_included": bool(terms.gyro_bias_radps > 0 or terms.accel_bias_mps2 > 0),
        "model": "1-σ horizontal radius; white noise, bias walk and residual bias "
        "(gnss_ins/allan/inertial.py)",
    }


BRIDGE_LIMIT_M = 10.0
"""The free-inertial error (1-σ horizontal) up to which the IMU is said to bridge a gap in
the GNSS: the reports' larger limit (:mod:`gnss_ins.report.inertial`)."""


def bridge_time_s(imu: ImuNoise | None = None) -> float:
    """How long the IMU alone stays within :data:`BRIDGE_LIMIT_M` (free-inertial, from a
    config's ``[imu]`` white noise and bias walks; None: the shipped smoother config's, as
    the baseline's report uses): the longest GNSS gap the estimators take without a
    warning. (Here, not beside the Allan fit: the smoother imports it on every run.)"""
    imu = imu or ImuNoise()
    terms = ImuNoiseTerms(
        imu.gyro_noise_density_radps_rthz,
        imu.accel_noise_density_mps2_rthz,
        imu.gyro_bias_walk_radps_rts,
        imu.accel_bias_walk_mps2_rts,
    )
    return time_within_s(terms, BRIDGE_LIMIT_M)
