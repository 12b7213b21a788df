r"""Noise scales estimated inside the solve (``smooth --noise auto``, ``[noise] mode``).

The graph's factors fall into groups (:data:`GROUPS`: IMU, non-holonomic, magnetometer,
GNSS white noise, the GNSS error's Gauss-Markov chain); each carries configured σ. A scale
per group multiplies all its σ (:func:`scaled_config`). The scales are *variance
components*: each round solves, reads every group's residuals and multiplies the scales by
the round's estimate, until they settle (:func:`estimate_in_rounds`; then the caller
solves once more, with marginals). The Gauss-Markov chain's σ and its correlation time τ
are estimated together by their likelihood (below).

Residuals are not errors
    At a solution the whitened residuals are ``r = (I − H)·e`` (H the hat matrix of the
    whole linear system, :mod:`gnss_ins.smoother.redundancy`): the fit absorbs part of
    every group's error (for white errors E‖r_g‖² = n_g − tr H_gg, the *redundancy*; the
    classic Helmert/Förstner variance component is ‖r_g‖² / r_g), and it both creates
    correlation between residuals and hides the errors' own (a slow error is partly
    fitted away, the more so the smaller its σ).

Time correlation
    The factors of a group are modelled as independent, but their errors are not: on the
    real drive1 the non-holonomic residuals at 5 Hz are correlated at lag 1 by 0.5-0.7 (the
    car's slip and the mounting's vibration last longer than 0.2 s), the magnetometer's by
    0.8 at 1 Hz (the car's own field). Errors correlated like AR(1) with lag-1 correlation
    ρ carry the information of only ``n/τ`` independent ones, τ = (1 + ρ)/(1 − ρ); the σ
    that gives the independent model the information they really carry (the variance of
    any long average) is

        σ_white² = s² · τ      (s² the errors' own variance)

    A naive re-estimate ignores τ (drive1: it shrinks the non-holonomic σ 3-5× and outages
    get worse, 1.25 m vs 0.88 m). Reading ρ from the residuals' own autocorrelation is
    biased both ways (the fit correlates white errors and absorbs slow ones), and the bias
    feeds the iteration: a smaller σ lets the fit absorb more of the slow error, which then
    looks smaller and whiter (measured on drive1: the non-holonomic scale ran to 0.25 and
    outages got worse, 1.51 vs 1.25 m).

The estimate: moments matched through the fit
    Group g's residual sums over its series (one component of one factor kind, in time
    order) at lag 0, ``c₀ = Σ r_i²``, and over the lags within :data:`WINDOW_S` (5 s: 1..L
    samples, 20 for the non-holonomic rows at 4-5 Hz, 5 for the 1 Hz magnetometer),
    ``c₁ = Σ_k Σ r_i r_{i+k}``, are matched to what the *same fit* makes of modelled
    errors:

        E[c_k] = s²·(a_k(ρ) + o_k)

    with a_k(ρ) the sums that unit AR(1)(ρ) errors in group g leave after the fit, and o_k
    those that unit white errors in every other group leave in g's rows — both by Monte
    Carlo through the fit (r = (I − H)·e for :data:`DRAWS` draws of e, one sparse solve
    each) on a grid of ρ (:data:`RHO_GRID`). The other groups' part is counted at g's own
    scale, as in the classic component (at ρ = 0 the model is E[c₀] = s²·(n − tr H_gg)).
    ρ̂ solves c₁/c₀ = (a₁ + o₁)/(a₀ + o₀) (interpolated on the grid, clipped to its
    ends), s² = c₀/(a₀(ρ̂) + o₀), and the group's scale step is √(s²·τ(ρ̂)). Because the fit
    is inside the moments, the estimate hardly moves with the σ the round was solved at.

    The window sets which correlation counts: real errors have more than one time scale
    (drive1's non-holonomic error: ρ̂ 0.43 matched at one lag (0.2 s), 0.68 over 1 s, the
    grid's 0.95 over 3-5 s; the scale ×0.42, ×0.72, ×3.75 of the old hand fit). 5 s is the
    time over which the smoother bridges a gap with the IMU and the non-holonomic
    constraint alone, and what ``gnss-ins tune`` found on drive1 by cross-validation
    agrees with it (non-holonomic ×3.4 of the hand fit).

    The GNSS error's correlated part has states of its own (the Gauss-Markov chain), so the
    white GNSS σ is the component at ρ = 0 (:data:`MODELLED_CORRELATION`), and so is the
    chain's (its rows are the innovations, white by the model); residual correlation
    there is reported as a sign that the Gauss-Markov model does not fit. Reported per
    group: ρ̂, τ, the redundancy r_g and the effective sample size r_g / τ, the scale
    without the correlation (the classic component) and the scale's relative standard
    error √(1 / (2 n_eff)).

The Gauss-Markov part: σ and τ by the likelihood
    At 1 Hz the white and the correlated GNSS error are confounded: with τ fixed (the
    config's 60 s) the white σ ran to its ×0.1 clip on real drives, the slow error it could
    not place going into a too-small white σ. So the chain's σ (both axes' together) and τ
    are estimated, by the likelihood of the round's linearised system (Laplace's, exact
    for a linear Gaussian model; :class:`ChainLikelihood`): with the chain's rows at
    (σ, τ), E_0 ~ N(0, σ²), E_{k+1} − φ_k E_k ~ N(0, σ²(1 − φ_k²)), φ_k = exp(−Δt_k/τ),
    and every other row as solved,

        −2 log L(σ, τ) = min_δ ‖A δ − b‖² + log det AᵀA + 2 Σ_chain log σ_row  (+ const)

    — the fit's cost, the volume of the unknowns it leaves (the banded factor's own
    log-determinant) and the chain's normalisation; one banded factorisation (~50 ms on
    drive1) per (σ, τ). Each round takes one Newton step in (log σ, log τ) (gradient and
    Hessian by finite differences, 6 factorisations; at most ×3 either way), with a weak
    prior on log τ at the config's (σ = 1 in log: :data:`TAU_PRIOR_SE`): where the drive
    sees only σ²/τ — a correlated part slower than a good fraction of the drive, whose
    error then grows like a random walk — the Hessian is a ridge (σ and τ correlated
    beyond 0.99 on drive1) and τ would wander along it. 2 H⁻¹ of the data alone gives the
    estimates' standard errors; τ known worse than ×1.65 (:data:`TAU_MAX_SE`) is said to be
    undetermined, and τ is bounded by ``[noise] correlation_time_min_s`` and
    ``correlation_time_max_s`` (at a bound: warned). The chain's variance component is
    computed as for every group and reported; its σ step is the likelihood's (the two
    agree where τ is right; the component alone cannot move τ). Tried first and dropped:
    an EM step (τ and σ maximising the chain's expected log-likelihood under the states'
    marginals, lag-one covariances by the Takahashi recursion) crept, as EM does where
    most of the information is missing: drive1's τ 60 → 114 s in 8 rounds, not settled;
    a 2-D bounded search per round took ~100 factorisations on the ridge. Only with ``[noise]
    estimate_gauss_markov = true``; by default σ and τ stay as configured (below).

    Measured (README): on simulated 10-minute city drives τ 20 s comes back as 22-32 s
    (±38-45 %), σ 1 m as 0.93-1.20 m, and the white σ is not clipped; τ to ±20 % takes
    about 40 minutes at τ 20 s, hours at 120 s. On drive1 the white σ still runs to its clip, its
    residuals correlated by 0.95 at lag 1 whatever the chain's σ and τ: the puck's 1 Hz
    error is smoother than a first-order Gauss-Markov process plus white noise, and the
    withheld fixes get worse (30 s outages: median 0.81 m against 0.65 m with σ and τ as
    configured) — hence the default.

What it cannot tell
    A group with fewer than :data:`MIN_EFFECTIVE` effective samples, or whose residuals the
    fit shapes almost entirely (redundancy fraction below :data:`MIN_REDUNDANCY`), keeps its
    scale and says why; total scales are clipped to ``[1/SCALE_LIMIT, SCALE_LIMIT]`` of the
    starting σ (a factor that far off means the model, not its level, is wrong; the clip
    is said). Error slower than the drive's own structure is absorbed by the fit and
    invisible to any residual: only withholding data sees it (``gnss-ins tune``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from gnss_ins.config.smoother import SmootherConfig, config_value, scaled_values
from gnss_ins.errors import ConfigError
from gnss_ins.smoother.groups import CORRELATION_TIME, GROUP_KEYS, NOISE_GROUPS, row_sigma
from gnss_ins.smoother.noise_result import AutoNoise, ChainFit, GroupScale
from gnss_ins.smoother.redundancy import SEED, HatSolver, LabelledSystem

if TYPE_CHECKING:
    from gnss_ins.factors.problem import MagModel, Problem
    from gnss_ins.smoother.linear import Layout, Normal, RowBlock
    from gnss_ins.smoother.rows import Point

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

GROUPS = tuple(g.name for g in NOISE_GROUPS)  # each σ of a group: smoother/groups.py
# lag-1 error correlations tried; the last, τ = 39 samples, bounds the inflation
RHO_GRID = (0.0, 0.3, 0.5, 0.65, 0.8, 0.9, 0.95)
DRAWS = 8  # Monte-Carlo draws of the errors per ρ (and for the other groups' part)
SCALE_LIMIT = 10.0  # total scales clipped to [1/10, 10] of the starting σ
MIN_EFFECTIVE = 10.0  # effective samples below which a group's scale is not estimated
MIN_REDUNDANCY = 0.02  # redundancy fraction below which it is not estimated either
MAX_ROUNDS = 8
WINDOW_S = 5.0  # the correlation is matched over the lags within this time (module doc)
# Groups whose errors are white by the model (the GNSS error's white part beside its own
# Gauss-Markov states, and that chain's innovations): their σ is the variance component at
# ρ = 0; residual correlation is reported.
MODELLED_CORRELATION = frozenset({"gnss", "gnss_gm"})
CORRELATION_NOTE = {
    "gnss": "beyond the modelled correlated part: its σ or correlation time may be too small",
    "gnss_gm": "the Gauss-Markov chain's innovations are not white: its correlation time "
    "or model may be wrong",
}
TAU_KEY = CORRELATION_TIME.keys[0]  # the one number of the rounds that is not a scale
CHAIN_STEP = 0.1  # the Gauss-Markov likelihood's finite differences, in log σ and log τ
CHAIN_MAX_STEP = float(np.log(3.0))  # at most ×3 either way per round, σ and τ
CHAIN_HALVINGS = 4  # a step that does not lower −2 log L is halved at most this often
TAU_MAX_SE = 0.5  # τ known worse than this (log, ×1.65) is said to be undetermined
TAU_PRIOR_SE = 1.0  # the weak prior on log τ at the config's (×2.7)
RHO_WARN = 0.5
TOLERANCE = 0.05
ROUND_RELATIVE_TOLERANCE = 1e-4  # the rounds' solves stop here (the last one: the config's)


def ar1_draws(
    lengths: Sequence[int], rho: float, draws: int, rng: np.random.Generator
) -> FloatArray:
    """Stationary AR(1) series of unit variance and lag-1 correlation ``rho``, one per
    length, concatenated: (Σ lengths, draws)."""
    out = []
    c = np.sqrt(1.0 - rho**2)
    for n in lengths:
        w = rng.standard_normal((n, draws))
        start = rng.standard_normal(draws)
        out.append(ar1_filter(c * w, rho, start))
    return np.concatenate(out) if out else np.zeros((0, draws))


AR1_BLOCK = 64  # rows per block of ar1_filter (ρ^63 ≥ 0.04 on RHO_GRID: no underflow)


def ar1_filter(u: FloatArray, rho: float, start: FloatArray) -> FloatArray:
    """y_i = ρ y_{i−1} + u_i from y_{−1} = ``start`` (k,), for u (n, k): the recursion of
    ``scipy.signal.lfilter([1], [1, −ρ], u, zi=ρ·start)`` (to rounding), in blocks of
    :data:`AR1_BLOCK` rows — within a block y = T u + ρ^{i+1} y_before with T_ij = ρ^{i−j}
    (i ≥ j), one product for all blocks, then the blocks' starts carried in order —
    because scipy.signal costs 0.55 s of CPU to import, a sixth of a round."""
    n, k = u.shape
    nb = -(-n // AR1_BLOCK)
    pad = np.zeros((nb * AR1_BLOCK, k))
    pad[:n] = u
    i = np.arange(AR1_BLOCK)
    T = np.tril(rho ** np.maximum(i[:, None] - i[None, :], 0))
    y = T @ pad.reshape(nb, AR1_BLOCK, k)  # each block from a zero start
    decay = (rho ** (i + 1))[:, None]
    before = start
    for b in range(nb):
        y[b] += decay * before
        before = y[b, -1]
    out: FloatArray = y.reshape(-1, k)[:n]
    return out


def lag_sums(
    r: FloatArray, series: Sequence[IntArray], lags: int = 1
) -> tuple[FloatArray, FloatArray]:
    """c₀ = Σ r_i² and c₁ = Σ_{k=1..lags} Σ r_i r_{i+k} over the series (rows in time order)
    of ``r`` (m,) or (m, k): arrays of shape () or (k,)."""
    taken = [r[s] for s in series]  # each series gathered once; its lags are views
    c0 = sum(np.sum(rs**2, axis=0) for rs in taken)
    c1 = sum(
        np.sum(rs[k:] * rs[:-k], axis=0) for rs in taken for k in range(1, lags + 1) if len(rs) > k
    )
    return np.asarray(c0, dtype=float), np.asarray(c1, dtype=float)


@dataclass(frozen=True)
class GroupMoments:
    """A group's observed residual moments and what the fit makes of modelled errors
    (module docstring): ``a_k`` on :attr:`rhos` for unit AR(1) errors in the group, ``o_k``
    for unit white errors in every other group."""

    n: int  # rows
    redundancy: float  # n − tr H_gg
    c0: float
    c1: float
    rhos: FloatArray
    a0: FloatArray
    a1: FloatArray
    o0: float
    o1: float
    lags: int = 1  # c₁, a₁, o₁ sum the lags 1..lags


def system_moments(
    system: LabelledSystem,
    groups: Sequence[str] = GROUPS,
    duration_s: float | None = None,
    draws: int = DRAWS,
    seed: int = SEED,
    solve: Callable[[FloatArray], FloatArray] | None = None,
    traces: Mapping[str, float] | None = None,
) -> dict[str, GroupMoments]:
    """:class:`GroupMoments` of every group with rows, from one factorisation (``solve``:
    the solve's own, :class:`~gnss_ins.smoother.redundancy.HatSolver`); the lag sums run
    over :data:`WINDOW_S` of the drive's ``duration_s`` (None: one lag). ``traces``: a
    group's tr H_gg exactly (from the solve's covariance,
    :meth:`~gnss_ins.smoother.solve.FinalSystem.group_traces`), else
    Hutchinson's estimate from probes solved with the draws."""
    hat = HatSolver(system, solve)
    rng = np.random.default_rng(seed)
    m = system.A.shape[0]
    K = len(RHO_GRID)
    out = {}
    for g in groups:
        series = system.series_of(g)
        if not series:
            continue
        rows = np.concatenate(series)
        lengths = [len(s) for s in series]
        lags = 1
        if duration_s:
            lags = max(1, round(WINDOW_S * max(lengths) / duration_s))
        c0, c1 = lag_sums(system.residuals, series, lags)
        # AR(1) errors in g for each ρ and the trace probes (on g's rows), white errors
        # elsewhere (zero on g's rows): H of all of them in one solve, read on g's rows.
        # (written into one array: a group's columns are the largest arrays of the drive)
        exact = None if traces is None else traces.get(g)
        Z = hat.probes(rows, seed=seed)[rows] if exact is None else np.zeros((len(rows), 0))
        arZ = np.empty((len(rows), K * draws + Z.shape[1]))
        for j, rho in enumerate(RHO_GRID):
            arZ[:, j * draws : (j + 1) * draws] = ar1_draws(lengths, rho, draws, rng)
        arZ[:, K * draws :] = Z
        other = rng.standard_normal((m, draws))
        other[rows] = 0.0
        H_arZ, H_other = hat.apply_parts([(rows, arZ, rows), (None, other, rows)])
        del other
        ar = arZ[:, : K * draws]
        ar -= H_arZ[:, : K * draws]
        R = np.column_stack([ar, -H_other])  # (I − H)·e on g's rows
        del arZ, ar, H_other
        local = np.split(np.arange(len(rows)), np.cumsum(lengths)[:-1])  # the series in R
        k0, k1 = lag_sums(R, local, lags)
        k0, k1 = k0.reshape(K + 1, draws).mean(axis=1), k1.reshape(K + 1, draws).mean(axis=1)
        if exact is None:
            exact = hat.trace_of(np.arange(len(rows)), Z, H_arZ[:, K * draws :])[0]
        out[g] = GroupMoments(
            len(rows),
            len(rows) - exact,
            float(c0),
            float(c1),
            np.array(RHO_GRID),
            k0[:K],
            k1[:K],
            float(k0[K]),
            float(k1[K]),
            lags,
        )
    return out


