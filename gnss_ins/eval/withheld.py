r"""The one withheld-fix metric: every number the project prints about GPS outages.

The error at a withheld fix k is the horizontal distance between the fix and the estimate's
antenna position at the fix's time of validity:

    e_k(τ) = ‖ z_k − a(t_k − τ) ‖_EN

where z_k is the fix (ENU), t_k its stamp, a(t) the estimate's antenna track (the
smoother's predicted antenna; an estimator without a lever arm gives its own position) and
τ a time offset. Receivers deliver fixes late (the lab's pucks by ~0.6 s), and estimators
differ in whether they model it: one that reports true time and one that reports receive
time must score alike. So each run is aligned to the fixes it *saw*: τ (and nothing else)
is fitted on the fixes outside the outage, at least ``margin_s`` (10 s) from any withheld
fix, by minimising their median error; the withheld fixes are then scored at that τ, and τ
is reported beside the error. Without the alignment a perfect estimate of a car at
``speed`` would show ``0.6 s × speed`` (≈ 5 m on drive1) at every withheld fix.

The track is interpolated at ``t_k − τ`` as a cubic Hermite curve through its samples'
positions and velocities (states are 1 s apart: a straight line between them would sag up
to ~0.5 m in a city turn), linearly when no velocities are given. Fixes outside the track's
time span are not scored (NaN). τ is searched on a 20 ms grid over ±``max_offset_s``, then
refined to 1 ms around the best grid point (the median is not smooth: no gradient method).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins.geo import LocalFrame
from gnss_ins.series import Trajectory

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

MARGIN_S = 10.0  # fixes this close to a withheld one do not take part in the alignment
MAX_OFFSET_S = 2.0  # the alignment's search range, ± seconds
MIN_ALIGN_FIXES = 5  # fewer alignment fixes than this: no fit, τ = 0
GRID_STEP_S = 0.02
FINE_STEP_S = 0.001


@dataclass(frozen=True)
class WithheldScore:
    """The estimate's error at the withheld fixes after the time alignment.

    Attributes:
        errors_m: (K,) horizontal error at each withheld fix (NaN outside the track's span).
        offset_s: the fitted τ: fix stamps moved back by τ meet the track.
        align_median_m: the median error of the alignment fixes at τ.
        n_align: how many fixes the alignment used (0: too few, τ = 0 unfitted).
    """

    errors_m: FloatArray
    offset_s: float
    align_median_m: float
    n_align: int

    @property
    def n(self) -> int:
        return int(np.count_nonzero(np.isfinite(self.errors_m)))

    def stat(self, name: str) -> float:
        """``median``, ``p95`` or ``max`` of the finite errors (NaN when there are none)."""
        e = self.errors_m[np.isfinite(self.errors_m)]
        if e.size == 0:
            return float("nan")
        if name == "median":
            return float(np.median(e))
        if name == "p95":
            return float(np.percentile(e, 95.0))
        if name == "max":
            return float(np.max(e))
        raise ValueError(f"unknown statistic {name!r}: median, p95 or max")

    def to_dict(self) -> dict[str, Any]:
        """The summary's entry (JSON: None where undefined)."""

        def num(v: float) -> float | None:
            return v if np.isfinite(v) else None

        return {
            "median": num(self.stat("median")),
            "p95": num(self.stat("p95")),
            "max": num(self.stat("max")),
            "n": self.n,
            "time_offset_s": self.offset_s,
            "alignment_median_m": num(self.align_median_m),
            "alignment_fixes": self.n_align,
        }


def track_at(
    track_t_s: FloatArray,
    track_en_m: FloatArray,
    track_vel_mps: FloatArray | None,
    q_s: FloatArray,
) -> FloatArray:
    """The track's east/north at times ``q_s`` (cubic Hermite with velocities, else
    linear); NaN outside the track's span."""
    n = len(track_t_s)
    out = np.full((len(q_s), 2), np.nan)
    ok = (q_s >= track_t_s[0]) & (q_s <= track_t_s[-1])
    if n < 2 or not ok.any():
        return out
    q = q_s[ok]
    i = np.clip(np.searchsorted(track_t_s, q, side="right") - 1, 0, n - 2)
    h = track_t_s[i + 1] - track_t_s[i]
    s = ((q - track_t_s[i]) / h)[:, None]
    p0, p1 = track_en_m[i, :2], track_en_m[i + 1, :2]
    if track_vel_mps is None:
        out[ok] = p0 + s * (p1 - p0)
        return out
    m0, m1 = track_vel_mps[i, :2] * h[:, None], track_vel_mps[i + 1, :2] * h[:, None]
    s2, s3 = s * s, s * s * s
    out[ok] = (
        (2 * s3 - 3 * s2 + 1) * p0
        + (s3 - 2 * s2 + s) * m0
        + (-2 * s3 + 3 * s2) * p1
        + (s3 - s2) * m1
    )
    return out


def score_withheld(
    track_stamp_ns: NDArray[np.int64],
    track_enu_m: FloatArray,
    fix_stamp_ns: NDArray[np.int64],
    fix_enu_m: FloatArray,
    withheld: BoolArray,
    *,
    track_vel_enu_mps: FloatArray | None = None,
    margin_s: float = MARGIN_S,
    max_offset_s: float = MAX_OFFSET_S,
) -> WithheldScore:
    """Score an estimate at the withheld fixes, aligned in time on the fixes it saw.

    Args:
        track_stamp_ns: (N,) strictly increasing stamps of the estimate's antenna track.
        track_enu_m: (N, 2+) its antenna east/north(/up) in the fixes' frame, m.
        fix_stamp_ns: (M,) the fixes' stamps (as the estimate was given them).
        fix_enu_m: (M, 2+) the fixes in the same frame, m (NaN rows ignored).
        withheld: (M,) the fixes the estimate did not see (the outage).
        track_vel_enu_mps: (N, 2+) the track's velocity, for the Hermite interpolation.
        margin_s: alignment fixes keep this far (s) from every withheld fix.
        max_offset_s: the fitted τ lies within ± this.
    """
    t0 = int(track_stamp_ns[0])
    tt = (track_stamp_ns - t0) / 1e9
    ft = (fix_stamp_ns - t0) / 1e9
    finite = np.all(np.isfinite(fix_enu_m[:, :2]), axis=1)
    wt = ft[withheld]
    align = finite & ~withheld
    if wt.size:
        nearest = np.min(np.abs(ft[:, None] - wt[None, :]), axis=1)
        align &= nearest > margin_s
    za, ta = fix_enu_m[align, :2], ft[align]

    def median_error(tau: float) -> float:
        d = np.hypot(*(track_at(tt, track_enu_m, track_vel_enu_mps, ta - tau) - za).T)
        d = d[np.isfinite(d)]
        return float(np.median(d)) if d.size >= MIN_ALIGN_FIXES else float("inf")

    offset, align_median, n_align = 0.0, float("nan"), int(np.count_nonzero(align))
    if n_align >= MIN_ALIGN_FIXES:
        grid = np.arange(-max_offset_s, max_offset_s + GRID_STEP_S / 2, GRID_STEP_S)
        costs = np.array([median_error(float(g)) for g in grid])
        if np.isfinite(costs).any():
            best = float(grid[int(np.argmin(costs))])
            fine = best + np.arange(-GRID_STEP_S, GRID_STEP_S + FINE_STEP_S / 2, FINE_STEP_S)
            fine = fine[np.abs(fine) <= max_offset_s + 1e-9]
            fine_costs = np.array([median_error(float(g)) for g in fine])
            offset = round(float(fine[int(np.argmin(fine_costs))]), 6)
            align_median = float(np.min(fine_costs))
        else:
            n_align = 0
    else:
        n_align = 0
    w = withheld & finite
    pred = track_at(tt, track_enu_m, track_vel_enu_mps, ft[w] - offset)
    errors = np.hypot(*(pred - fix_enu_m[w, :2]).T)
    return WithheldScore(errors, offset, align_median, n_align)


def score_trajectory(
    traj: Trajectory,
    frame: LocalFrame,
    fix_stamp_ns: NDArray[np.int64],
    fix_enu_m: FloatArray,
    withheld: BoolArray,
) -> WithheldScore:
    """:func:`score_withheld` for an estimate given as a trajectory (no lever arm: its own
    position is its antenna), the fixes in ``frame``.

    The positions are converted to ``frame`` through their geodetic columns; the velocities
    stay in the trajectory's own ENU axes (origins a few km apart turn them by < 1e-3°).
    """
    enu = frame.to_enu(traj.lat_deg, traj.lon_deg, traj.alt_m)
    return score_withheld(
        traj.stamp_ns, enu, fix_stamp_ns, fix_enu_m, withheld, track_vel_enu_mps=traj.vel_enu_mps
    )
