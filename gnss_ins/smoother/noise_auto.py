"""Noise scales estimated from the residuals of one solve (``smooth --noise auto``).

The graph's factors fall into groups (IMU, non-holonomic, magnetometer, GNSS); each group
``g`` carries configured σ. After a solve, the residuals of group ``g`` whitened by those σ,
``r = e / σ``, estimate a scale ``s_g`` for all its σ at once. The solve then runs again with
``s_g · σ`` and the scales are re-estimated until they settle (variance components: the
Helmert/Förstner iteration

    s_g² = Σ w r² / r_g,     r_g = n_g − tr(A_g N⁻¹ A_gᵀ)   (the group's redundancy)

with A_g the group's whitened rows and N the whole system's information matrix; the
solve supplies r_g / n_g as ``redundancy_fraction``, see :func:`estimate_group`).

Time correlation
    The factors of a group are modelled as independent, but their errors are not: on the
    real drive1 the non-holonomic residuals at 5 Hz are correlated at lag 1 by 0.5-0.7 (the
    car's sideways slip and the mounting vibration last longer than 0.2 s). ``n`` such
    residuals carry the information of only ``n_eff = n / τ`` independent ones, where

        τ = 1 + 2 Σ_{k≥1} ρ_k          (the integrated autocorrelation time, in samples)

    A model that treats them as independent with σ² = mean(r²) claims τ times the
    information the data hold: it shrinks the σ (drive1: the non-holonomic σ by 3-5×) and
    over-trusts the factor where it matters (outages: 1.25 m instead of 0.88 m). The σ that
    gives the independent model the information the correlated errors really carry (the
    variance of any average over the group's samples) is

        s² = τ · Σ w r² / (f · Σ w)    (w: the robust kernel's weights, 1 for plain
                                        factors; f = r_g / n_g the redundancy fraction)

    and the estimate's own relative standard error is √(2 / n_eff).

    τ is measured per component series (e.g. the lateral and the vertical non-holonomic
    residual, each in time order) from its sample autocorrelation (FFT), summed up to the
    window ``M`` chosen by Sokal's rule (the smallest ``M ≥ c·τ(M)``, c = 5; Sokal 1997,
    "Monte Carlo methods in statistical mechanics", also emcee's ``integrated_time``); the
    group's τ is the sample-weighted mean over its series.

What the residuals cannot tell (measured on a toy track, tests/smoother/test_noise_auto.py)
    Fitted residuals are (I − H)·e, not e: the fit both *induces* correlation and *absorbs*
    it. Increments with white errors and redundancy fraction 0.1-0.15 leave residuals
    correlated at lag 1 by 0.6 (τ 1.7-2.1: the scale comes out 4× too large), and position
    fixes with AR(1) errors (ρ 0.6) leave residuals with τ 1 (the fit took the slow part; the
    scale comes out 1.0-1.1 instead of the 4 that would match the information).
    The off-diagonal of H is bounded by 1 − f, so residual correlation measures the error's
    only where the group's redundancy fraction f is high; a group below
    :data:`MIN_REDUNDANCY` keeps scale 1 (reported as undetermined). Slow error the fit
    absorbs can only be seen by withholding measurements: that is ``gnss-ins tune``.

Scales are clipped to ``[1/SCALE_LIMIT, SCALE_LIMIT]`` (a factor that far off means the
model, not its level, is wrong; the clip is reported) and a group with fewer than
:data:`MIN_EFFECTIVE` effective samples keeps scale 1 (reported as undetermined).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from gnss_ins.smoother.config import SmootherConfig

FloatArray = NDArray[np.float64]

SOKAL_C = 5.0  # window M ≥ c·τ(M)
SCALE_LIMIT = 10.0  # scales clipped to [1/10, 10]
MIN_EFFECTIVE = 20.0  # effective samples below which a group's scale is not estimated
MIN_REDUNDANCY = 0.5  # redundancy fraction below which it is not estimated either
GROUPS = ("imu", "nhc", "mag", "gnss")


def autocorrelation(x: FloatArray) -> FloatArray:
    """Sample autocorrelation ρ_0..ρ_{n-1} of a series (mean removed; FFT, biased estimator)."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    if n < 2:
        return np.ones(max(n, 1))
    d = x - x.mean()
    size = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(d, size)
    acov = np.fft.irfft(f * np.conj(f), size)[:n]
    if acov[0] <= 0.0:
        return np.concatenate([[1.0], np.zeros(n - 1)])
    return np.asarray(acov / acov[0], dtype=float)


