r"""The one withheld-fix metric: every number the project prints about GPS outages.

The error at a withheld fix k is the horizontal distance between the fix and the estimate's
antenna position at the fix's time of validity:

    e_k(τ) = ‖ z_k − a(t_k − τ) ‖_EN

where z_k is the fix (ENU), t_k its stamp, a(t) the estimate's antenna track (the
smoother's predicted antenna; an estimator without a lever arm gives its own position) and
τ a time offset. Receivers deliver fixes late (the lab's pucks by ~0.6 s), and estimators
differ in whether they model it: one that reports true time and one that reports receive
time must score alike. So each run is aligned to the fixes it *saw*: τ (and nothing else)
is fitted on the fixes outside the outage, at least ``margin_s`` (10 s) from any withheld
fix, by minimising their median error; the withheld fixes are then scored at that τ, and τ
is reported beside the error (with a Gauss-Markov estimate, below, the fixes are aligned to
the model's prediction, track + ĝ: the track alone is off by the receiver's correlated
error, which the median would try to explain with a time offset). Without the alignment a
perfect estimate of a car at ``speed`` would show ``0.6 s × speed`` (≈ 5 m on drive1) at
every withheld fix.

The track is interpolated at ``t_k − τ`` as a cubic Hermite curve through its samples'
positions and velocities (states are 1 s apart: a straight line between them would sag up
to ~0.5 m in a city turn), linearly when no velocities are given. Fixes outside the track's
time span are not scored (NaN). τ is searched on a 20 ms grid over ±``max_offset_s``, then
refined to 1 ms around the best grid point (the median is not smooth: no gradient method).

The model's prediction of a withheld fix, and its score
    e_k measures the antenna, but a fix is antenna + the receiver's correlated error g(t)
    (first-order Gauss-Markov, per horizontal axis: stationary σ_g, time constant τ_g) +
    white noise (σ_w). An estimate that bends its track to follow g at the fixes it saw
    scores well in e_k while being worse against the truth (measured on simulated drives:
    the simulator-matched config, which separates g from the motion, scored worst). The
    smoother estimates g at every fix it saw, so it *predicts* a withheld fix:

        ẑ_k = a(t_k − τ) + ĝ(t_k)

    with ĝ the conditional mean of the Gauss-Markov process at t_k given its estimates at
    the seen fixes just before (t_a) and after (t_b) — a bridge; the process is Markov, so
    the nearest two carry all the information — with ρ_a = exp(−(t_k − t_a)/τ_g),
    ρ_b = exp(−(t_b − t_k)/τ_g), ρ_ab = ρ_a ρ_b:

        ĝ(t_k) = [(ρ_a − ρ_b ρ_ab) g_a + (ρ_b − ρ_a ρ_ab) g_b] / (1 − ρ_ab²)
        v_g    = σ_g² (1 − ρ_a²)(1 − ρ_b²) / (1 − ρ_ab²)

    (one-sided at the ends of the drive: ĝ = ρ g_a, v_g = σ_g² (1 − ρ²)), and a predictive
    variance per horizontal axis i

        s_ki² = Var(a_i(t_k) + ĝ_i(t_k))  (the smoother's joint marginal of the position
                                           and the two g estimates the bridge uses)
                + σ_w²                     (the fix's white noise)
                + v_g                      (what the bridge does not know)

    Receivers also give rare gross errors (multipath: the simulator's are 15-40 m in 1 % of
    the fixes; the smoother drops them with its ``reject_sigma``), and one of them would
    outweigh a hundred good fixes in a Gaussian likelihood. So the predictive density is
    the Gaussian contaminated by a broad one, share ε = :data:`GROSS_SHARE`, σ =
    :data:`GROSS_SIGMA_M` per axis, both fixed (the same for every model scored):

        p(z_k) = (1 − ε) N(r_k; 0, diag s_k²) + ε N(r_k; 0, GROSS_SIGMA_M² I),
        r_k = z_k − ẑ_k

    The score of a run is the mean negative log-likelihood of its withheld fixes,
    NLL = mean_k −ln p(z_k), a proper scoring rule: it is smallest for the model whose
    predictions *and* stated σ match the fixes, so a track that follows g (large r once ĝ
    is added back, or a g that the bridge cannot predict) and a σ too small or too large
    both cost, and the σ_g/τ_g of the model become identifiable; a gross error costs every
    model about the same. A fix is *gross* when the broad part carries most of its density;
    over the others, RMS(|r_k| / √(s_kE² + s_kN²)) is the prediction's consistency (1: the
    σ describe the errors). The marginal of the position alone would overstate s (measured
    on simulated drives with the simulator-matched config: RMS 0.7 instead of 1): the
    absolute position is uncertain by the part of g the fixes cannot tell from the
    motion, and that part cancels in a + ĝ.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins.geo import LocalFrame
from gnss_ins.series import Trajectory

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

MARGIN_S = 10.0  # fixes this close to a withheld one do not take part in the alignment
MAX_OFFSET_S = 2.0  # the alignment's search range, ± seconds
MIN_ALIGN_FIXES = 5  # fewer alignment fixes than this: no fit, τ = 0
GRID_STEP_S = 0.02
FINE_STEP_S = 0.001
GROSS_SHARE = 0.01  # the prediction's share of gross errors (module docstring)
GROSS_SIGMA_M = 30.0  # their σ per horizontal axis, m


@dataclass(frozen=True)
class GaussMarkov:
    """An estimate's correlated GNSS error at the fixes it saw (module docstring).

    Attributes:
        stamp_ns: (S,) strictly increasing stamps of the seen fixes that carry an estimate.
        error_en_m: (S, 2) the estimated error, east/north, m.
        sigma_h_m: the process's stationary σ per horizontal axis, m.
        tau_s: its time constant, s.
    """

    stamp_ns: NDArray[np.int64]
    error_en_m: FloatArray
    sigma_h_m: float
    tau_s: float


@dataclass(frozen=True)
class Predictive:
    """What the model states about the fixes besides its track: its correlated error, the
    track's σ and the fixes' white noise (module docstring)."""

    # (N, 2) σ of the track's east/north at its samples; where a withheld fix is predicted,
    # better the σ of the track plus the bridged ĝ (the joint marginal: the track and the
    # g estimates are correlated, their sum at a seen fix is known far better than either)
    track_sigma_en_m: FloatArray
    white_sigma_h_m: float  # the fixes' white noise per horizontal axis
    gm: GaussMarkov | None = None  # None: no correlated error modelled


@dataclass(frozen=True)
class BridgeWeights:
    """The Gauss-Markov bridge at query times (module docstring): the indices of the seen
    values before and after each query (a: j − 1, b: j, clipped), their weights in the
    conditional mean (0 where that side is missing) and the conditional variance's factor
    of σ²."""

    ia: NDArray[np.intp]
    ib: NDArray[np.intp]
    w_a: FloatArray
    w_b: FloatArray
    var_factor: FloatArray


def bridge_weights(seen_t_s: FloatArray, tau_s: float, q_t_s: FloatArray) -> BridgeWeights:
    """The bridge of a first-order Gauss-Markov process (time constant ``tau_s``) known at
    the sorted times ``seen_t_s`` (at least one), at times ``q_t_s``."""
    q = np.asarray(q_t_s, dtype=float)
    j = np.searchsorted(seen_t_s, q)
    has_a, has_b = j > 0, j < len(seen_t_s)
    ia, ib = np.clip(j - 1, 0, None), np.clip(j, None, len(seen_t_s) - 1)
    rho_a = np.where(has_a, np.exp(-np.abs(q - seen_t_s[ia]) / tau_s), 0.0)
    rho_b = np.where(has_b, np.exp(-np.abs(seen_t_s[ib] - q) / tau_s), 0.0)
    rho_ab = rho_a * rho_b
    den = np.maximum(1.0 - rho_ab**2, 1e-12)
    return BridgeWeights(
        ia,
        ib,
        (rho_a - rho_b * rho_ab) / den,
        (rho_b - rho_a * rho_ab) / den,
        (1.0 - rho_a**2) * (1.0 - rho_b**2) / den,
    )


def gm_bridge(
    seen_t_s: FloatArray,
    seen_e: FloatArray,
    sigma: float,
    tau_s: float,
    q_t_s: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """The conditional mean (Q, D) and variance (Q,) of a first-order Gauss-Markov process
    (stationary σ ``sigma``, time constant ``tau_s``) at times ``q_t_s`` given its values
    ``seen_e`` (S, D) at the sorted times ``seen_t_s`` (the nearest one on each side; one
    side at the ends; none: mean 0, variance σ²). Module docstring."""
    q = np.asarray(q_t_s, dtype=float)
    if len(seen_t_s) == 0:
        return np.zeros((len(q), seen_e.shape[1])), np.full(len(q), sigma**2)
    bw = bridge_weights(seen_t_s, tau_s, q)
    mean = bw.w_a[:, None] * seen_e[bw.ia] + bw.w_b[:, None] * seen_e[bw.ib]
    return mean, sigma**2 * bw.var_factor


@dataclass(frozen=True)
class WithheldScore:
    """The estimate's error at the withheld fixes after the time alignment.

    Attributes:
        errors_m: (K,) horizontal error at each withheld fix (NaN outside the track's span).
        offset_s: the fitted τ: fix stamps moved back by τ meet the track.
        align_median_m: the median error of the alignment fixes at τ.
        n_align: how many fixes the alignment used (0: too few, τ = 0 unfitted).
        residual_en_m: (K, 2) fix − the model's prediction ẑ_k (the track plus the
            bridged correlated error); None without a :class:`Predictive`.
        sigma_en_m: (K, 2) the prediction's σ per axis; None without a :class:`Predictive`.
    """

    errors_m: FloatArray
    offset_s: float
    align_median_m: float
    n_align: int
    residual_en_m: FloatArray | None = None
    sigma_en_m: FloatArray | None = None

    @property
    def n(self) -> int:
        return int(np.count_nonzero(np.isfinite(self.errors_m)))

    def _scored(self) -> tuple[FloatArray, FloatArray] | None:
        if self.residual_en_m is None or self.sigma_en_m is None:
            return None
        ok = np.all(np.isfinite(self.residual_en_m), axis=1) & np.all(
            np.isfinite(self.sigma_en_m) & (self.sigma_en_m > 0), axis=1
        )
        if not ok.any():
            return None
        return self.residual_en_m[ok], self.sigma_en_m[ok]

    def _log_densities(self) -> tuple[FloatArray, FloatArray] | None:
        """ln of the Gaussian part's and the gross part's density at each scored fix, both
        with their shares (module docstring)."""
        sc = self._scored()
        if sc is None:
            return None
        r, sig = sc
        log_g = np.log1p(-GROSS_SHARE) - np.sum(
            0.5 * np.log(2 * np.pi) + np.log(sig) + 0.5 * (r / sig) ** 2, axis=1
        )
        log_o = np.log(GROSS_SHARE) - np.sum(
            0.5 * np.log(2 * np.pi) + np.log(GROSS_SIGMA_M) + 0.5 * (r / GROSS_SIGMA_M) ** 2,
            axis=1,
        )
        return log_g, log_o

    @property
    def prediction_median_m(self) -> float:
        """The median horizontal error of the model's prediction ẑ_k (NaN: none)."""
        sc = self._scored()
        return float("nan") if sc is None else float(np.median(np.hypot(*sc[0].T)))

    @property
    def nll(self) -> float:
        """The mean negative log-likelihood of the withheld fixes under the model's
        prediction, nats per fix (module docstring; NaN: no prediction)."""
        ld = self._log_densities()
        return float("nan") if ld is None else float(-np.mean(np.logaddexp(*ld)))

    @property
    def n_gross(self) -> int:
        """Withheld fixes the prediction calls gross errors (module docstring)."""
        ld = self._log_densities()
        return 0 if ld is None else int(np.count_nonzero(ld[1] > ld[0]))

    @property
    def sigma_ratio_rms(self) -> float:
        """RMS(|r_k| / √(s_kE² + s_kN²)) over the fixes that are not gross: 1 when the
        stated σ describe the errors (NaN: no prediction)."""
        sc, ld = self._scored(), self._log_densities()
        if sc is None or ld is None:
            return float("nan")
        r, sig = sc
        keep = ld[1] <= ld[0]
        if not keep.any():
            return float("nan")
        z2 = np.sum(r[keep] ** 2, axis=1) / np.sum(sig[keep] ** 2, axis=1)
        return float(np.sqrt(np.mean(z2)))

    @classmethod
    def pooled(cls, scores: Sequence[WithheldScore]) -> WithheldScore:
        """Several runs' withheld fixes as one score (offsets and alignment medians averaged,
        alignment fixes summed); a prediction only if every run has one."""
        if not scores:
            raise ValueError("pooled: no scores")
        with_pred = all(s.residual_en_m is not None and s.sigma_en_m is not None for s in scores)
        return cls(
            np.concatenate([s.errors_m for s in scores]),
            float(np.mean([s.offset_s for s in scores])),
            float(np.mean([s.align_median_m for s in scores])),
            sum(s.n_align for s in scores),
            np.concatenate([s.residual_en_m for s in scores]) if with_pred else None,
            np.concatenate([s.sigma_en_m for s in scores]) if with_pred else None,
        )

    def stat(self, name: str) -> float:
        """``median``, ``p95`` or ``max`` of the finite errors (NaN when there are none)."""
        e = self.errors_m[np.isfinite(self.errors_m)]
        if e.size == 0:
            return float("nan")
        if name == "median":
            return float(np.median(e))
        if name == "p95":
            return float(np.percentile(e, 95.0))
        if name == "max":
            return float(np.max(e))
        raise ValueError(f"unknown statistic {name!r}: median, p95 or max")

    def to_dict(self) -> dict[str, Any]:
        """The summary's entry (JSON: None where undefined)."""

        def num(v: float) -> float | None:
            return v if np.isfinite(v) else None

        out: dict[str, Any] = {
            "median": num(self.stat("median")),
            "p95": num(self.stat("p95")),
            "max": num(self.stat("max")),
            "n": self.n,
            "time_offset_s": self.offset_s,
            "alignment_median_m": num(self.align_median_m),
            "alignment_fixes": self.n_align,
        }
        if self.residual_en_m is not None:  # the model's prediction was scored too
            out |= {
                "prediction_median": num(self.prediction_median_m),
                "nll": num(self.nll),
                "gross": self.n_gross,
                "error_over_sigma_rms": num(self.sigma_ratio_rms),
            }
        return out


