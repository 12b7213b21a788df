"""Which GNSS fixes an estimator may use, and the ``--gps-outage`` windows: one rule for all.

A fix is *usable* when it has a finite latitude and longitude and a fix quality of at least
``min_fix_quality`` (GGA quality: 0 no fix, 1 GPS, 2 DGPS, 4/5 RTK; a NavSatFix status of
−1, NO_FIX, reads as quality 0). A recording that does not say (``FIX_UNKNOWN``, −1) is
given the benefit of the doubt. The baseline (:mod:`gnss_ins.baseline.gps`) and the
smoother (:mod:`gnss_ins.factors.problem`) both call :func:`usable_fixes` and count what it
leaves out.

An outage window ``START_S:DURATION_S`` withholds the usable fixes whose receive stamps
fall in [start, start + duration), in seconds from the drive's *first message* (of any
stream: IMU, magnetometer or GPS), in every command.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.errors import InputError
from gnss_ins.series import FIX_UNKNOWN, GnssSeries

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

MIN_FIX_QUALITY = 1
"""The default lowest usable GGA fix quality: a real fix, GPS or better."""

OUTAGE_HELP = (
    "withhold the GPS fixes in this window, START_S:DURATION_S in seconds from the drive's "
    "first message (any stream); repeatable"
)
"""The one help text of ``--gps-outage``, in every command."""


def usable_fixes(gnss: GnssSeries, min_fix_quality: int = MIN_FIX_QUALITY) -> BoolArray:
    """(N,) True for fixes with a finite position and quality ≥ ``min_fix_quality``
    (unknown quality kept)."""
    finite = np.isfinite(gnss.lat_deg) & np.isfinite(gnss.lon_deg)
    quality = (gnss.fix_quality >= min_fix_quality) | (gnss.fix_quality == FIX_UNKNOWN)
    out: BoolArray = finite & quality
    return out


@dataclass(frozen=True)
class Outage:
    """A window of withheld GPS fixes, seconds from the drive's first message."""

    start_s: float
    duration_s: float

    def covers(self, t_s: FloatArray) -> BoolArray:
        out: BoolArray = (t_s >= self.start_s) & (t_s < self.start_s + self.duration_s)
        return out


def parse_outage(text: str) -> Outage:
    """``START_S:DURATION_S`` (seconds) as an :class:`Outage`."""
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        start, duration = float(parts[0]), float(parts[1])
    except ValueError:
        raise InputError(
            f"--gps-outage {text!r}: expected START_S:DURATION_S in seconds, e.g. 120:30"
        ) from None
    if not (np.isfinite(start) and np.isfinite(duration)) or start < 0 or duration <= 0:
        raise InputError(
            f"--gps-outage {text!r}: the start must be ≥ 0 and the duration > 0 seconds"
        )
    return Outage(start, duration)


SPAN_TOLERANCE_S = 1.0
"""Fixes this close outside the IMU's span (one GNSS interval) are counted, not warned of."""


def outside_imu_span(
    fix_t_s: FloatArray, usable: BoolArray, imu_start_s: float, imu_end_s: float
) -> tuple[BoolArray, list[str]]:
    """The usable fixes outside the IMU's time span (no estimator can use them), and the
    warning that names them as such: one rule for the smoother and the baseline.

    Times are seconds from the drive's first message. A fix outside the span is neither a
    bad fix nor one the baseline's gate left out: the IMU recording ends before (or starts
    after) the GPS one. Fixes at most :data:`SPAN_TOLERANCE_S` outside (the first fix a
    moment before the IMU's first sample) are counted without a warning.
    """
    t = np.asarray(fix_t_s, dtype=np.float64)
    out: BoolArray = usable & ((t < imu_start_s) | (t > imu_end_s))
    n, total = int(out.sum()), int(usable.sum())
    beyond = np.maximum(imu_start_s - t[out], t[out] - imu_end_s)
    if not n or beyond.max() <= SPAN_TOLERANCE_S:
        return out, []
    before, after = int((out & (t < imu_start_s)).sum()), int((out & (t > imu_end_s)).sum())
    where = ", ".join(
        part
        for part in (
            f"{before} before it starts" if before else "",
            f"{after} after it ends" if after else "",
        )
        if part
    )
    return out, [
        f"{n} of {total} usable GPS fixes lie outside the IMU's time span ({where}; IMU "
        f"{imu_start_s:.1f}-{imu_end_s:.1f} s, fixes {t[usable].min():.1f}-"
        f"{t[usable].max():.1f} s from the first message) and are not used: the IMU recording "
        "is shorter than the GPS one; check that the IMU file is complete"
    ]
