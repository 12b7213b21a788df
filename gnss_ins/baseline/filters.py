"""Zero-phase filters of the baseline, and their frequency responses (for the figures).

All filters are Butterworth low-passes run forwards and backwards (``scipy.signal.filtfilt``
with Gustafsson's initial conditions, so the ends need no padding guess): the phase is zero
and the magnitude is the square of the one-way filter's. The high-pass of the complementary
filter is defined as one minus the zero-phase low-pass; for first-order Butterworth filters
(bilinear transform) that equals the zero-phase first-order high-pass exactly, because
``|H_lp|² + |H_hp|² = 1`` at every frequency (see Oppenheim & Schafer, *Discrete-Time Signal
Processing*, on the bilinear transform). Sampling is taken as uniform at the median rate.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def sample_rate_hz(t_s: FloatArray) -> float:
    """The median sample rate of float-second times."""
    return float(1.0 / np.median(np.diff(t_s)))


def lowpass(x: FloatArray, fs_hz: float, cutoff_hz: float, order: int = 1) -> FloatArray:
    """Zero-phase Butterworth low-pass of ``x`` (along axis 0) at ``cutoff_hz`` (−6 dB)."""
    from scipy import signal  # here: scipy.signal costs 0.6 s to import (the smoother's
    # report reads this package without filtering anything)

    xa = np.asarray(x, dtype=np.float64)
    if cutoff_hz >= fs_hz / 2.0:
        return xa.copy()
    b, a = signal.butter(order, cutoff_hz, btype="low", fs=fs_hz)
    if xa.shape[0] <= 3 * max(len(a), len(b)):
        return np.broadcast_to(xa.mean(axis=0), xa.shape).copy()
    out: FloatArray = signal.filtfilt(b, a, xa, axis=0, method="gust")
    return out


def highpass(x: FloatArray, fs_hz: float, cutoff_hz: float) -> FloatArray:
    """Zero-phase first-order high-pass: ``x − lowpass(x)`` (exactly complementary)."""
    out: FloatArray = np.asarray(x, dtype=np.float64) - lowpass(x, fs_hz, cutoff_hz)
    return out


def lowpass_gain(f_hz: FloatArray, fs_hz: float, cutoff_hz: float, order: int = 1) -> FloatArray:
    """Magnitude response of :func:`lowpass` (forwards and backwards) at ``f_hz``."""
    from scipy import signal

    b, a = signal.butter(order, cutoff_hz, btype="low", fs=fs_hz)
    _, h = signal.freqz(b, a, worN=np.asarray(f_hz, dtype=np.float64), fs=fs_hz)
    out: FloatArray = np.abs(h) ** 2
    return out