def track_at(
    track_t_s: FloatArray,
    track_en_m: FloatArray,
    track_vel_mps: FloatArray | None,
    q_s: FloatArray,
) -> FloatArray:
    """The track's east/north at times ``q_s`` (cubic Hermite with velocities, else
    linear); NaN outside the track's span."""
    n = len(track_t_s)
    out = np.full((len(q_s), 2), np.nan)
    ok = (q_s >= track_t_s[0]) & (q_s <= track_t_s[-1])
    if n < 2 or not ok.any():
        return out
    q = q_s[ok]
    i = np.clip(np.searchsorted(track_t_s, q, side="right") - 1, 0, n - 2)
    h = track_t_s[i + 1] - track_t_s[i]
    s = ((q - track_t_s[i]) / h)[:, None]
    p0, p1 = track_en_m[i, :2], track_en_m[i + 1, :2]
    if track_vel_mps is None:
        out[ok] = p0 + s * (p1 - p0)
        return out
    m0, m1 = track_vel_mps[i, :2] * h[:, None], track_vel_mps[i + 1, :2] * h[:, None]
    s2, s3 = s * s, s * s * s
    out[ok] = (
        (2 * s3 - 3 * s2 + 1) * p0
        + (s3 - 2 * s2 + s) * m0
        + (-2 * s3 + 3 * s2) * p1
        + (s3 - s2) * m1
    )
    return out


