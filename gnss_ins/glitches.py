"""Single-sample IMU glitches: values inside the sensor's range that no car can produce.

A corrupted sample the sensor's range does not catch (a bit error, a line spliced from two,
a driver that misreads one field) reads, say, 140 m/s² in one sample between neighbours
that read 0.3 and 0.4. The readers keep it (±16 g), and one such sample is a velocity
jump of 140 m/s² × 25 ms = 3.5 m/s that the estimators must explain: eight of them in a
10-min simulated city drive take the smoother's relative 10 s error from 0.60 to 1.31 m
and its x_c error from −2 to +24 cm (``benchmarks/imu_glitches.py``, seed 1; dropped:
0.60 m, −2 cm).

The rule, per axis of one sensor (x the series, i an interior sample)::

    h_i = min(|x_i − x_{i−1}|, |x_i − x_{i+1}|)      with x_i − x_{i−1} and x_i − x_{i+1}
                                                       of the same sign (a peak or a dip)
    glitch  ⇔  h_i > T_i  and  |x_{i+1} − x_{i−1}| < h_i / AGREE_RATIO
    T_i = max(floor, SPREAD_FACTOR · s_i),   s_i = 1.4826 · median |Δx| over ±WINDOW steps

The jump from both neighbours must exceed many g (``floor``: :data:`GLITCH_ACCEL_MPS2`,
:data:`GLITCH_GYRO_RADPS` in :mod:`gnss_ins.limits`) and many times the local robust spread
of the sample-to-sample differences (a road so rough that the samples differ by metres per
second squared from one to the next raises the threshold with it), while the two
neighbours agree with each other. A genuine step (the value stays), a bump of two or more
samples (a pothole the sensor's filter spreads over its output interval) and the first and
last samples (one neighbour: nothing to check against) are never flagged.

Measured on every real recording in ``../shared/data/real`` (20 IMU series: 15 bags and 5
CSV files, the 11-min drive1 among them): the largest single-sample peak between agreeing
neighbours is 14.4 m/s² (drive1, z: a pothole) and 0.25 rad/s (drive1, x), half and a
quarter of the floors; none is flagged. The simulator's vibration (0.25 m/s² and 0.02
rad/s per sample when moving) gives at most 1.5-1.8 m/s² and 0.12-0.13 rad/s on 10-min
city drives (seeds 1-3).

Only numpy: the reader (:mod:`gnss_ins.io.assemble`) calls :func:`imu_glitch_mask` and
leaves the flagged samples out, counted.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gnss_ins.limits import GLITCH_ACCEL_MPS2, GLITCH_GYRO_RADPS

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

SPREAD_FACTOR = 10.0
"""The jump must exceed this many robust spreads (1.4826 · MAD) of the local differences."""

AGREE_RATIO = 3.0
"""The neighbours agree when they differ by less than 1/3 of the jump from them."""

WINDOW = 40
"""Half-width of the window of differences for the local spread, samples (1 s at 40 Hz)."""


def single_sample_glitches(x: FloatArray, floor: float) -> BoolArray:
    """Samples of a series that jump from both neighbours by more than the threshold.

    Args:
        x: (N,) one axis of one sensor, in time order (any unit; ``floor`` in the same).
        floor: the smallest jump that counts, e.g. 3 g in m/s² (see the module docstring).

    Returns:
        (N,) True at the glitches; the first and last samples are always False.
    """
    n = len(x)
    out = np.zeros(n, dtype=bool)
    if n < 3:
        return out
    d = np.diff(x)
    ad = np.abs(d)
    big = ad > floor
    i = np.flatnonzero(big[:-1] & big[1:]) + 1  # both steps beyond the floor: rare
    up, down = d[i - 1], -d[i]  # x_i − x_{i−1}, x_i − x_{i+1}
    h = np.minimum(np.abs(up), np.abs(down))
    keep = (np.sign(up) == np.sign(down)) & (np.abs(x[i + 1] - x[i - 1]) * AGREE_RATIO < h)
    for k, hk in zip(i[keep].tolist(), h[keep].tolist(), strict=True):
        # the spread of the differences around, leaving out the two that touch sample k
        lo, hi = max(k - 1 - WINDOW, 0), min(k + 1 + WINDOW, len(d))
        around = np.concatenate([ad[lo : k - 1], ad[k + 1 : hi]])
        spread = 1.4826 * float(np.median(around)) if around.size else 0.0
        out[k] = hk > max(floor, SPREAD_FACTOR * spread)
    return out


def imu_glitch_mask(accel_mps2: FloatArray, gyro_radps: FloatArray) -> tuple[BoolArray, BoolArray]:
    """(accelerometer glitches, gyro glitches): samples with a glitch on any axis.

    Args:
        accel_mps2: (N, 3) specific force, any body frame, m/s², in time order.
        gyro_radps: (N, 3) angular rate, the same frame, rad/s.

    Returns:
        Two (N,) masks; a sample may be in both.
    """
    acc = np.zeros(len(accel_mps2), dtype=bool)
    gyr = np.zeros(len(gyro_radps), dtype=bool)
    for k in range(3):
        acc |= single_sample_glitches(accel_mps2[:, k], GLITCH_ACCEL_MPS2)
        gyr |= single_sample_glitches(gyro_radps[:, k], GLITCH_GYRO_RADPS)
    return acc, gyr
