"""Dead reckoning: speed along heading, aligned with GPS, and the estimate built from both.

* Dead reckoning: ``ṗ = v (sin ψ, cos ψ)`` (east, north) with the corrected forward speed v
  and the car's heading ψ (the IMU's complementary heading minus the mounting yaw),
  integrated with the trapezoidal rule from the start position.
* Alignment: on the first straight stretch (moving, not turning, long enough, with GPS
  fixes) the direction of the GPS track (principal axis of the fixes, oriented by travel)
  is compared with the dead-reckoned one over the same fixes; the difference is a heading
  correction applied to the whole drive, and the ratio of the two lengths is the scale
  factor (reported; applied only when ``dead_reckoning.apply_scale``).
* The "within 2 m" time: how long after the start the dead-reckoned position stays within
  ``within_m`` of every GPS fix (horizontal distance at the fix times).
* The usable estimate: at every time, the last accepted GPS fix plus the dead-reckoned
  displacement since it (before the first fix: back from the first one). A fix is accepted
  when it lies within ``gate_m + gate_mps·Δt`` of that prediction (Δt since the last
  accepted fix), so an outlier of tens of metres is left out (counted) instead of pulling
  the track; the chain starts at the start position, so bad first fixes are left out too.
  When dead reckoning drifts faster than the gate widens, consecutive fixes that agree with
  each other but not with it re-acquire the GPS (counted, with their times).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.baseline.velocity import runs
from gnss_ins.baseline.yaw import integrate, wrap180

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def dead_reckon(
    t_s: FloatArray, speed_mps: FloatArray, heading_deg: FloatArray, start_en_m: FloatArray
) -> FloatArray:
    """(N, 2) east, north from speed along a heading (clockwise from north)."""
    h = np.radians(heading_deg)
    e = integrate(t_s, speed_mps * np.sin(h), float(start_en_m[0]))
    n = integrate(t_s, speed_mps * np.cos(h), float(start_en_m[1]))
    return np.stack([e, n], axis=1)


def interp_rows(t_new: FloatArray, t_s: FloatArray, xy: FloatArray) -> FloatArray:
    """Linear interpolation of each column of ``xy`` (N, k) at ``t_new``."""
    return np.stack([np.interp(t_new, t_s, xy[:, j]) for j in range(xy.shape[1])], axis=1)


@dataclass(frozen=True)
class Alignment:
    """The heading correction and scale found on the first straight stretch."""

    found: bool
    rotation_deg: float  # added to the heading (clockwise positive)
    scale: float  # GPS length / dead-reckoned length over the stretch
    start_s: float
    end_s: float
    fixes: int
    note: str


def straight_runs(
    t_s: FloatArray,
    speed_mps: FloatArray,
    yaw_rate_degps: FloatArray,
    min_speed_mps: float,
    max_rate_degps: float,
    min_duration_s: float,
) -> list[tuple[int, int]]:
    """[start, end) runs where the car moves at least ``min_speed_mps`` without turning."""
    ok = (speed_mps >= min_speed_mps) & (np.abs(yaw_rate_degps) <= max_rate_degps)
    return [(s, e) for s, e in runs(ok) if t_s[e - 1] - t_s[s] >= min_duration_s]


def _direction(en: FloatArray) -> tuple[FloatArray, float]:
    """Unit direction of a track (principal axis, oriented first → last) and its length."""
    c = en - en.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    d = vt[0]
    if d @ (en[-1] - en[0]) < 0:
        d = -d
    proj = c @ d
    return d, float(proj.max() - proj.min())


def align_first_straight(
    t_s: FloatArray,
    dr_en_m: FloatArray,
    segments: list[tuple[int, int]],
    fix_t_s: FloatArray,
    fix_en_m: FloatArray,
    min_fixes: int = 4,
) -> Alignment:
    """Heading correction and scale from the first straight stretch with enough fixes."""
    for s, e in segments:
        inside = (fix_t_s >= t_s[s]) & (fix_t_s <= t_s[e - 1])
        if inside.sum() < min_fixes:
            continue
        g = fix_en_m[inside]
        d = interp_rows(fix_t_s[inside], t_s, dr_en_m)
        dg, lg = _direction(g)
        dd, ld = _direction(d)
        if ld <= 0 or lg <= 0:
            continue
        rot = float(wrap180(np.degrees(np.arctan2(dg[0], dg[1]) - np.arctan2(dd[0], dd[1]))))
        return Alignment(
            True, rot, lg / ld, float(t_s[s]), float(t_s[e - 1]), int(inside.sum()), ""
        )
    return Alignment(
        False,
        0.0,
        1.0,
        float("nan"),
        float("nan"),
        0,
        "no straight stretch with enough GPS fixes: heading not aligned",
    )


def within_time_s(
    fix_t_s: FloatArray, error_m: FloatArray, limit_m: float, t_end_s: float
) -> float:
    """Time (since the start) of the first fix with an error above ``limit_m``.

    ``t_end_s`` when every fix is within the limit.
    """
    over = np.flatnonzero(error_m > limit_m)
    return float(fix_t_s[over[0]]) if over.size else float(t_end_s)


def _consistent(t_s: FloatArray, offset_m: FloatArray, tol_m: float) -> bool:
    """Offsets (k, 2) within ``tol_m`` of their least-squares line in time."""
    a = np.column_stack([np.ones(len(t_s)), t_s - t_s.mean()])
    coef, *_ = np.linalg.lstsq(a, offset_m, rcond=None)
    return bool(np.all(np.linalg.norm(offset_m - a @ coef, axis=1) <= tol_m))


@dataclass(frozen=True)
class Gate:
    """Which fixes the gate accepted, and where it re-acquired the GPS."""

    accepted: BoolArray  # (M,)
    reacquired_at_s: tuple[float, ...]  # the fix time of each re-acquisition


def gate_fixes(
    t_s: FloatArray,
    dr_en_m: FloatArray,
    fix_t_s: FloatArray,
    fix_en_m: FloatArray,
    start_s: float,
    start_en_m: FloatArray,
    gate_m: float,
    gate_mps: float,
    reacquire_fixes: int = 5,
) -> Gate:
    """Fixes that agree with dead reckoning from the last accepted one (see the docstring).

    The gate re-acquires: when the last ``reacquire_fixes`` consecutive fixes were all left
    out but agree with each other (their offsets from the dead-reckoned track lie within
    ``gate_m`` of a straight line in time: dead reckoning drifts smoothly over a few
    seconds, outliers jump), the dead reckoning is what drifted, not the GPS; they are
    accepted and the chain goes on from them.

    Args:
        t_s, dr_en_m: a dead-reckoned track (N,), (N, 2) (only its displacements matter).
        fix_t_s, fix_en_m: fixes (M,), (M, 2), in time order.
        start_s, start_en_m: where the chain starts (the start position).
        gate_m, gate_mps: the gate (``gate_m`` ≤ 0 accepts every fix).
        reacquire_fixes: consecutive consistent left-out fixes that reset the chain (0: never).
    """
    m = len(fix_t_s)
    if gate_m <= 0:
        return Gate(np.ones(m, dtype=bool), ())
    dr_at_fix = interp_rows(fix_t_s, t_s, dr_en_m)
    offset = fix_en_m - dr_at_fix  # the fix's position relative to the dead-reckoned track
    anchor_t, anchor_p = start_s, np.asarray(start_en_m, dtype=np.float64)
    anchor_dr = interp_rows(np.array([start_s]), t_s, dr_en_m)[0]
    accepted = np.zeros(m, dtype=bool)
    reacquired: list[float] = []
    run = 0  # consecutive fixes left out
    for j in range(m):
        pred = anchor_p + dr_at_fix[j] - anchor_dr
        if np.linalg.norm(fix_en_m[j] - pred) <= gate_m + gate_mps * abs(fix_t_s[j] - anchor_t):
            accepted[j] = True
            anchor_t, anchor_p, anchor_dr = fix_t_s[j], fix_en_m[j], dr_at_fix[j]
            run = 0
            continue
        run += 1
        if reacquire_fixes <= 0 or run < reacquire_fixes:
            continue
        win = slice(j - reacquire_fixes + 1, j + 1)
        if _consistent(fix_t_s[win], offset[win], gate_m):
            accepted[j - reacquire_fixes + 1 : j + 1] = True
            anchor_t, anchor_p, anchor_dr = fix_t_s[j], fix_en_m[j], dr_at_fix[j]
            reacquired.append(float(fix_t_s[j - reacquire_fixes + 1]))
            run = 0
    return Gate(accepted, tuple(reacquired))


@dataclass(frozen=True)
class Fused:
    """The usable estimate at the IMU times."""

    en_m: FloatArray  # (N, 2)
    last_fix: NDArray[np.int64]  # (N,) index of the fix each sample hangs from (−1: none)


def fuse_with_gps(
    t_s: FloatArray,
    dr_en_m: FloatArray,
    fix_t_s: FloatArray,
    fix_en_m: FloatArray,
    start_s: float,
    start_en_m: FloatArray,
) -> Fused:
    """GPS where available, dead reckoning from the last fix elsewhere.

    Args:
        t_s, dr_en_m: the dead-reckoned track (N,), (N, 2).
        fix_t_s, fix_en_m: the accepted fixes (M,), (M, 2), in time order.
        start_s, start_en_m: the start position (used when there is no fix at all).
    """
    if len(fix_t_s) == 0:
        dr_start = interp_rows(np.array([start_s]), t_s, dr_en_m)[0]
        en = np.asarray(start_en_m) + dr_en_m - dr_start
        return Fused(en, np.full(len(t_s), -1, dtype=np.int64))
    dr_at_fix = interp_rows(fix_t_s, t_s, dr_en_m)
    j = np.searchsorted(fix_t_s, t_s, side="right") - 1
    j = np.clip(j, 0, len(fix_t_s) - 1)  # before the first fix: back from the first one
    en = fix_en_m[j] + dr_en_m - dr_at_fix[j]
    return Fused(en, j.astype(np.int64))