def estimate_group(group: str, mo: GroupMoments) -> GroupScale:
    """ρ̂, s² and the scale step of one group (module docstring): the moments
    c_k = s²·(a_k(ρ) + o_k), the other groups' part counted at the group's own scale as in
    the classic variance component (at ρ = 0, E[c₀] = s²·(n − tr H_gg))."""
    nan = float("nan")
    if mo.n == 0 or mo.c0 <= 0.0:
        return GroupScale(
            group, mo.n, mo.redundancy, nan, 1.0, 0.0, nan, 1.0, nan, nan, nan, "no residuals: kept"
        )
    ratio = (mo.a1 + mo.o1) / np.maximum(mo.a0 + mo.o0, 1e-300)  # increasing in ρ
    rho = float(np.interp(mo.c1 / mo.c0, ratio, mo.rhos))  # clipped to the grid's ends
    note = ""
    if group in MODELLED_CORRELATION:
        if rho > RHO_WARN:
            note = f"residuals correlated at lag 1 by {rho:.2f} {CORRELATION_NOTE[group]}"
        rho = 0.0
    own = float(np.interp(rho, mo.rhos, mo.a0))
    s2 = mo.c0 / max(own + mo.o0, 1e-300)
    share = own / max(own + mo.o0, 1e-300)
    tau = (1.0 + rho) / (1.0 - rho)
    n_eff = max(mo.redundancy, 0.0) / tau
    scale = float(np.sqrt(s2 * tau))
    determined = not (mo.redundancy / mo.n < MIN_REDUNDANCY or n_eff < MIN_EFFECTIVE)
    if not determined:
        note = (
            f"redundancy {mo.redundancy:.0f} of {mo.n} rows, errors correlated at lag 1 by "
            f"{rho:.2f}: {n_eff:.0f} effective samples, too few: scale kept"
        )
        scale = 1.0
    return GroupScale(
        group,
        mo.n,
        mo.redundancy,
        rho,
        tau,
        n_eff,
        float(np.sqrt(mo.c0 / mo.n)),
        scale,
        float(np.sqrt(mo.c0 / max(mo.redundancy, 1e-300))),
        float(np.sqrt(1.0 / (2.0 * max(n_eff, 1e-300)))),
        share,
        note,
        determined,
    )


