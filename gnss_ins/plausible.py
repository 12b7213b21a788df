"""Physically plausible ranges of the estimated calibration (a car, a GNSS puck on its roof).

Shared by the smoother and the baseline: an estimate outside these ranges is reported with a
warning in ``summary.json``, on the console and in the report, never silently.
"""

from __future__ import annotations

PLAUSIBLE = {
    "x_c_m": (-0.5, 3.0),
    "gnss_latency_s": (0.0, 1.5),
    "antenna_distance_m": (0.0, 2.5),
    "mount_deg": (-20.0, 20.0),
}
X_C_SIGMA_MAX_M = 0.2  # a larger σ of x_c: the drive does not determine it


def outside(name: str, value: float) -> bool:
    """Whether ``value`` lies outside the plausible range ``PLAUSIBLE[name]``."""
    lo, hi = PLAUSIBLE[name]
    return not lo <= value <= hi