def integrated_time(x: FloatArray, c: float = SOKAL_C) -> float:
    """τ = 1 + 2 Σ_{k=1..M} ρ_k in samples, with Sokal's window (module docstring); ≥ 1."""
    rho = autocorrelation(x)
    taus = 2.0 * np.cumsum(rho) - 1.0  # τ(M) for M = 0, 1, ...
    m = np.arange(len(taus))
    ok = m >= c * taus
    window = int(np.argmax(ok)) if ok.any() else len(taus) - 1
    return float(max(taus[window], 1.0))


@dataclass(frozen=True)
class GroupScale:
    """The estimate for one factor group."""

    group: str
    n: int  # residuals used (scalar components)
    n_effective: float  # n / τ
    tau_samples: float  # integrated autocorrelation time
    lag1: float  # sample-weighted lag-1 autocorrelation of the series
    rms_whitened: float  # √(Σ w r² / Σ w) at the configured σ
    scale: float  # s (module docstring), clipped, 1 when undetermined
    scale_naive: float  # rms_whitened: what ignoring the correlation would give
    relative_se: float  # √(2 / n_eff)
    note: str = ""  # clipped / undetermined, in words

    def to_dict(self) -> dict[str, float | int | str]:
        return {
            "scale": self.scale,
            "scale_without_correlation": self.scale_naive,
            "n": self.n,
            "n_effective": self.n_effective,
            "tau_samples": self.tau_samples,
            "lag1_correlation": self.lag1,
            "rms_whitened": self.rms_whitened,
            "relative_standard_error": self.relative_se,
            "note": self.note,
        }


def estimate_group(
    group: str,
    series: Sequence[FloatArray],
    weights: Sequence[FloatArray] | None = None,
    redundancy_fraction: float = 1.0,
) -> GroupScale:
    """The scale of one group from its whitened residual series (each 1-D, in time order;
    ``weights`` the robust kernel's weight of each residual, same shapes;
    ``redundancy_fraction`` the group's r_g / n_g, module docstring)."""
    xs = [np.asarray(s, dtype=float).ravel() for s in series]
    ws = (
        [np.ones_like(x) for x in xs]
        if weights is None
        else [np.asarray(w).ravel() for w in weights]
    )
    keep = [(x, w) for x, w in zip(xs, ws, strict=True) if len(x) >= 2]
    n = int(sum(len(x) for x, _ in keep))
    if n == 0:
        return GroupScale(
            group,
            0,
            0.0,
            1.0,
            0.0,
            float("nan"),
            1.0,
            float("nan"),
            float("inf"),
            "no residuals: scale 1 kept",
        )
    sw = sum(float(w.sum()) for _, w in keep)
    f = float(np.clip(redundancy_fraction, 1e-3, 1.0))
    ms = sum(float((w * x * x).sum()) for x, w in keep) / max(sw * f, 1e-300)
    taus = np.array([integrated_time(x) for x, _ in keep])
    lag1 = np.array([autocorrelation(x)[1] for x, _ in keep])
    sizes = np.array([len(x) for x, _ in keep], dtype=float)
    tau = float(np.sum(taus * sizes) / sizes.sum())
    n_eff = n / tau
    rms = float(np.sqrt(ms))
    scale = float(np.sqrt(ms * tau))
    note = ""
    if f < MIN_REDUNDANCY:
        scale = 1.0
        note = (
            f"redundancy fraction {f:.2f} (< {MIN_REDUNDANCY:g}): the fit shapes these "
            "residuals, scale 1 kept"
        )
    elif n_eff < MIN_EFFECTIVE:
        scale, note = 1.0, f"only {n_eff:.0f} effective samples (< {MIN_EFFECTIVE:g}): scale 1 kept"
    elif not 1.0 / SCALE_LIMIT <= scale <= SCALE_LIMIT:
        clipped = float(np.clip(scale, 1.0 / SCALE_LIMIT, SCALE_LIMIT))
        note = f"estimate {scale:.3g} clipped to {clipped:.3g}: the group's model is suspect"
        scale = clipped
    return GroupScale(
        group,
        n,
        n_eff,
        tau,
        float(np.sum(lag1 * sizes) / sizes.sum()),
        rms,
        scale,
        rms,
        float(np.sqrt(2.0 / n_eff)),
        note,
    )


def estimate_scales(
    residuals: Mapping[str, Sequence[FloatArray]],
    weights: Mapping[str, Sequence[FloatArray]] | None = None,
    redundancy: Mapping[str, float] | None = None,
) -> dict[str, GroupScale]:
    """:func:`estimate_group` for every group of ``residuals``."""
    return {
        g: estimate_group(
            g,
            series,
            None if weights is None else weights.get(g),
            1.0 if redundancy is None else redundancy.get(g, 1.0),
        )
        for g, series in residuals.items()
    }