@dataclass(frozen=True)
class ChainLikelihood:
    """The Gauss-Markov chain's likelihood at a round's solution (module docstring): the
    linearised system's other rows as normal equations (``base``), the solution's GNSS
    error states (N, 3) m, the state times (N,) s and the chain's σ per axis (3,) m and τ
    (s) of the solve."""

    base: Normal
    t_s: FloatArray
    e_m: FloatArray
    sigma_m: FloatArray
    tau_s: float

    def minus_two_log_l(self, scale: float, tau_s: float) -> float:
        """−2 log p(data | σ·``scale``, ``tau_s``) of the linear system, constants dropped:
        the least squares' minimum, log det N and 2 Σ log σ of the chain's rows."""
        from gnss_ins.smoother.linear import Normal
        from gnss_ins.smoother.solve import gauss_markov_chain, gauss_markov_rows, undamped_factor

        sigma = self.sigma_m * scale
        phi, q = gauss_markov_chain(self.t_s, sigma, tau_s)
        rows = gauss_markov_rows(self.e_m, sigma, phi, q)
        normal = self.base.plus(Normal.of(self.base.layout, rows))
        fac, _ = undamped_factor(normal)
        least = 2.0 * normal.half_bb - float(normal.g @ fac.solve(normal.g))
        log_sigma = float(np.sum(np.log(sigma))) * len(self.t_s)
        log_sigma += 1.5 * float(np.sum(np.log(np.maximum(1.0 - phi**2, 1e-300))))
        return least + fac.log_det() + 2.0 * log_sigma


