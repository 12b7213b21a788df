"""Errors of a trajectory against a truth trajectory (pure numpy).

Truth (the simulator's ``truth.csv``, IMU position) is interpolated linearly to the
estimate's stamps (position, velocity) and on the unwrapped heading; both are compared in
the truth's ENU frame after converting the estimate's geodetic coordinates.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins.errors import InputError
from gnss_ins.geo import LocalFrame
from gnss_ins.series import Trajectory

FloatArray = NDArray[np.float64]


def trajectory_at(
    traj: Trajectory, stamp_ns: NDArray[np.int64], frame: LocalFrame | None = None
) -> tuple[FloatArray, FloatArray]:
    """A trajectory's position (ENU) and heading (deg) interpolated at the given stamps.

    Positions are in ``frame`` (from the geodetic columns) or, when None, in the
    trajectory's own ENU frame; headings are interpolated unwrapped.
    """
    enu = traj.enu_m if frame is None else frame.to_enu(traj.lat_deg, traj.lon_deg, traj.alt_m)
    t = (traj.stamp_ns - traj.stamp_ns[0]).astype(np.float64)
    q = (stamp_ns - traj.stamp_ns[0]).astype(np.float64)
    pos = np.column_stack([np.interp(q, t, enu[:, k]) for k in range(3)])
    head = np.degrees(np.interp(q, t, np.unwrap(np.radians(traj.heading_deg)))) % 360.0
    return pos, head


MIN_OVERLAP = 0.5  # less of the estimate inside the truth's time span: a warning
SAME_DRIVE_RMSE_M = 50.0  # a horizontal RMSE above this: probably another drive's truth
SAME_DRIVE_HEADING_DEG = 45.0  # ... or a heading RMSE above this


def _utc(stamp_ns: int) -> str:
    return datetime.fromtimestamp(stamp_ns / 1e9, tz=UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


def check_overlap(est: Trajectory, truth: Trajectory, est_name: str, truth_name: str) -> float:
    """The fraction of the estimate's rows inside the truth's time span.

    Raises:
        InputError: none of them is (the truth of another drive, or of another day).
    """
    if len(est.stamp_ns) == 0 or len(truth.stamp_ns) == 0:
        raise InputError(f"{est_name if len(est.stamp_ns) == 0 else truth_name}: has no rows")
    inside = (est.stamp_ns >= truth.stamp_ns[0]) & (est.stamp_ns <= truth.stamp_ns[-1])
    if not inside.any():
        raise InputError(
            f"{est_name} ({_utc(int(est.stamp_ns[0]))} to {_utc(int(est.stamp_ns[-1]))}) and "
            f"{truth_name} ({_utc(int(truth.stamp_ns[0]))} to {_utc(int(truth.stamp_ns[-1]))}) "
            "have no time in common: give the truth of the same drive"
        )
    return float(inside.mean())


def same_drive_warnings(ev: dict[str, Any], overlap: float) -> list[str]:
    """Warnings for an evaluation that does not look like the truth of the same drive."""
    out = []
    if overlap < MIN_OVERLAP:
        out.append(
            f"only {overlap:.0%} of the estimate lies in the truth's time span: the errors "
            "cover that part alone"
        )
    rmse, head = ev["horizontal"]["rmse_m"], ev["heading_rmse_deg"]
    if (np.isfinite(rmse) and rmse > SAME_DRIVE_RMSE_M) or (
        np.isfinite(head) and head > SAME_DRIVE_HEADING_DEG
    ):
        out.append(
            f"the horizontal RMSE is {rmse:.0f} m and the heading RMSE {head:.0f}°: is the "
            "truth of the same drive (same scenario and seed)?"
        )
    return out


def _stats(err: FloatArray) -> dict[str, float]:
    if err.size == 0:
        return {"rmse_m": float("nan"), "max_m": float("nan"), "n": 0}
    return {
        "rmse_m": float(np.sqrt(np.mean(err**2))),
        "max_m": float(np.max(np.abs(err))),
        "n": int(err.size),
    }


def trajectory_errors(
    est: Trajectory,
    truth: Trajectory,
    outages_s: list[tuple[float, float]] | None = None,
    t0_ns: int | None = None,
) -> dict[str, Any]:
    """Horizontal/vertical/heading errors overall and inside each outage window.

    ``outages_s`` are (start, duration) in seconds from ``t0_ns`` (default: the truth's
    first stamp). Rows of the estimate outside the truth's time span are ignored.
    """
    inside = (est.stamp_ns >= truth.stamp_ns[0]) & (est.stamp_ns <= truth.stamp_ns[-1])
    stamps = est.stamp_ns[inside]
    frame = LocalFrame(*truth.origin)
    e = frame.to_enu(est.lat_deg[inside], est.lon_deg[inside], est.alt_m[inside])
    tp, th = trajectory_at(truth, stamps)
    d = e - tp
    horiz = np.hypot(d[:, 0], d[:, 1])
    dh = (est.heading_deg[inside] - th + 180.0) % 360.0 - 180.0
    out: dict[str, Any] = {
        "horizontal": _stats(horiz),
        "vertical": _stats(d[:, 2]),
        "heading_rmse_deg": float(np.sqrt(np.mean(dh**2))) if dh.size else float("nan"),
        "heading_max_deg": float(np.max(np.abs(dh))) if dh.size else float("nan"),
    }
    if stamps.size > 10:
        # Relative error over 10 s: the error's change between rows 10 s apart.
        ts = (stamps - stamps[0]) / 1e9
        j = np.searchsorted(ts, ts + 10.0)
        ok = j < len(ts)
        rel = np.linalg.norm(d[j[ok], :2] - d[ok, :2], axis=1)
        out["relative_10s_rms_m"] = float(np.sqrt(np.mean(rel**2))) if rel.size else float("nan")
    t0 = truth.stamp_ns[0] if t0_ns is None else t0_ns
    windows = []
    for start, length in outages_s or []:
        ts = (stamps - t0) / 1e9
        w = (ts >= start) & (ts < start + length)
        windows.append({"start_s": start, "duration_s": length, **_stats(horiz[w])})
    out["outages"] = windows
    return out
