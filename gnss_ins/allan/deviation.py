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

A car at rest with its engine on adds a correlated part the four lines cannot draw: the
body rocking on its springs and the engine's vibration make a hump in the curve between
about 0.1 and 2 s (drive1's stops). It is the Allan variance of a first-order Gauss-Markov
rate G (stationary σ_G, correlation time T_G):

    σ²_G(τ) = σ_G² [ (2 T/τ) (1 − (T/τ)(1 − e^{−τ/T})) − (T/τ)² (1 − e^{−τ/T})² ]

(rising like σ_G² τ / 3T for τ ≪ T, falling like the white noise 2 σ_G² T / τ for τ ≫ T),
tried only when the four lines miss the curve (by :data:`POOR_FIT_RATIO`, outside its
bounds), fitted with T from a grid over the curve's τ (up to a tenth of the longest: a
longer T would only mimic the bias walk) and kept when it lowers the fit's cost by
:data:`MIN_G_GAIN`; a second such term (G2) the same way (drive1's stops show two humps).

The coefficients are fitted by non-negative weighted least squares (``scipy.optimize.nnls``)
on the Allan variance, each τ weighted by the relative standard error √(2 / edf) of its
estimate, but never tighter than :data:`MODEL_FLOOR` (the model is a sum of idealised lines:
without a floor the thousands of degrees of freedom at the shortest τ would pin the fit
there and let it miss the rest of the curve); edf, the equivalent degrees of freedom
(``allantools.edf_greenhall``, overlapping), depends on the noise type, so the fit is done
twice: first assuming white rate noise, then with the type that dominates the first fit at
each τ. The 1-σ confidence bounds of each deviation are the χ² bounds for that edf
(``allantools.confidence_interval``). A fit that misses its curve by more than
:data:`POOR_FIT_RATIO` at some τ, outside the curve's 1-σ bounds, carries a warning.

A term is *shown* when it carries at least half of the fitted variance at two or more τ;
then its value is reported with its 1-σ confidence interval (from the fit's covariance),
and it is *determined* when that interval is within ``MAX_RELATIVE_SE`` in variance (only
determined values go into the config unasked; the others are written beside them,
commented, for the user to decide). A term that is not shown is "not determined", with why
(the record is too short to reach the τ where the term would dominate, or the fit puts
nothing there).

Several recordings, or the rest intervals of a drive, are *pooled*: each contiguous segment
(split where a gap exceeds 1.5 sample intervals) gets its own Allan variance, and the
variances at a common τ are averaged weighted by their edf (edf add). One set of segments
makes the whole curve: the longest ones that together hold :data:`MIN_POOLED_FRACTION` of
the rest time, up to a third of the shortest of them; were each τ to pool whatever segments
reach it, the curve would jump where the short ones (on a drive: the stops just after
braking, with the car still rocking) drop out. Sample times inside a segment are taken as
uniform (the lab's stamps jitter by a few ms at 40 Hz: negligible at the τ that matter).

To GTSAM: ``PreintegrationParams`` takes continuous-time covariances, gyroscopeCovariance =
N_g²·I (rad²/s²/Hz), accelerometerCovariance = N_a²·I, biasOmegaCovariance = K_g²·I and
biasAccCovariance = K_a²·I (per second: a bias increment over Δt has variance K²·Δt). The
smoother config stores N and K themselves (``gyro_noise_density_radps_rthz = N_g``,
``gyro_bias_walk_radps_rts = K_g``, ...), and :mod:`gnss_ins.factors.problem` squares them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.errors import InputError

FloatArray = NDArray[np.float64]

TERMS = ("Q", "N", "B", "K", "G1", "G2")
"""The fitted terms, in the order of :func:`basis` (G1, G2: Gauss-Markov humps, last)."""
GM_TERMS = ("G1", "G2")

TERM_NAMES = {
    "Q": "quantisation / vibration (slope −1)",
    "N": "white noise (slope −½)",
    "B": "bias instability (flat)",
    "K": "rate random walk (slope +½)",
    "G1": "Gauss-Markov (a hump: rocking, engine vibration)",
    "G2": "a second Gauss-Markov hump",
}
_ALPHA = {
    "Q": 2,
    "N": 0,
    "B": -1,
    "K": -2,
    "G1": 0,
    "G2": 0,
}  # PSD exponent of the rate, for the edf
MAX_RELATIVE_SE = 0.15  # a coefficient (variance) known to 15 %: its √ to about 7.5 %
MIN_DOMINANT_TAUS = 2
MIN_SEGMENT_SAMPLES = 100
TAUS_PER_DECADE = 10
B_FACTOR = 0.664  # σ_min = √(2 ln 2 / π)·B
MODEL_FLOOR = 0.03  # the fit weights no τ tighter than 3 % in variance
MIN_G_GAIN = 0.3  # the Gauss-Markov term is kept when it lowers the cost by 30 %
GM_MAX_FRACTION = 10.0  # its correlation time at most the curve's longest τ / 10
POOR_FIT_RATIO = 1.5  # a fitted deviation this far (×, ÷) from its curve: a warning
MIN_POOLED_FRACTION = 0.5  # the curve's τ reach: segments holding half the rest time


def gm_avar(tau_s: FloatArray, time_s: float) -> FloatArray:
    """The Allan variance of a unit-variance first-order Gauss-Markov rate (module docstring)."""
    r = time_s / np.asarray(tau_s, dtype=float)
    e = -np.expm1(-1.0 / r)  # 1 − e^{−τ/T}
    out: FloatArray = 2.0 * r * (1.0 - r * e) - (r * e) ** 2
    return out


def basis(tau_s: FloatArray, gm_times_s: Sequence[float] = ()) -> FloatArray:
    """Columns of the Allan variance model for the coefficients Q², N², B², K² and σ_G² of
    each Gauss-Markov term (zeros for the absent ones: always len(TERMS) columns)."""
    t = np.asarray(tau_s, dtype=float)
    cols = [3.0 / t**2, 1.0 / t, np.full_like(t, 2.0 * math.log(2.0) / math.pi), t / 3.0]
    times = list(gm_times_s)[: len(GM_TERMS)]
    cols += [gm_avar(t, T) for T in times]
    cols += [np.zeros_like(t)] * (len(GM_TERMS) - len(times))
    return np.column_stack(cols)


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
    """One noise term of one axis: its value and 1-σ interval where the curve shows it, and
    why it is not determined otherwise (or why its interval is too wide to use unasked)."""

    name: str
    value: float | None  # Q, N, B, K, σ_G in the units of the module docstring; None: not shown
    relative_se: float | None  # standard error of the value, relative
    reason: str  # "" when determined
    interval: tuple[float, float] | None = None  # 1-σ interval of the value
    time_s: float | None = None  # the Gauss-Markov term's correlation time

    @property
    def determined(self) -> bool:
        """Known well enough to go into the config unasked."""
        return self.value is not None and not self.reason


@dataclass(frozen=True)
class AxisFit:
    """The Allan curve of one axis and its terms."""

    label: str
    unit: str  # of the rate: "rad/s" or "m/s²"
    curve: AllanCurve
    terms: dict[str, TermFit]
    model_adev: FloatArray  # the fitted model at curve.tau_s
    warnings: tuple[str, ...] = ()

    def value(self, term: str) -> float | None:
        """The term's value when it is determined (None otherwise)."""
        t = self.terms[term]
        return t.value if t.determined else None

    def shown(self, term: str) -> float | None:
        """The term's value whenever the curve shows it (determined or not)."""
        return self.terms[term].value

    def line_adev(self, term: str, tau_s: FloatArray) -> FloatArray:
        """The Allan deviation of the term alone along ``tau_s`` (zeros where not shown)."""
        t = self.terms[term]
        tau = np.asarray(tau_s, dtype=float)
        if t.value is None:
            return np.zeros_like(tau)
        if term in GM_TERMS:
            gm: FloatArray = t.value * np.sqrt(gm_avar(tau, t.time_s or 1.0))
            return gm
        out: FloatArray = t.value * np.sqrt(basis(tau)[:, TERMS.index(term)])
        return out


SEGMENT_BREAK = 1.5  # a run of samples breaks where an interval exceeds this many medians


def segments_of(
    stamp_ns: NDArray[np.int64], mask: NDArray[np.bool_] | None = None
) -> list[tuple[int, int]]:
    """[start, end) index runs that are contiguous in time (and inside ``mask``).

    A run breaks where the interval between samples exceeds :data:`SEGMENT_BREAK` medians.
    """
    n = len(stamp_ns)
    if n == 0:
        return []
    keep = np.ones(n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    dt = np.diff(stamp_ns)
    med = float(np.median(dt)) if dt.size else 0.0
    breaks = np.concatenate([[True], dt > SEGMENT_BREAK * med]) if dt.size else np.array([True])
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
    import allantools  # here: it imports scipy.stats and scipy.signal (~1 s)

    try:
        return float(allantools.edf_greenhall(alpha=alpha, d=2, m=m, N=n + 1, overlapping=True))
    except NotImplementedError:
        return float(allantools.edf_simple(n + 1, m, alpha))


def _edf(alpha: NDArray[np.int64], m: NDArray[np.int64], n: int) -> FloatArray:
    return np.array([_edf_one(int(a), int(mi), n) for a, mi in zip(alpha, m, strict=True)])


def pooled_segments(segments: Sequence[FloatArray]) -> list[FloatArray]:
    """The segments one curve is pooled from, the same at every τ (module docstring): the
    longest ones that together hold :data:`MIN_POOLED_FRACTION` of the rest time."""
    order = sorted(segments, key=len, reverse=True)
    total = sum(len(s) for s in order)
    out: list[FloatArray] = []
    for seg in order:
        out.append(seg)
        if sum(len(s) for s in out) >= MIN_POOLED_FRACTION * total:
            break
    return out


def allan_curve(
    segments: Sequence[FloatArray], rate_hz: float, alpha: NDArray[np.int64] | None = None
) -> tuple[AllanCurve, NDArray[np.int64]]:
    """The pooled Allan deviation of rate segments (one axis each), and the cluster sizes.

    ``alpha``: the rate's PSD exponent at each cluster size, for the edf (default white).
    """
    import allantools  # here: it imports scipy.stats and scipy.signal (~1 s)

    used = pooled_segments(segments)
    m_all = _tau_grid(rate_hz, min(len(s) for s in used))
    alpha = np.zeros(m_all.size, dtype=np.int64) if alpha is None else alpha
    num = np.zeros(m_all.size)
    edf = np.zeros(m_all.size)
    for seg in pooled_segments(segments):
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


def _nnls_fit(
    curve: AllanCurve, gm_times_s: Sequence[float] = ()
) -> tuple[FloatArray, FloatArray, float]:
    """Coefficients (Q², N², B², K², σ_G²...), their standard errors (0 for inactive terms)
    and the fit's weighted cost (module docstring: weights floored at :data:`MODEL_FLOOR`)."""
    used = 4 + len(gm_times_s)
    A = basis(curve.tau_s, gm_times_s)[:, :used]
    avar = curve.adev**2
    rel = np.maximum(np.sqrt(2.0 / curve.edf), MODEL_FLOOR)
    w = 1.0 / (avar * rel)
    from scipy.optimize import nnls  # here: scipy.optimize costs ~0.4 s to import

    coef_a, cost = nnls(A * w[:, None], avar * w)
    coef = np.zeros(len(TERMS))
    coef[:used] = coef_a
    se = np.zeros(len(TERMS))
    active = np.flatnonzero(coef_a > 0)
    if active.size:
        Aw = A[:, active] * w[:, None]
        try:
            cov = np.linalg.inv(Aw.T @ Aw)
            se[active] = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        except np.linalg.LinAlgError:
            se[active] = np.inf
    return coef, se, float(cost) ** 2


def _best_fit(curve: AllanCurve) -> tuple[FloatArray, FloatArray, list[float]]:
    """The four lines' fit, and when it misses the curve (:func:`_fit_warnings`) the fit with
    up to two Gauss-Markov terms, each T from a grid across the curve's τ, added one at a
    time while it lowers the cost by :data:`MIN_G_GAIN` (module docstring)."""
    coef, se, cost = _nnls_fit(curve)
    times: list[float] = []
    model = np.sqrt(np.maximum(basis(curve.tau_s) @ coef, 0.0))
    if not _fit_warnings("", curve, model):  # the four lines hold the curve: no hump
        return coef, se, times
    # A hump's T lies well inside the curve (its falling side seen): a longer one would
    # only stand in for the bias walk, which the record cannot tell it from.
    grid = np.geomspace(float(curve.tau_s[0]), float(curve.tau_s[-1]) / GM_MAX_FRACTION, 40)
    for k in range(len(GM_TERMS)):
        trials = [(_nnls_fit(curve, [*times, float(T)]), float(T)) for T in grid]
        ok = [(fit, T) for fit, T in trials if fit[0][4 + k] > 0]
        if not ok:
            break
        (c, e, new_cost), T = min(ok, key=lambda ft: ft[0][2])
        if new_cost > (1.0 - MIN_G_GAIN) * cost:
            break
        coef, se, cost = c, e, new_cost
        times.append(T)
    return coef, se, times


def _fit_warnings(label: str, curve: AllanCurve, model: FloatArray) -> tuple[str, ...]:
    """A warning where the model leaves the curve's 1-σ bounds by more than
    :data:`POOR_FIT_RATIO` (the long τ's few degrees of freedom scatter widely)."""
    outside = (model < curve.lo) | (model > curve.hi)
    if not outside.any():
        return ()
    ratio = np.where(outside, model / curve.adev, 1.0)
    worst = int(np.argmax(np.abs(np.log(ratio))))
    factor = float(max(ratio[worst], 1.0 / ratio[worst]))
    if factor <= POOR_FIT_RATIO:
        return ()
    side = "above" if ratio[worst] > 1 else "below"
    return (
        f"{label}: the fitted model is {factor:.1f}× {side} the Allan deviation at τ = "
        f"{curve.tau_s[worst]:.3g} s (more than {POOR_FIT_RATIO:g}×): the noise has a shape "
        "the model does not hold (read the values with care; look at the figure)",
    )


def fit_axis(segments: Sequence[FloatArray], rate_hz: float, label: str, unit: str) -> AxisFit:
    """Allan curve and noise terms of one axis (see the module docstring)."""
    if not segments:
        raise InputError(f"{label}: no stationary segment of {MIN_SEGMENT_SAMPLES}+ samples")
    curve, _ = allan_curve(segments, rate_hz)
    coef, se, gm_t = _best_fit(curve)
    # refit with the edf of the noise type that dominates each τ
    parts = basis(curve.tau_s, gm_t) * coef
    dominant = np.argmax(parts, axis=1) if coef.any() else np.ones(curve.tau_s.size, int)
    alpha = np.array([_ALPHA[TERMS[d]] for d in dominant], dtype=np.int64)
    curve, _ = allan_curve(segments, rate_hz, alpha)
    coef, se, gm_t = _best_fit(curve)
    parts = basis(curve.tau_s, gm_t) * coef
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
        else:
            r = math.inf if rel is None else rel
            value = float(np.sqrt(coef[k]))
            interval = (
                float(np.sqrt(max(coef[k] - se[k], 0.0))),
                float(np.sqrt(coef[k] + se[k])),
            )
            why = (
                ""
                if r <= MAX_RELATIVE_SE
                else f"shown, but uncertain (±{100 * r:.0f} % in variance, limit "
                f"{100 * MAX_RELATIVE_SE:.0f} %): a longer record narrows it"
            )
            terms[name] = TermFit(
                name,
                value,
                0.5 * r,
                why,
                interval,
                gm_t[GM_TERMS.index(name)] if name in GM_TERMS else None,
            )
    model_adev = np.sqrt(np.maximum(model, 0.0))
    return AxisFit(label, unit, curve, terms, model_adev, _fit_warnings(label, curve, model_adev))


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
    if name in GM_TERMS:
        return "no hump in the curve (no correlated part between the white noise and the walk)"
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
    interval = (float(curve.lo[i] / B_FACTOR), float(curve.hi[i] / B_FACTOR))
    return TermFit("B", value, rel, "", interval)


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


def combined_shown(axes: Sequence[AxisFit], term: str) -> tuple[float, float, float] | None:
    """The sensor's value and 1-σ interval over the axes whose curve shows the term (RMS of
    the values and of each bound), determined or not; None where no axis shows it."""
    got = [t for a in axes if (t := a.terms[term]).value is not None and t.interval]
    if not got:
        return None

    def rms(v: list[float]) -> float:
        return float(np.sqrt(np.mean(np.square(v))))

    return (
        rms([t.value for t in got if t.value is not None]),
        rms([t.interval[0] for t in got if t.interval]),
        rms([t.interval[1] for t in got if t.interval]),
    )