def chain_likelihood(
    rows: Sequence[RowBlock],
    layout: Layout,
    t_s: FloatArray,
    e_m: FloatArray,
    sigma_m: FloatArray,
    tau_s: float,
) -> ChainLikelihood:
    """:class:`ChainLikelihood` from a solution's linearised rows (the chain's left out)."""
    from gnss_ins.smoother.linear import Normal

    base = Normal.of(layout, [r for r in rows if r.group != "gnss_gm"])
    return ChainLikelihood(
        base, t_s, np.asarray(e_m, float), np.asarray(sigma_m, float), float(tau_s)
    )


def estimate_chain(
    chain: ChainLikelihood, tau_min_s: float, tau_max_s: float, tau_prior_s: float
) -> ChainFit:
    """The chain's σ scale and τ by one Newton step on −2 log L in (log scale, log τ) from
    the solve's, gradient and Hessian by finite differences (:data:`CHAIN_STEP`, 6
    evaluations; saddle-free where the surface is not convex, halved where it does not
    lower −2 log L), with a weak prior on log τ at ``tau_prior_s`` (the config's; σ
    :data:`TAU_PRIOR_SE`): where the drive sees only σ²/τ (a correlated part slower than a
    fraction of the drive) τ stays near the config's instead of wandering along the ridge.
    2 H⁻¹ of the data alone is the estimates' covariance; τ known worse than
    :data:`TAU_MAX_SE` (log) is said to be undetermined. Steps are at most
    :data:`CHAIN_MAX_STEP` (log) and τ stays within the bounds."""
    h = CHAIN_STEP
    x0 = np.array([0.0, np.log(chain.tau_s)])

    def f(dx: FloatArray) -> float:
        x = x0 + dx
        return chain.minus_two_log_l(float(np.exp(x[0])), float(np.exp(x[1])))

    e = np.eye(2) * h
    f0 = f(np.zeros(2))
    fp = [f(e[i]) for i in range(2)]
    fm = [f(-e[i]) for i in range(2)]
    grad = np.array([(fp[i] - fm[i]) / (2 * h) for i in range(2)])
    H = np.diag([(fp[i] - 2 * f0 + fm[i]) / h**2 for i in range(2)])
    H[0, 1] = H[1, 0] = (f(e[0] + e[1]) - fp[0] - fp[1] + f0) / h**2
    nan = float("nan")
    se, corr = np.full(2, nan), nan
    if np.all(np.linalg.eigvalsh(H) > 0):
        C = 2.0 * np.linalg.inv(H)
        se = np.sqrt(np.diag(C))
        corr = float(C[0, 1] / (se[0] * se[1]))
    w = 2.0 / TAU_PRIOR_SE**2  # −2 log of the prior: ((log τ − log τ₀) / σ)²
    grad_p = grad + np.array([0.0, w * (x0[1] - np.log(tau_prior_s))])
    H_p = H + np.diag([0.0, w])
    # Newton's step; where the surface is not convex (far from the maximum, the ridge
    # curving) its curvatures taken by size ("saddle-free"), so that it goes downhill
    lam, V = np.linalg.eigh(H_p)
    step = -V @ ((V.T @ grad_p) / np.maximum(np.abs(lam), 1e-3 * np.abs(lam).max()))
    step *= min(1.0, CHAIN_MAX_STEP / max(float(np.abs(step).max()), 1e-300))

    def prior(x: FloatArray) -> float:
        return float(w / 2 * (x0[1] + x[1] - np.log(tau_prior_s)) ** 2)

    here = f0 + prior(np.zeros(2))
    for _ in range(CHAIN_HALVINGS):  # a step that does not lower −2 log L is halved
        if f(step) + prior(step) < here:
            break
        step = step / 2
    else:
        step = np.zeros(2)
    tau = float(np.clip(chain.tau_s * np.exp(step[1]), tau_min_s, tau_max_s))
    bound = ""
    if tau <= tau_min_s * (1 + 1e-9):
        bound = "min"
    elif tau >= tau_max_s * (1 - 1e-9):
        bound = "max"
    return ChainFit(
        float(np.exp(step[0])),
        tau,
        chain.tau_s,
        float(se[0]),
        float(se[1]),
        corr,
        float(chain.t_s[-1] - chain.t_s[0]) / tau,
        bool(se[1] <= TAU_MAX_SE),
        bound,
    )


