"""Detect intervals where the vehicle is at rest, from the IMU alone.

A sample is at rest when, over a centred window of ``window_s``, the mean gyro magnitude
is below ``gyro_max_radps`` and the standard deviation of the specific-force magnitude is
below ``accel_std_max_mps2`` (both frame-independent). Runs of rest samples at least
``min_duration_s`` long are the stationary intervals. Used for the gravity (frame) check,
for biases, and reported by ``inspect``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gnss_ins.config.common import StationaryConfig


def _centred_mean(x: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Mean of x over a centred window of n samples (shrinking at the ends)."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    idx = np.arange(len(x))
    lo = np.clip(idx - n // 2, 0, len(x))
    hi = np.clip(idx + n // 2 + 1, 0, len(x))
    out: NDArray[np.float64] = (c[hi] - c[lo]) / (hi - lo)
    return out


def stationary_mask(
    stamp_ns: NDArray[np.int64],
    accel_mps2: NDArray[np.float64],
    gyro_radps: NDArray[np.float64],
    cfg: StationaryConfig,
) -> NDArray[np.bool_]:
    """Boolean mask of samples inside a stationary interval (see module docstring)."""
    n_samples = len(stamp_ns)
    if n_samples < 3:
        return np.zeros(n_samples, dtype=bool)
    dt = float(np.median(np.diff(stamp_ns))) / 1e9
    n = max(3, round(cfg.window_s / dt)) if dt > 0 else 3
    g = np.linalg.norm(gyro_radps, axis=1)
    a = np.linalg.norm(accel_mps2, axis=1)
    g_mean = _centred_mean(g, n)
    a_mean = _centred_mean(a, n)
    a_var = np.maximum(_centred_mean(a * a, n) - a_mean**2, 0.0)
    rest = (g_mean < cfg.gyro_max_radps) & (np.sqrt(a_var) < cfg.accel_std_max_mps2)
    mask = np.zeros(n_samples, dtype=bool)
    for start, end in _runs(rest):
        if (stamp_ns[end - 1] - stamp_ns[start]) / 1e9 >= cfg.min_duration_s:
            mask[start:end] = True
    return mask


def _runs(flags: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[start, end) index pairs of the runs of True in ``flags``."""
    padded = np.concatenate([[False], flags, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(s), int(e)) for s, e in zip(edges[::2], edges[1::2], strict=True)]


def stationary_intervals(
    stamp_ns: NDArray[np.int64],
    accel_mps2: NDArray[np.float64],
    gyro_radps: NDArray[np.float64],
    cfg: StationaryConfig,
) -> list[tuple[int, int]]:
    """Stationary intervals as (first stamp_ns, last stamp_ns) pairs."""
    mask = stationary_mask(stamp_ns, accel_mps2, gyro_radps, cfg)
    return [(int(stamp_ns[s]), int(stamp_ns[e - 1])) for s, e in _runs(mask)]
