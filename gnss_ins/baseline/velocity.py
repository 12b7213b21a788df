"""Forward velocity: biases from the stationary intervals, integration, drift removal.

* Accelerometer bias: the mean forward specific force on each stationary interval (detected
  by :mod:`gnss_ins.stationary`, never hand-picked), held until the next interval. At rest
  it is the accelerometer's bias plus g·sin(pitch) of the car on that spot, and both are
  removed together; the grade changes from stop to stop (by ±0.5 m/s² on drive1), so
  interpolating between stops would invent a slope the road between them need not have.
* Integrated velocity: ``v(t) = ∫ (a_fwd − b) dt`` from zero at the start, without resets:
  what integration alone gives ("before correction").
* Corrected velocity: between two stationary intervals the integral starts at zero and
  must end at zero; the misclosure at the end is removed as a linear ramp over the moving
  segment (the classic zero-velocity update: exact for a constant bias error over the
  segment), the velocity is zero at rest, and it is never negative (a car drives
  forwards). A moving segment with no rest after it keeps its integral (nothing to close
  on); a drive that starts moving starts at the GPS speed.
* Gyro yaw-rate and lateral accelerometer biases: one robust value for the drive
  (:func:`robust_bias`).
* GPS speed: the distance between successive fixes in the local ENU frame over their time
  step, at the mid-time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.baseline.yaw import integrate

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Runs = list[tuple[int, int]]


def runs(flags: BoolArray) -> Runs:
    """[start, end) index pairs of the runs of True."""
    padded = np.concatenate([[False], np.asarray(flags, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(s), int(e)) for s, e in zip(edges[::2], edges[1::2], strict=True)]


def trim_runs(t_s: FloatArray, rest: Runs, trim_s: float) -> Runs:
    """The stationary intervals with ``trim_s`` cut from each end (empty ones dropped).

    The rest test looks at a centred window, so a detected interval can begin while the car
    still rolls to a stop and end after it has started to pull away; the velocity update
    and the biases use only the interior.
    """
    out: Runs = []
    for s, e in rest:
        lo = int(np.searchsorted(t_s, t_s[s] + trim_s, side="left"))
        hi = int(np.searchsorted(t_s, t_s[e - 1] - trim_s, side="right"))
        if hi - lo >= 2:
            out.append((lo, hi))
    return out


def quiet_runs(
    t_s: FloatArray, accel_xy_lp: FloatArray, rest: Runs, tol_mps2: float, min_s: float
) -> Runs:
    """Within each stationary interval, the longest stretch where the low-passed horizontal
    acceleration stays within ``tol_mps2`` of the interval's median; stretches shorter
    than ``min_s`` are dropped (a smooth start can pass the rest test as a whole).

    The rest test sees vibration and rotation, not a smooth straight start: a car pulling
    away gently at 1 m/s² changes |accel| by only a²/2g. The horizontal acceleration itself
    does change, so this cuts such starts (and stops) off the interval.
    """
    out: Runs = []
    for s, e in rest:
        a = accel_xy_lp[s:e]
        ok = np.linalg.norm(a - np.median(a, axis=0), axis=1) <= tol_mps2
        inner = runs(ok)
        if inner:
            lo, hi = max(inner, key=lambda r: r[1] - r[0])
            if hi - lo >= 2 and t_s[s + hi - 1] - t_s[s + lo] >= min_s:
                out.append((s + lo, s + hi))
    return out


def held_bias(x: FloatArray, rest: Runs) -> FloatArray:
    """Mean of ``x`` (N,) or (N, k) on each stationary interval, held until the next one.

    Before the first interval the first interval's mean is used.
    """
    xa = np.asarray(x, dtype=np.float64)
    if not rest:
        raise ValueError("held_bias needs at least one stationary interval")
    out: FloatArray = np.empty_like(xa)
    bounds = [s for s, _ in rest[1:]] + [len(xa)]
    out[: bounds[0]] = xa[rest[0][0] : rest[0][1]].mean(axis=0)
    for (s, e), nxt in zip(rest[1:], bounds[1:], strict=True):
        out[s:nxt] = xa[s:e].mean(axis=0)
    return out


@dataclass(frozen=True)
class RobustBias:
    """One bias value for the drive, from the trustworthy stationary intervals."""

    bias: float
    interval_means: tuple[float, ...]
    rejected: tuple[int, ...]  # indices of intervals left out (the car was turning slowly)


def robust_bias(x: FloatArray, rest: Runs, floor: float = 1e-3) -> RobustBias:
    """Duration-weighted mean of the per-interval means of ``x``, leaving out intervals more
    than 3 robust sigmas (1.4826·MAD, at least ``floor``) from their median.

    A gyro's bias hardly changes over a drive (in-run stability of degrees per hour), but a
    "stationary" interval at a light can be a car creeping round a corner at a fraction of a
    degree per second: such intervals stand out from the others and are left out. The same
    holds for the lateral accelerometer: a stop on a steep camber is left out.
    """
    if not rest:
        raise ValueError("robust_bias needs at least one stationary interval")
    means = np.array([float(np.mean(x[s:e])) for s, e in rest])
    lengths = np.array([e - s for s, e in rest], dtype=np.float64)
    med = float(np.median(means))
    sigma = max(1.4826 * float(np.median(np.abs(means - med))), floor)
    keep = np.abs(means - med) <= 3.0 * sigma
    bias = float(np.sum(means[keep] * lengths[keep]) / np.sum(lengths[keep]))
    rejected = tuple(int(i) for i in np.flatnonzero(~keep))
    return RobustBias(bias, tuple(float(m) for m in means), rejected)


def integrated_velocity(t_s: FloatArray, accel_mps2: FloatArray) -> FloatArray:
    """The velocity integration alone gives: from zero, no resets."""
    return integrate(t_s, accel_mps2, 0.0)


def corrected_velocity(
    t_s: FloatArray, accel_mps2: FloatArray, rest: Runs, v_start_mps: float = 0.0
) -> FloatArray:
    """Zero-velocity-updated forward speed, never negative (see the module docstring).

    Args:
        t_s: (N,) times.
        accel_mps2: (N,) bias-free forward acceleration.
        rest: stationary intervals as [start, end) index runs, in order.
        v_start_mps: the speed at the first sample when the drive does not start at rest.
    """
    n = len(t_s)
    v = np.zeros(n)
    at_rest = np.zeros(n, dtype=bool)
    for s, e in rest:
        at_rest[s:e] = True
    for s, e in runs(~at_rest):
        # Integrate from the last rest sample (velocity 0) to the first rest sample after.
        lo = s - 1 if s > 0 else s
        hi = e + 1 if e < n else e
        seg = integrate(t_s[lo:hi], accel_mps2[lo:hi], 0.0 if s > 0 else v_start_mps)
        if e < n:  # close on zero: remove the misclosure as a ramp from the start
            frac = (t_s[lo:hi] - t_s[lo]) / (t_s[hi - 1] - t_s[lo])
            seg = seg - seg[-1] * frac
        v[s:e] = seg[s - lo : s - lo + (e - s)]
    out: FloatArray = np.maximum(v, 0.0)
    return out


def gps_speed(t_s: FloatArray, enu_m: FloatArray, max_dt_s: float) -> tuple[FloatArray, FloatArray]:
    """(mid-times, horizontal speed) from successive fixes (ENU metres) at most
    ``max_dt_s`` apart."""
    if len(t_s) < 2:
        return np.zeros(0), np.zeros(0)
    step = np.linalg.norm(np.diff(enu_m[:, :2], axis=0), axis=1)
    dt = np.diff(t_s)
    keep = dt <= max_dt_s
    return (0.5 * (t_s[1:] + t_s[:-1]))[keep], (step / dt)[keep]