@dataclass(frozen=True)
class RoundFit:
    """What one round's solve gives the estimate: every group's moments and, when the GNSS
    error is modelled, its chain's moments."""

    moments: dict[str, GroupMoments]
    chain: ChainLikelihood | None = None


@dataclass(frozen=True)
class TauBounds:
    """The correlation time's start and bounds (s): ``[noise] correlation_time_min_s``,
    ``correlation_time_max_s``, the config's ``[gnss] correlation_time_s``."""

    start_s: float
    min_s: float
    max_s: float


def _damped(step: float, previous: float) -> float:
    """A step that turns back is halved, in log-scale: no oscillation."""
    return float(np.sqrt(step)) if (step - 1.0) * (previous - 1.0) < 0.0 else step


def _chain_notes(corr: ChainFit, tau_s: float) -> str:
    """The chain step's τ in words, when it is undetermined or at a bound ('' otherwise)."""
    if corr.bound:
        return (
            f"the Gauss-Markov correlation time runs to its bound, {tau_s:.3g} s "
            f"([noise] correlation_time_{corr.bound}_s): "
            + (
                "the correlated part is nearly white at the fixes' rate"
                if corr.bound == "min"
                else "the correlated part is nearly a random walk over the drive"
            )
        )
    if not corr.tau_determined:
        seen = ""
        if np.isfinite(corr.correlation):
            seen = f", σ and τ correlated by {corr.correlation:.2f}: only σ²/τ is seen"
        return (
            f"the Gauss-Markov correlation time is not determined by the drive "
            f"(±{100 * corr.tau_relative_se:.0f} %{seen}): {tau_s:.3g} s, held near the "
            "config's by its weak prior"
        )
    return ""


