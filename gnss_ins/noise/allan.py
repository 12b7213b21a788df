"""Allan deviation of IMU rate data, and the noise terms it shows.

For a rate signal y (gyro rad/s or accelerometer m/s², one axis) sampled at τ₀ = 1/rate,
the overlapping Allan variance at cluster time τ = m·τ₀ (IEEE Std 952, 1475) is computed by
``allantools.oadev`` (``data_type="freq"``) at about ten τ per decade, from τ₀ up to a third
of the record. The noise processes of an inertial sensor add in variance, each with its own
slope:

    σ²(τ) = 3 Q² / τ²  +  N² / τ  +  (2 ln 2 / π) B²  +  K² τ / 3

- Q: white noise on the *integral* of the rate (quantisation; engine vibration, which
  oscillates and integrates to no velocity, also falls here), slope −1.
- N: white rate noise (angle / velocity random walk), slope −½: the deviation read at
  τ = 1 s on that line. Units: rad/s/√Hz or m/s²/√Hz.
- B: bias instability (flicker), the flat part; reported as the conventional
  ``σ_min / 0.664`` at the curve's minimum.
- K: rate random walk (the bias's random walk), slope +½: the deviation read at τ = 3 s on
  that line. Units: rad/s/√s or m/s²/√s.

The coefficients are fitted by non-negative weighted least squares (``scipy.optimize.nnls``)
on the Allan variance, each τ weighted by the relative standard error √(2 / edf) of its
estimate; edf, the equivalent degrees of freedom (``allantools.edf_greenhall``, overlapping),
depends on the noise type, so the fit is done twice: first assuming white rate noise, then
with the type that dominates the first fit at each τ. The 1-σ confidence bounds of each
deviation are the χ² bounds for that edf (``allantools.confidence_interval``).

A term is *determined* when it carries at least half of the fitted variance at two or more τ
and its coefficient's relative standard error (from the fit's covariance) is below
``MAX_RELATIVE_SE``; otherwise the result says why (the record is too short to reach the τ
where the term would dominate, or the fit puts nothing there).

Several recordings, or the rest intervals of a drive, are *pooled*: each contiguous segment
(split where a gap exceeds 1.5 sample intervals) gets its own Allan variance, and the
variances at a common τ are averaged weighted by their edf (edf add). Sample times inside a
segment are taken as uniform (the lab's stamps jitter by a few ms at 40 Hz: negligible at the
τ that matter).

To GTSAM: ``PreintegrationParams`` takes continuous-time covariances, gyroscopeCovariance =
N_g²·I (rad²/s²/Hz), accelerometerCovariance = N_a²·I, biasOmegaCovariance = K_g²·I and
biasAccCovariance = K_a²·I (per second: a bias increment over Δt has variance K²·Δt). The
smoother config stores N and K themselves (``gyro_noise_density_radps_rthz = N_g``,
``gyro_bias_walk_radps_rts = K_g``, ...), and :mod:`gnss_ins.graph.build` squares them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import allantools
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import nnls

from gnss_ins.errors import InputError

FloatArray = NDArray[np.float64]

TERMS = ("Q", "N", "B", "K")
"""The fitted terms, in the order of :func:`basis`."""

TERM_NAMES = {
    "Q": "quantisation / vibration (slope −1)",
    "N": "white noise (slope −½)",
    "B": "bias instability (flat)",
    "K": "rate random walk (slope +½)",
}
_ALPHA = {"Q": 2, "N": 0, "B": -1, "K": -2}  # PSD exponent of the rate, for the edf
MAX_RELATIVE_SE = 0.15  # a coefficient (variance) known to 15 %: its √ to about 7.5 %
MIN_DOMINANT_TAUS = 2
MIN_SEGMENT_SAMPLES = 100
TAUS_PER_DECADE = 10
B_FACTOR = 0.664  # σ_min = √(2 ln 2 / π)·B


def basis(tau_s: FloatArray) -> FloatArray:
    """Columns of the Allan variance model for the coefficients Q², N², B², K²."""
    t = np.asarray(tau_s, dtype=float)
    return np.column_stack(
        [3.0 / t**2, 1.0 / t, np.full_like(t, 2.0 * math.log(2.0) / math.pi), t / 3.0]
    )


@dataclass(frozen=True)
class AllanCurve:
    """The pooled overlapping Allan deviation of one axis, with 1-σ bounds."""

    tau_s: FloatArray
    adev: FloatArray
    lo: FloatArray  # 1-σ confidence bounds (χ², edf)
    hi: FloatArray
    edf: FloatArray


@dataclass(frozen=True)
class TermFit:
    """One noise term of one axis: its value (or None) and why it is or is not known."""

    name: str
    value: float | None  # Q, N, B, K in the units of the module docstring; None: undetermined
    relative_se: float | None  # standard error of the value, relative
    reason: str  # "" when determined


@dataclass(frozen=True)
class AxisFit:
    """The Allan curve of one axis and its terms."""

    label: str
    unit: str  # of the rate: "rad/s" or "m/s²"
    curve: AllanCurve
    terms: dict[str, TermFit]
    model_adev: FloatArray  # the fitted model at curve.tau_s

    def value(self, term: str) -> float | None:
        return self.terms[term].value


def segments_of(
    stamp_ns: NDArray[np.int64], mask: NDArray[np.bool_] | None = None
) -> list[tuple[int, int]]:
    """[start, end) index runs that are contiguous in time (and inside ``mask``).

    A run breaks where the interval between samples exceeds 1.5 median intervals.
    """
    n = len(stamp_ns)
    if n == 0:
        return []
    keep = np.ones(n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    dt = np.diff(stamp_ns)
    med = float(np.median(dt)) if dt.size else 0.0
    breaks = np.concatenate([[True], dt > 1.5 * med]) if dt.size else np.array([True])
    runs: list[tuple[int, int]] = []
    start = None
    for i in range(n):
        if not keep[i] or breaks[i]:
            if start is not None:
                runs.append((start, i))
            start = i if keep[i] else None
        elif start is None:
            start = i
    if start is not None:
        runs.append((start, n))
    return [(s, e) for s, e in runs if e - s >= MIN_SEGMENT_SAMPLES]


def _tau_grid(rate_hz: float, longest: int) -> NDArray[np.int64]:
    """Cluster sizes m, about ten per decade, from 1 to a third of the longest segment."""
    top = max(longest // 3, 1)
    k = max(math.ceil(math.log10(top) * TAUS_PER_DECADE) + 1, 1)
    return np.unique(np.round(np.logspace(0, math.log10(top), k)).astype(np.int64))


def _edf_one(alpha: int, m: int, n: int) -> float:
    """Greenhall's edf of the overlapping Allan variance; Stein's simple formula where
    Greenhall's is not implemented (white phase noise at τ near the record length)."""
    try:
        return float(allantools.edf_greenhall(alpha=alpha, d=2, m=m, N=n + 1, overlapping=True))
    except NotImplementedError:
        return float(allantools.edf_simple(n + 1, m, alpha))