@dataclass(frozen=True)
class Residuals:
    """What one solve hands back for the estimate: per group, the whitened residual series
    (at the σ it used), the robust weights, and the redundancy fractions."""

    series: dict[str, list[FloatArray]]
    weights: dict[str, list[FloatArray]] | None = None
    redundancy: dict[str, float] | None = None


@dataclass(frozen=True)
class AutoNoise:
    """The outcome of :func:`estimate_in_rounds`: total scales (relative to the starting σ)
    and the last round's estimate per group."""

    scales: dict[str, float]
    groups: dict[str, GroupScale]
    rounds: int
    settled: bool
    history: list[dict[str, float]]

    def to_dict(self) -> dict[str, object]:
        return {
            "scales": self.scales,
            "rounds": self.rounds,
            "settled": self.settled,
            "history": self.history,
            "groups": {g: gs.to_dict() for g, gs in self.groups.items()},
        }


MAX_ROUNDS = 4
TOLERANCE = 0.05


def estimate_in_rounds(
    solve_at: Callable[[Mapping[str, float]], Residuals],
    max_rounds: int = MAX_ROUNDS,
    tol: float = TOLERANCE,
) -> AutoNoise:
    """Variance components by iteration: ``solve_at(scales)`` solves with every group's σ
    multiplied by its scale and returns the residuals whitened by those σ; the scales are
    multiplied by each round's estimate until every one moves by less than ``tol``
    (relative) or ``max_rounds`` solves have been made. The last solve is at the returned
    scales only when ``settled``; the caller solves once more otherwise."""
    scales: dict[str, float] = {}
    history: list[dict[str, float]] = []
    groups: dict[str, GroupScale] = {}
    for k in range(1, max_rounds + 1):
        res = solve_at(scales)
        groups = estimate_scales(res.series, res.weights, res.redundancy)
        step = {g: gs.scale for g, gs in groups.items()}
        new = {
            g: float(np.clip(scales.get(g, 1.0) * step[g], 1 / SCALE_LIMIT, SCALE_LIMIT))
            for g in step
        }
        history.append(dict(new))
        if settled(dict.fromkeys(step, 1.0), step, tol):
            return AutoNoise(scales or dict.fromkeys(step, 1.0), groups, k, True, history)
        scales = new
    return AutoNoise(scales, groups, max_rounds, False, history)


def scaled_config(cfg: SmootherConfig, scales: Mapping[str, float]) -> SmootherConfig:
    """``cfg`` with every σ of each group multiplied by its scale (groups left out: 1).

    imu: the white-noise densities and the bias walks; nhc: lateral and vertical σ;
    mag: sigma_deg, its floor and the calibration factor (so a σ from the calibration
    scales too); gnss: the white σ (the Gauss-Markov part is a prior on
    the estimated error states, not a factor on the fixes, and keeps its level)."""
    s = {g: float(scales.get(g, 1.0)) for g in GROUPS}
    imu = cfg.imu
    imu = replace(
        imu,
        gyro_noise_density_radps_rthz=imu.gyro_noise_density_radps_rthz * s["imu"],
        accel_noise_density_mps2_rthz=imu.accel_noise_density_mps2_rthz * s["imu"],
        gyro_bias_walk_radps_rts=imu.gyro_bias_walk_radps_rts * s["imu"],
        accel_bias_walk_mps2_rts=imu.accel_bias_walk_mps2_rts * s["imu"],
    )
    nhc = replace(
        cfg.nhc,
        sigma_lateral_mps=cfg.nhc.sigma_lateral_mps * s["nhc"],
        sigma_vertical_mps=cfg.nhc.sigma_vertical_mps * s["nhc"],
    )
    mag = replace(
        cfg.mag,
        sigma_deg=cfg.mag.sigma_deg * s["mag"],
        sigma_deg_floor=cfg.mag.sigma_deg_floor * s["mag"],
        sigma_calibration_factor=cfg.mag.sigma_calibration_factor * s["mag"],
    )
    gnss = replace(
        cfg.gnss, sigma_h_m=cfg.gnss.sigma_h_m * s["gnss"], sigma_v_m=cfg.gnss.sigma_v_m * s["gnss"]
    )
    return replace(cfg, imu=imu, nhc=nhc, mag=mag, gnss=gnss)


def settled(previous: Mapping[str, float], current: Mapping[str, float], tol: float = 0.05) -> bool:
    """True when no group's scale moved by more than ``tol`` (relative) in the last round."""
    return all(abs(current[g] / previous.get(g, 1.0) - 1.0) <= tol for g in current)