def _clipped(want: float) -> tuple[float, str]:
    """A total scale within ``[1/SCALE_LIMIT, SCALE_LIMIT]``, and the clip in words."""
    got = float(np.clip(want, 1 / SCALE_LIMIT, SCALE_LIMIT))
    if got == want:
        return got, ""
    return got, (
        f"the data ask for ×{want:.3g} of the starting σ, clipped to ×{got:.3g} "
        f"(at most {SCALE_LIMIT:g}× either way): start from σ nearer the sensor's "
        "(gnss-ins allan, gnss-ins tune) or check the group's model"
    )


def estimate_in_rounds(
    solve_at: Callable[[Mapping[str, float], float | None], RoundFit],
    max_rounds: int = MAX_ROUNDS,
    tol: float = TOLERANCE,
    tau: TauBounds | None = None,
) -> AutoNoise:
    """Variance components by iteration: ``solve_at(scales, τ)`` solves with every group's σ
    multiplied by its scale (and, with ``tau``, the Gauss-Markov correlation time τ) and
    returns each group's moments there; the scales are multiplied by each round's steps
    (clipped to the limits; a step that turns back is halved, in log-scale). With ``tau``
    the Gauss-Markov group's σ and τ take the steps of :func:`estimate_chain` instead (τ
    within the bounds, damped alike; both kept while the group is undetermined). Until
    none moves by more than ``tol`` (relative) or ``max_rounds`` solves have been made;
    the last solve was at the returned scales and τ only when ``settled``."""
    scales: dict[str, float] = {}
    history: list[dict[str, float]] = []
    groups: dict[str, GroupScale] = {}
    notes: dict[str, str] = {}
    previous_step: dict[str, float] = {}
    tau_s = None if tau is None else tau.start_s
    corr: ChainFit | None = None
    for k in range(1, max_rounds + 1):
        fit = solve_at(scales, tau_s)
        groups = {g: estimate_group(g, mo) for g, mo in fit.moments.items()}
        steps = {g: gs.scale for g, gs in groups.items()}
        new_tau = tau_s
        gm = groups.get("gnss_gm")
        # the chain determined (its group's gate): σ and τ by the likelihood
        corr = None
        if tau and tau_s and fit.chain and gm and gm.determined:
            corr = estimate_chain(fit.chain, tau.min_s, tau.max_s, tau.start_s)
            steps["gnss_gm"] = corr.scale  # the likelihood's, not the group's component
            step = _damped(corr.tau_s / tau_s, previous_step.get(TAU_KEY, 1.0))
            previous_step[TAU_KEY] = step
            new_tau = float(np.clip(tau_s * step, tau.min_s, tau.max_s))
        new, notes = {}, {}
        for g, step in steps.items():
            step = _damped(step, previous_step.get(g, 1.0))
            previous_step[g] = step
            new[g], note = _clipped(scales.get(g, 1.0) * step)
            if note:
                notes[g] = note
        if corr is not None and new_tau is not None and _chain_notes(corr, new_tau):
            notes[TAU_KEY] = _chain_notes(corr, new_tau)
        history.append(dict(new) if new_tau is None else {**new, TAU_KEY: new_tau})
        before = {g: scales.get(g, 1.0) for g in new}
        if tau_s is not None and new_tau is not None:
            before[TAU_KEY], new[TAU_KEY] = tau_s, new_tau
        if settled(before, new, tol):  # a clipped scale stays
            before.pop(TAU_KEY, None)
            return AutoNoise(before, groups, k, True, history, notes, None, tau_s, corr)
        new.pop(TAU_KEY, None)
        scales, tau_s = new, new_tau
    return AutoNoise(scales, groups, max_rounds, False, history, notes, None, tau_s, corr)