def score_withheld(
    track_stamp_ns: NDArray[np.int64],
    track_enu_m: FloatArray,
    fix_stamp_ns: NDArray[np.int64],
    fix_enu_m: FloatArray,
    withheld: BoolArray,
    *,
    track_vel_enu_mps: FloatArray | None = None,
    predictive: Predictive | None = None,
    margin_s: float = MARGIN_S,
    max_offset_s: float = MAX_OFFSET_S,
) -> WithheldScore:
    """Score an estimate at the withheld fixes, aligned in time on the fixes it saw; with
    ``predictive``, also the model's prediction of each fix and its σ (module docstring).

    Args:
        track_stamp_ns: (N,) strictly increasing stamps of the estimate's antenna track.
        track_enu_m: (N, 2+) its antenna east/north(/up) in the fixes' frame, m.
        fix_stamp_ns: (M,) the fixes' stamps (as the estimate was given them).
        fix_enu_m: (M, 2+) the fixes in the same frame, m (NaN rows ignored).
        withheld: (M,) the fixes the estimate did not see (the outage).
        track_vel_enu_mps: (N, 2+) the track's velocity, for the Hermite interpolation.
        predictive: the track's σ, the fixes' white noise, the correlated error.
        margin_s: alignment fixes keep this far (s) from every withheld fix.
        max_offset_s: the fitted τ lies within ± this.
    """
    t0 = int(track_stamp_ns[0])
    tt = (track_stamp_ns - t0) / 1e9
    ft = (fix_stamp_ns - t0) / 1e9
    finite = np.all(np.isfinite(fix_enu_m[:, :2]), axis=1)
    wt = ft[withheld]
    align = finite & ~withheld
    if wt.size:
        nearest = np.min(np.abs(ft[:, None] - wt[None, :]), axis=1)
        align &= nearest > margin_s
    za, ta = fix_enu_m[align, :2], ft[align]
    g = predictive.gm if predictive is not None else None
    if g is not None and za.size:  # align the model's prediction: the track plus ĝ
        g_seen, _ = gm_bridge(
            (g.stamp_ns - t0) / 1e9, g.error_en_m[:, :2], g.sigma_h_m, g.tau_s, ta
        )
        za = za - g_seen

    def median_error(tau: float) -> float:
        d = np.hypot(*(track_at(tt, track_enu_m, track_vel_enu_mps, ta - tau) - za).T)
        d = d[np.isfinite(d)]
        return float(np.median(d)) if d.size >= MIN_ALIGN_FIXES else float("inf")

    offset, align_median, n_align = 0.0, float("nan"), int(np.count_nonzero(align))
    if n_align >= MIN_ALIGN_FIXES:
        grid = np.arange(-max_offset_s, max_offset_s + GRID_STEP_S / 2, GRID_STEP_S)
        costs = np.array([median_error(float(g)) for g in grid])
        if np.isfinite(costs).any():
            best = float(grid[int(np.argmin(costs))])
            fine = best + np.arange(-GRID_STEP_S, GRID_STEP_S + FINE_STEP_S / 2, FINE_STEP_S)
            fine = fine[np.abs(fine) <= max_offset_s + 1e-9]
            fine_costs = np.array([median_error(float(g)) for g in fine])
            offset = round(float(fine[int(np.argmin(fine_costs))]), 6)
            align_median = float(np.min(fine_costs))
        else:
            n_align = 0
    else:
        n_align = 0
    w = withheld & finite
    pred = track_at(tt, track_enu_m, track_vel_enu_mps, ft[w] - offset)
    errors = np.hypot(*(pred - fix_enu_m[w, :2]).T)
    if predictive is None:
        return WithheldScore(errors, offset, align_median, n_align)
    q = ft[w] - offset
    var_en = np.full((len(q), 2), np.nan)
    inside = (q >= tt[0]) & (q <= tt[-1])
    for i in range(2):
        var_en[inside, i] = np.interp(q[inside], tt, predictive.track_sigma_en_m[:, i] ** 2)
    var_en += predictive.white_sigma_h_m**2
    if g is not None:
        g_mean, g_var = gm_bridge(
            (g.stamp_ns - t0) / 1e9, g.error_en_m[:, :2], g.sigma_h_m, g.tau_s, ft[w]
        )
        pred = pred + g_mean
        var_en += g_var[:, None]
    residual = fix_enu_m[w, :2] - pred
    return WithheldScore(errors, offset, align_median, n_align, residual, np.sqrt(var_en))


def score_trajectory(
    traj: Trajectory,
    frame: LocalFrame,
    fix_stamp_ns: NDArray[np.int64],
    fix_enu_m: FloatArray,
    withheld: BoolArray,
) -> WithheldScore:
    """:func:`score_withheld` for an estimate given as a trajectory (no lever arm: its own
    position is its antenna), the fixes in ``frame``.

    The positions are converted to ``frame`` through their geodetic columns; the velocities
    stay in the trajectory's own ENU axes (origins a few km apart turn them by < 1e-3°).
    """
    enu = frame.to_enu(traj.lat_deg, traj.lon_deg, traj.alt_m)
    return score_withheld(
        traj.stamp_ns, enu, fix_stamp_ns, fix_enu_m, withheld, track_vel_enu_mps=traj.vel_enu_mps
    )