def _edf(alpha: NDArray[np.int64], m: NDArray[np.int64], n: int) -> FloatArray:
    return np.array([_edf_one(int(a), int(mi), n) for a, mi in zip(alpha, m, strict=True)])


def allan_curve(
    segments: Sequence[FloatArray], rate_hz: float, alpha: NDArray[np.int64] | None = None
) -> tuple[AllanCurve, NDArray[np.int64]]:
    """The pooled Allan deviation of rate segments (one axis each), and the cluster sizes.

    ``alpha``: the rate's PSD exponent at each cluster size, for the edf (default white).
    """
    longest = max(len(s) for s in segments)
    m_all = _tau_grid(rate_hz, longest)
    alpha = np.zeros(m_all.size, dtype=np.int64) if alpha is None else alpha
    num = np.zeros(m_all.size)
    edf = np.zeros(m_all.size)
    for seg in segments:
        ok = m_all <= len(seg) // 3
        if not ok.any():
            continue
        taus = m_all[ok] / rate_hz
        t, dev, _, _ = allantools.oadev(seg, rate=rate_hz, data_type="freq", taus=taus)
        m_got = np.round(np.asarray(t) * rate_hz).astype(np.int64)
        idx = np.searchsorted(m_all, m_got)
        e = _edf(alpha[idx], m_got, len(seg))
        num[idx] += e * np.asarray(dev) ** 2
        edf[idx] += e
    have = edf > 0
    avar = num[have] / edf[have]
    adev = np.sqrt(avar)
    bounds = [allantools.confidence_interval(d, e) for d, e in zip(adev, edf[have], strict=True)]
    lo = np.array([b[0] for b in bounds])
    hi = np.array([b[1] for b in bounds])
    curve = AllanCurve(m_all[have] / rate_hz, adev, lo, hi, edf[have])
    return curve, m_all[have]


def _nnls_fit(curve: AllanCurve) -> tuple[FloatArray, FloatArray]:
    """Coefficients (Q², N², B², K²) and their standard errors (0 for inactive terms)."""
    A = basis(curve.tau_s)
    avar = curve.adev**2
    w = 1.0 / (avar * np.sqrt(2.0 / curve.edf))  # 1 / standard error of each Allan variance
    coef, _ = nnls(A * w[:, None], avar * w)
    se = np.zeros(4)
    active = coef > 0
    if active.any():
        Aw = A[:, active] * w[:, None]
        try:
            cov = np.linalg.inv(Aw.T @ Aw)
            se[active] = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        except np.linalg.LinAlgError:
            se[active] = np.inf
    return coef, se