def scaled_config(
    cfg: SmootherConfig, scales: Mapping[str, float], tau_s: float | None = None
) -> SmootherConfig:
    """``cfg`` with every σ of each group (:data:`GROUP_KEYS`) multiplied by its scale
    (groups left out: 1) and, when given, the Gauss-Markov correlation time ``tau_s``."""
    out = scaled_values(
        cfg, {key: float(scales.get(g, 1.0)) for g in GROUPS for key in GROUP_KEYS[g]}
    )
    if tau_s is None:
        return out
    return replace(out, gnss=replace(out.gnss, correlation_time_s=float(tau_s)))


def settled(previous: Mapping[str, float], current: Mapping[str, float], tol: float = 0.05) -> bool:
    """True when no group's scale moved by more than ``tol`` (relative) in the last round."""
    return all(abs(current[g] / previous.get(g, 1.0) - 1.0) <= tol for g in current)


def scaled_mag_model(model: MagModel | None, scales: Mapping[str, float]) -> MagModel | None:
    """A calibration's heading σ (if it carries one) times the magnetometer's scale."""
    if model is None or model.sigma_deg is None:
        return model
    return replace(model, sigma_deg=model.sigma_deg * float(scales.get("mag", 1.0)))


def scaled_problem(pb: Problem, scales: Mapping[str, float]) -> Problem:
    """The problem with the IMU's σ (its ``imu_sigma_scale``) and the magnetometer model's
    σ scaled: no second preintegration (the other groups' σ are the config's, read in the
    solve)."""
    return replace(
        pb,
        imu_sigma_scale=pb.imu_sigma_scale * float(scales.get("imu", 1.0)),
        mag_model=scaled_mag_model(pb.mag_model, scales) or pb.mag_model,
    )


