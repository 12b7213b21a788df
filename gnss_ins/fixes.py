"""Which GNSS fixes an estimator may use, and the ``--gps-outage`` windows: one rule for all.

A fix is *usable* when it has a finite latitude and longitude and a fix quality of at least
``min_fix_quality`` (GGA quality: 0 no fix, 1 GPS, 2 DGPS, 4/5 RTK; a NavSatFix status of
−1, NO_FIX, reads as quality 0). A recording that does not say (``FIX_UNKNOWN``, −1) is
given the benefit of the doubt. The baseline (:mod:`gnss_ins.baseline.gps`) and the
smoother (:mod:`gnss_ins.graph.build`) both call :func:`usable_fixes` and count what it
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
