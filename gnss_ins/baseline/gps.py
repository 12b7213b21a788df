"""The GPS fixes the baseline uses: quality filter, outage windows, local frame, course.

A fix is *valid* when :func:`gnss_ins.fixes.usable_fixes` says so (a finite position and a
fix quality of at least ``gps.min_fix_quality``; unknown quality, −1, is kept: the rule the
smoother uses too) and it is not thinned: fixes faster than ``gps.max_rate_hz`` are left
out (counted), as speed and course are differences of successive fixes. Valid fixes inside a
``--gps-outage START_S:DURATION_S`` window (seconds from the first message of the drive)
are *withheld*: the estimate never sees them, and the report compares against them. Every
left-out fix is counted. The origin of the local ENU frame is where the drive starts: the
median of the fixes while the car stands at the start (the receiver's first fixes can be
tens of metres off), or the first fix when the drive starts moving.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.baseline.yaw import integrate
from gnss_ins.config.baseline import GpsConfig
from gnss_ins.conventions import NS_PER_S
from gnss_ins.errors import InputError
from gnss_ins.fixes import Outage, parse_outage, usable_fixes
from gnss_ins.gaps import thin_to_rate
from gnss_ins.geo import LocalFrame
from gnss_ins.series import GnssSeries

__all__ = [  # Outage and parse_outage live in gnss_ins.fixes, shared with the smoother
    "GpsFixes",
    "Outage",
    "course_deg",
    "estimate_latency_s",
    "parse_outage",
    "prepare_gps",
    "valid_fixes",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class GpsFixes:
    """The drive's fixes on the baseline's time axis and in its local frame.

    Attributes:
        stamp_ns: (M,) the fixes' stamps (latency removed).
        t_s: (M,) seconds since the drive's first message (latency removed).
        t_recorded_s: (M,) the same as recorded (what the outage windows apply to).
        enu_m: (M, 3) antenna positions in the local frame (NaN where invalid).
        valid: (M,) finite position, good enough fix quality, not thinned.
        withheld: (M,) valid fixes inside an outage window.
        thinned: (M,) good fixes left out to keep at most ``gps.max_rate_hz``.
    """

    stamp_ns: NDArray[np.int64]
    t_s: FloatArray
    t_recorded_s: FloatArray
    enu_m: FloatArray
    valid: BoolArray
    withheld: BoolArray
    thinned: BoolArray

    @property
    def available(self) -> BoolArray:
        """Valid fixes the estimate may use."""
        out: BoolArray = self.valid & ~self.withheld
        return out


def valid_fixes(gnss: GnssSeries, cfg: GpsConfig) -> BoolArray:
    """The fixes :func:`gnss_ins.fixes.usable_fixes` keeps at ``cfg.min_fix_quality``."""
    return usable_fixes(gnss, cfg.min_fix_quality)


def prepare_gps(
    gnss: GnssSeries | None,
    t0_ns: int,
    cfg: GpsConfig,
    outages: Sequence[Outage],
    rest_window_s: tuple[float, float] | None,
    latency_s: float = 0.0,
) -> tuple[GpsFixes, LocalFrame]:
    """Filter the fixes, apply the outages, and choose the local frame (see the docstring).

    Args:
        gnss: the drive's GPS series.
        t0_ns: the first message of the drive (the outage windows' zero).
        cfg: the ``[gps]`` section.
        outages: withheld windows.
        rest_window_s: (start, end) of the stationary interval the drive starts with, or None.
        latency_s: subtracted from the fix stamps (the outage windows apply to the stamps as
            recorded).

    Raises:
        InputError: no GPS stream, no valid fix, or every valid fix withheld.
    """
    if gnss is None or len(gnss) == 0:
        raise InputError(
            "the baseline needs GPS fixes (to align the heading, anchor the position and "
            "check the dead reckoning) and the drive has none; pass the GPS file too"
        )
    usable = valid_fixes(gnss, cfg)
    t_recorded: FloatArray = (gnss.stamp_ns - np.int64(t0_ns)).astype(np.float64) / NS_PER_S
    valid = usable.copy()
    valid[usable] = thin_to_rate(t_recorded[usable], cfg.max_rate_hz)
    if not valid.any():
        raise InputError(
            f"none of the {len(gnss)} GPS messages has a usable fix (finite position, fix "
            f"quality ≥ gps.min_fix_quality = {cfg.min_fix_quality}); qualities seen: "
            f"{sorted(set(gnss.fix_quality.tolist()))}"
        )
    stamp = gnss.stamp_ns - np.int64(round(latency_s * NS_PER_S))
    t = (stamp - np.int64(t0_ns)).astype(np.float64) / NS_PER_S
    withheld = np.zeros(len(t), dtype=bool)
    for o in outages:
        withheld |= o.covers(t_recorded)
    withheld &= valid
    available = valid & ~withheld
    if not available.any():
        raise InputError(
            f"the --gps-outage windows withhold all {int(valid.sum())} valid GPS fixes; "
            "leave some fixes to the estimate"
        )
    idx = np.flatnonzero(available)
    start = idx[:1]
    if rest_window_s is not None:
        at_rest = idx[(t[idx] >= rest_window_s[0]) & (t[idx] <= rest_window_s[1])]
        if at_rest.size:
            start = at_rest
    alt = gnss.alt_m[start]
    frame = LocalFrame(
        float(np.median(gnss.lat_deg[start])),
        float(np.median(gnss.lon_deg[start])),
        float(np.median(alt[np.isfinite(alt)])) if np.isfinite(alt).any() else 0.0,
    )
    enu = np.full((len(t), 3), np.nan)
    alt_all = np.where(np.isfinite(gnss.alt_m), gnss.alt_m, frame.alt_m)
    enu[valid] = frame.to_enu(gnss.lat_deg[valid], gnss.lon_deg[valid], alt_all[valid])
    thinned = usable & ~valid
    return GpsFixes(stamp, t, t_recorded, enu, valid, withheld, thinned), frame


def course_deg(
    t_s: FloatArray, enu_m: FloatArray, min_speed_mps: float, max_dt_s: float
) -> tuple[FloatArray, FloatArray]:
    """GPS course (clockwise from true north) between successive fixes.

    Only pairs at least ``min_speed_mps`` apart per second and at most ``max_dt_s`` apart
    in time count. Returns (mid-times, course in degrees [0, 360)).
    """
    if len(t_s) < 2:
        return np.zeros(0), np.zeros(0)
    d = np.diff(enu_m[:, :2], axis=0)
    dt = np.diff(t_s)
    fast = (np.linalg.norm(d, axis=1) / dt >= min_speed_mps) & (dt <= max_dt_s)
    mid = 0.5 * (t_s[1:] + t_s[:-1])
    return mid[fast], np.mod(np.degrees(np.arctan2(d[fast, 0], d[fast, 1])), 360.0)


def estimate_latency_s(
    t_s: FloatArray,
    accel_fwd_mps2: FloatArray,
    speed_t_s: FloatArray,
    speed_mps: FloatArray,
    max_dt_s: float,
    span: int = 3,
    search_s: tuple[float, float] = (-0.5, 2.0),
) -> tuple[float, float]:
    """How late the GPS fixes are stamped: the lag that best lines up GPS speed changes
    with the IMU's integrated forward acceleration.

    For GPS speeds ``span`` steps apart (each speed at the mid-time of its two fixes) the
    change ``v_{i+span} − v_i`` is compared with the IMU's ``∫ a dt`` between the same
    times minus the lag; a change over a few seconds keeps the receiver's noise small
    against the signal. Speeds more than 2 m/s from their 5-point median (outlier fixes)
    are left out. The lag with the highest correlation is refined by a parabola through
    its neighbours.

    Returns (latency_s, correlation at it); (0, nan) with too few speeds.
    """
    if speed_t_s.size < span + 10:
        return 0.0, float("nan")
    # An outlier fix makes two speeds jump by metres per second: leave those out.
    from scipy.signal import medfilt  # here: scipy.signal costs 0.6 s to import, every run

    med = medfilt(speed_mps, 5)
    clean = np.abs(speed_mps - med) <= 2.0
    speed_t_s, speed_mps = speed_t_s[clean], speed_mps[clean]
    vel = integrate(t_s, accel_fwd_mps2)
    t_a, t_b = speed_t_s[:-span], speed_t_s[span:]
    keep = (
        (t_b - t_a <= span * max_dt_s)
        & (t_a - search_s[1] >= t_s[0])
        & (t_b - search_s[0] <= t_s[-1])
    )
    dv = (speed_mps[span:] - speed_mps[:-span])[keep]
    t_a, t_b = t_a[keep], t_b[keep]
    if dv.size < 10 or np.std(dv) == 0:
        return 0.0, float("nan")
    lags = np.arange(search_s[0], search_s[1] + 1e-9, 0.02)
    corr = np.array(
        [
            np.corrcoef(np.interp(t_b - lag, t_s, vel) - np.interp(t_a - lag, t_s, vel), dv)[0, 1]
            for lag in lags
        ]
    )
    k = int(np.nanargmax(corr))
    lag = float(lags[k])
    if 0 < k < len(lags) - 1:
        c0, c1, c2 = corr[k - 1], corr[k], corr[k + 1]
        den = c0 - 2 * c1 + c2
        if den < 0:
            lag += 0.02 * 0.5 * (c0 - c2) / den
    return lag, float(corr[k])