def auto_noise(
    build: Callable[[SmootherConfig, MagModel | None], Problem],
    cfg: SmootherConfig,
    mag_model: MagModel | None,
    say: Callable[[str], None],
) -> tuple[SmootherConfig, Problem, AutoNoise]:
    """``[noise] mode = "auto"``: the scales (and the Gauss-Markov τ) by
    :func:`estimate_in_rounds`, each round one solve (``build`` makes the problem for a
    config and magnetometer model, once) and the moments of its linear system; the config
    and the problem at the scales found, to solve with."""
    from gnss_ins.smoother.solve import fitted_system, solve

    # The rounds only need the residuals at their scales: no marginals, a looser cost
    # tolerance, and the drive preintegrated once (the IMU's σ scaled in the solve).
    tol = max(cfg.solver.relative_tolerance, ROUND_RELATIVE_TOLERANCE)
    quick = replace(cfg, solver=replace(cfg.solver, marginals=False, relative_tolerance=tol))
    rounds = 0
    last: Point | None = None  # each round starts from the previous one's solution
    last_fixes: NDArray[np.bool_] | None = None  # ... with its fixes (gross errors left out)
    tau = None
    nz = cfg.noise
    estimated = GROUPS if nz.estimate_gauss_markov else tuple(g for g in GROUPS if g != "gnss_gm")
    if cfg.gnss.correlated and nz.estimate_gauss_markov:
        if not nz.correlation_time_min_s < nz.correlation_time_max_s:
            raise ConfigError(
                f"[noise] correlation_time_min_s = {nz.correlation_time_min_s:g} is not below "
                f"correlation_time_max_s = {nz.correlation_time_max_s:g}: give min < max"
            )
        start = float(
            np.clip(
                cfg.gnss.correlation_time_s, nz.correlation_time_min_s, nz.correlation_time_max_s
            )
        )
        tau = TauBounds(start, nz.correlation_time_min_s, nz.correlation_time_max_s)
    pb0 = build(quick, mag_model)

    def solve_at(scales: Mapping[str, float], tau_s: float | None) -> RoundFit:
        nonlocal rounds, last, last_fixes
        rounds += 1
        c = scaled_config(quick, scales, tau_s)
        pb = scaled_problem(pb0, scales)
        sol = solve(pb, c, start=last, keep_system=True, start_fixes=last_fixes)
        last, last_fixes = sol.point, sol.fix_used
        now = ", ".join(f"{g} ×{scales.get(g, 1.0):.3g}" for g in GROUPS)
        if tau_s is not None:
            now += f", τ {tau_s:.3g} s"
        say(f"noise auto, round {rounds}: solved at {now} ({sol.iterations} iterations)")
        system, final = fitted_system(pb, c, sol)
        traces = final.group_traces()
        factor = final.marginals.factor
        # the chain's likelihood reads the rows; without it they (and the covariance) are
        # not held through the moments (the 4-hour drive's largest arrays there)
        chain_rows = None if tau_s is None else (final.rows, final.layout, sol.point.gnss_error)
        del sol, final
        duration = float(pb.t_s[-1] - pb.t_s[0])
        moments = system_moments(system, estimated, duration, solve=factor.solve, traces=traces)
        if tau_s is None:
            return RoundFit(moments)
        del system, factor
        assert chain_rows is not None  # kept for the chain: tau_s
        rows, layout, gnss_error = chain_rows
        sigma = row_sigma(c, "gnss_gm")
        return RoundFit(moments, chain_likelihood(rows, layout, pb.t_s, gnss_error, sigma, tau_s))

    out = estimate_in_rounds(solve_at, cfg.noise.max_rounds, cfg.noise.tolerance, tau)
    assert last is not None
    return (
        scaled_config(cfg, out.scales, out.correlation_time_s),
        scaled_problem(pb0, out.scales),
        replace(out, last_point=last, last_fixes=last_fixes),
    )


def noise_summary(cfg: SmootherConfig, auto: AutoNoise | None) -> dict[str, object]:
    """summary.json's ``noise``: the mode; with ``auto`` the scales, the σ they give (the
    config's keys), each group's estimate with its effective sample size, and the rounds."""
    if auto is None:
        return {"mode": cfg.noise.mode}
    used = scaled_config(cfg, auto.scales, auto.correlation_time_s)
    sigma = {key: config_value(used, key) for g in GROUPS for key in GROUP_KEYS[g]}
    if auto.correlation_time_s is not None:
        sigma[TAU_KEY] = auto.correlation_time_s
    return {"mode": "auto", **auto.to_dict(), "sigma_used": sigma}


def noise_warnings(auto: AutoNoise | None) -> list[str]:
    """Clipped scales and groups whose residuals say their model is wrong."""
    if auto is None:
        return []
    out = [f"noise auto, {g.split('.')[0]}: {note}" for g, note in auto.notes.items()]
    out += [
        f"noise auto, {g}: {gs.note}" for g, gs in auto.groups.items() if gs.note and gs.determined
    ]
    if not auto.settled:
        out.append(
            f"noise auto: the scales had not settled after {auto.rounds} rounds (last moves "
            "above [noise] tolerance); raise [noise] max_rounds"
        )
    return out


def noise_text(summary_noise: Mapping[str, object]) -> str | None:
    """smooth's console line for the noise scales (None when the config's σ were used)."""
    if summary_noise.get("mode") != "auto":
        return None
    scales = summary_noise["scales"]
    groups = summary_noise["groups"]
    assert isinstance(scales, dict) and isinstance(groups, dict)
    parts = []
    for g, sc in scales.items():
        gs = groups.get(g, {})
        extra = ""
        if gs.get("scale_determined") is False:
            extra = " (undetermined)"
        elif gs.get("n_effective"):
            extra = f" (ρ {gs['error_lag1_correlation']:.2f}, n_eff {gs['n_effective']:.0f})"
        parts.append(f"{g} ×{sc:.3g}{extra}")
    tau = summary_noise.get("correlation_time_s")
    if isinstance(tau, float):
        parts.append(f"Gauss-Markov τ {tau:.3g} s")
    return f"  noise auto ({summary_noise['rounds']} rounds): " + ", ".join(parts)
