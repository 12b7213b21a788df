"""The time structure both estimators check: long gaps in a stream (where they are, and the
refusal for them), and fixes faster than an estimator uses (thinned, counted).

Across a gap of minutes (a receiver unplugged) or of a day (a clock jump in the middle of a
recording) neither estimator has an IMU constraint: the smoother would fill the gap with a
state per second (a day: 86 400 states and gigabytes), the baseline would integrate one
sample over it and write rows for all of it. Both refuse instead, naming the gap.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime

import numpy as np
from numpy.typing import NDArray

from gnss_ins.conventions import NS_PER_S
from gnss_ins.errors import InputError


@dataclass(frozen=True)
class Gap:
    """A step between two samples of a stream longer than a limit."""

    start_ns: int  # the sample before the gap
    length_s: float
    after_first_s: float  # the gap's start, seconds after the drive's first message


def long_gaps(stamp_ns: NDArray[np.int64], max_gap_s: float, first_ns: int) -> list[Gap]:
    """Every step of ``stamp_ns`` (sorted) longer than ``max_gap_s``."""
    step = np.diff(stamp_ns)
    idx = np.flatnonzero(step > round(max_gap_s * NS_PER_S))
    return [
        Gap(int(stamp_ns[k]), float(step[k]) / NS_PER_S, (int(stamp_ns[k]) - first_ns) / NS_PER_S)
        for k in idx
    ]


def _utc(stamp_ns: int) -> str:
    return datetime.fromtimestamp(stamp_ns / NS_PER_S, tz=UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


def refuse_long_gaps(
    stamp_ns: NDArray[np.int64], max_gap_s: float, first_ns: int, who: str, key: str
) -> None:
    """Raise :class:`InputError` when the IMU stream has a gap longer than ``max_gap_s``.

    Args:
        stamp_ns: the IMU stamps.
        max_gap_s: the longest gap the estimator bridges.
        first_ns: the drive's first message (the gap's place is given from it).
        who: "the smoother" / "the baseline" (for the message).
        key: the config key of the limit (for the message).
    """
    gaps = long_gaps(stamp_ns, max_gap_s, first_ns)
    if not gaps:
        return
    g = max(gaps, key=lambda gap: gap.length_s)
    more = f" (and {len(gaps) - 1} more over {max_gap_s:g} s)" if len(gaps) > 1 else ""
    raise InputError(
        f"the IMU stream stops for {g.length_s:.1f} s at {g.after_first_s:.1f} s after the "
        f"start ({_utc(g.start_ns)}){more}; {who} bridges IMU gaps up to {max_gap_s:g} s "
        f"({key}): cut the recording at the gap and process each part, or raise {key}"
    )


def thin_to_rate(t_s: NDArray[np.float64], max_rate_hz: float) -> NDArray[np.bool_]:
    """Which of the sorted times to keep so that kept ones are at least 0.75/``max_rate_hz``
    apart (the first kept; a receiver at the rate with jitter keeps every fix)."""
    keep = np.zeros(len(t_s), dtype=bool)
    if len(t_s) == 0:
        return keep
    min_step = 0.75 / max_rate_hz
    if np.all(np.diff(t_s) >= min_step):
        keep[:] = True
        return keep
    last = -np.inf
    for i, t in enumerate(t_s.tolist()):
        if t - last >= min_step:
            keep[i] = True
            last = t
    return keep


GNSS_COVERAGE_MIN = 0.5
"""Least share of the IMU's span the GNSS must cover (fixes at most the bridge apart)
before the estimators warn that most of the drive rests on the IMU alone."""


def gnss_coverage_warnings(
    fix_t_s: NDArray[np.float64], start_s: float, end_s: float, bridge_s: float, bridge_from: str
) -> list[str]:
    """Warnings when the fixes cover less than :data:`GNSS_COVERAGE_MIN` of the IMU's span
    [``start_s``, ``end_s``], or leave it longer than ``bridge_s`` without a fix (the time the
    IMU alone stays within its limit: ``bridge_from`` says which). Both estimators call it on
    the recording's usable fixes (those a ``--gps-outage`` withholds count as present: the
    user chose that outage). Times in seconds from the drive's first message."""
    t = np.sort(np.asarray(fix_t_s, dtype=np.float64))
    t = t[(t >= start_s) & (t <= end_s)]
    span = end_s - start_s
    if span <= 0 or t.size == 0:
        return []
    edges = np.concatenate([[start_s], t, [end_s]])
    steps = np.diff(edges)
    inner = np.diff(t)
    covered = float(inner[inner <= bridge_s].sum())
    out = []
    if covered < GNSS_COVERAGE_MIN * span:
        out.append(
            f"the GNSS covers {covered / span:.0%} of the drive ({covered:.0f} of {span:.0f} s "
            f"with fixes at most {bridge_s:.0f} s apart): the rest rests on the IMU and the "
            "car's constraints; expect the error to grow there (see the σ)"
        )
    long = np.flatnonzero(steps > bridge_s)
    if long.size:
        order = long[np.argsort(steps[long])[::-1]][:3]
        where = ", ".join(f"{steps[i]:.0f} s at {edges[i]:.0f}-{edges[i + 1]:.0f} s" for i in order)
        out.append(
            f"the GNSS leaves {long.size} gap(s) longer than the {bridge_s:.0f} s the IMU "
            f"bridges ({bridge_from}): {where}"
        )
    return out