def fit_axis(segments: Sequence[FloatArray], rate_hz: float, label: str, unit: str) -> AxisFit:
    """Allan curve and noise terms of one axis (see the module docstring)."""
    if not segments:
        raise InputError(f"{label}: no stationary segment of {MIN_SEGMENT_SAMPLES}+ samples")
    curve, _ = allan_curve(segments, rate_hz)
    coef, se = _nnls_fit(curve)
    # refit with the edf of the noise type that dominates each τ
    parts = basis(curve.tau_s) * coef
    dominant = np.argmax(parts, axis=1) if coef.any() else np.ones(curve.tau_s.size, int)
    alpha = np.array([_ALPHA[TERMS[d]] for d in dominant], dtype=np.int64)
    curve, _ = allan_curve(segments, rate_hz, alpha)
    coef, se = _nnls_fit(curve)
    parts = basis(curve.tau_s) * coef
    model = parts.sum(axis=1)
    record_s = max(len(s) for s in segments) / rate_hz
    terms: dict[str, TermFit] = {}
    for k, name in enumerate(TERMS):
        share = parts[:, k] / np.where(model > 0, model, 1.0)
        n_dom = int(np.sum(share >= 0.5))
        rel = se[k] / coef[k] if coef[k] > 0 else None
        if name == "B":
            terms[name] = _bias_instability(curve, record_s)
            continue
        if coef[k] <= 0:
            reason = _why_absent(name, curve, record_s)
            terms[name] = TermFit(name, None, None, reason)
        elif n_dom < MIN_DOMINANT_TAUS:
            terms[name] = TermFit(
                name,
                None,
                None,
                f"it dominates the curve at {n_dom} τ only (needs {MIN_DOMINANT_TAUS}): "
                f"{_why_absent(name, curve, record_s)}",
            )
        elif rel is None or rel > MAX_RELATIVE_SE:
            terms[name] = TermFit(
                name,
                None,
                None,
                f"its fit is uncertain (±{100 * (rel or math.inf):.0f} % in variance, "
                f"limit {100 * MAX_RELATIVE_SE:.0f} %): record longer",
            )
        else:
            terms[name] = TermFit(name, float(np.sqrt(coef[k])), 0.5 * rel, "")
    return AxisFit(label, unit, curve, terms, np.sqrt(np.maximum(model, 0.0)))


def _why_absent(name: str, curve: AllanCurve, record_s: float) -> str:
    top = float(curve.tau_s[-1])
    if name == "K":
        return (
            f"the curve does not turn up (slope +½) up to τ = {top:.3g} s; the longest rest "
            f"segment ({record_s:.0f} s) is too short for the bias walk to show: record at "
            "rest for 1-2 h"
        )
    if name == "Q":
        return "no slope −1 part at short τ (no quantisation or vibration above the white noise)"
    return f"no slope −½ part between τ = {curve.tau_s[0]:.3g} and {top:.3g} s"


def _bias_instability(curve: AllanCurve, record_s: float) -> TermFit:
    """B = σ_min / 0.664, known when the minimum is inside the curve (it rises after it)."""
    i = int(np.argmin(curve.adev))
    after = curve.adev[i + 1 :]
    rises = after.size >= 2 and bool(np.any(curve.lo[i + 1 :] > curve.hi[i]))
    if not rises:
        return TermFit(
            "B",
            None,
            None,
            f"the curve still falls at its longest τ ({curve.tau_s[-1]:.3g} s; longest rest "
            f"segment {record_s:.0f} s): no flat minimum yet; record longer",
        )
    value = float(curve.adev[i] / B_FACTOR)
    rel = float((curve.hi[i] - curve.lo[i]) / (2.0 * curve.adev[i]))
    return TermFit("B", value, rel, "")


def fit_sensor(
    segments: Sequence[FloatArray],
    rate_hz: float,
    sensor: str,
    unit: str,
    progress: Callable[[str], None] | None = None,
) -> list[AxisFit]:
    """:func:`fit_axis` for each of the three axes of (N, 3) segments; ``progress`` gets a
    line per axis (hours of samples take seconds each)."""
    out = []
    for k, axis in enumerate("xyz"):
        if progress is not None:
            progress(f"Allan deviation and fit: {sensor} {axis}")
        out.append(fit_axis([s[:, k] for s in segments], rate_hz, f"{sensor} {axis}", unit))
    return out


def combined(axes: Sequence[AxisFit], term: str) -> float | None:
    """One value for the sensor: the RMS over the axes where the term is determined."""
    vals = [v for a in axes if (v := a.value(term)) is not None]
    if not vals:
        return None
    return float(np.sqrt(np.mean(np.square(vals))))
