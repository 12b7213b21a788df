"""Estimates against their priors: one rule, one warning per quantity that breaks it.

An estimate far out in its prior's tail, or pressed against a bound, says the model or the
prior is wrong (drive1's z accelerometer bias at its prior's edge was a scale error the
model had no unknown for). :func:`prior_warning` is the one rule; it is applied to

* every calibration unknown the run estimates (prior mean and marginal prior σ of
  :func:`gnss_ins.factors.problem.calib_prior_information`);
* the IMU bias, accelerometer and gyro per axis, at every state against the first state's
  prior (N(0, accel_bias_prior_mps2²) and N(the rest estimate, gyro_bias_prior_radps²)):
  the state farthest out is named;
* the noise scales of ``--noise auto``, bounded to [1/SCALE_LIMIT, SCALE_LIMIT] of the
  starting σ and without a prior σ: only the bound part of the rule, in log scale with the
  scale's own relative standard error as σ (a scale already clipped is said by
  :func:`gnss_ins.smoother.noise_auto.noise_warnings` and not repeated).
"""

from __future__ import annotations

import numpy as np

from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.factors.problem import Problem
from gnss_ins.factors.residuals import CALIB_LAYOUT
from gnss_ins.smoother.noise_auto import SCALE_LIMIT
from gnss_ins.smoother.noise_result import AutoNoise
from gnss_ins.smoother.solve import Solution

TAIL_SIGMA = 2.0  # an estimate beyond this many prior σ from the prior's mean is warned
BOUND_MARGIN_SIGMA = 0.5  # ... and one within this many σ of a bound of its prior

BIAS_NAMES = tuple(f"{k} bias {a}" for k in ("accelerometer", "gyro") for a in "xyz")
BIAS_UNITS = (("m/s²", 1.0),) * 3 + (("°/s", float(np.degrees(1.0))),) * 3


def prior_warning(
    label: str,
    value: float,
    prior_mean: float,
    prior_sigma: float | None,
    unit: str = "",
    *,
    bounds: tuple[float, float] | None = None,
    sigma: float | None = None,
    where: str = "",
) -> str | None:
    """The one rule for an estimate against its prior; a warning (naming the quantity, its
    value and the prior's σ or bound) or None.

    * **Beyond 2 prior σ**: |value − prior_mean| > :data:`TAIL_SIGMA` · prior_sigma (skipped
      when the prior has no σ, ``prior_sigma`` None).
    * **Within 0.5σ of its prior's bound**: for a quantity its prior bounds to
      ``bounds`` = (lo, hi) (a clip, not a Gaussian tail), the value lies within
      :data:`BOUND_MARGIN_SIGMA` · ``sigma`` of lo or hi — ``sigma`` the estimate's own
      uncertainty in the units of ``value`` (read so because a bounded prior has no σ of
      its own; an estimate that close to the bound may be held by it, not by the data).

    ``value``, ``prior_mean``, ``prior_sigma``, ``bounds`` and ``sigma`` are in the units of
    ``unit``; ``where`` (e.g. "at 312 s") follows the value.
    """
    u = f" {unit}" if unit and unit != "°" and unit != "%" else unit
    at = f" {where}" if where else ""
    if prior_sigma is not None and prior_sigma > 0:
        z = (value - prior_mean) / prior_sigma
        if abs(z) > TAIL_SIGMA:
            return (
                f"{label} {value:.3g}{u}{at} is {abs(z):.1f} prior σ from its prior "
                f"{prior_mean:.3g}{u} (σ {prior_sigma:.2g}{u}, warned beyond "
                f"{TAIL_SIGMA:g}σ): the prior or the model is likely wrong for this drive"
            )
    if bounds is not None and sigma is not None and np.isfinite(sigma):
        lo, hi = bounds
        margin = BOUND_MARGIN_SIGMA * sigma
        for side, bound in (("lower", lo), ("upper", hi)):
            if (
                abs(value - bound) <= margin
                or (side == "lower" and value < lo)
                or (side == "upper" and value > hi)
            ):
                return (
                    f"{label} {value:.3g}{u}{at} is within {BOUND_MARGIN_SIGMA:g}σ "
                    f"(σ {sigma:.2g}{u}) of its {side} bound {bound:.3g}{u}: the bound, not "
                    "the data, may hold it"
                )
    return None


def calibration_prior_warnings(pb: Problem, sol: Solution, estimated: list[int]) -> list[str]:
    """:func:`prior_warning` for each estimated calibration unknown (indices of CALIB)."""
    out = []
    for k in estimated:
        u = CALIB_LAYOUT[k]
        f = u.scale
        w = prior_warning(
            u.label,
            float(sol.calib[k] * f),
            float(pb.calib_prior[k] * f),
            float(pb.calib_prior_sigma[k] * f),
            u.shown,
        )
        if w is not None:
            out.append(w)
    return out


def bias_prior_warnings(pb: Problem, sol: Solution, cfg: SmootherConfig) -> list[str]:
    """:func:`prior_warning` for the IMU bias per axis: the state farthest from the prior."""
    mean = np.r_[np.zeros(3), pb.init_gyro_bias]
    sig = np.array([cfg.imu.accel_bias_prior_mps2] * 3 + [cfg.imu.gyro_bias_prior_radps] * 3)
    out = []
    for j, name in enumerate(BIAS_NAMES):
        i = int(np.argmax(np.abs(sol.bias[:, j] - mean[j])))
        unit, f = BIAS_UNITS[j]
        w = prior_warning(
            name,
            float(sol.bias[i, j] * f),
            float(mean[j] * f),
            float(sig[j] * f),
            unit,
            where=f"(state {i}, {pb.t_s[i]:.0f} s)",
        )
        if w is not None:
            out.append(w)
    return out


def noise_scale_prior_warnings(auto: AutoNoise | None) -> list[str]:
    """:func:`prior_warning`'s bound part for the noise scales of ``--noise auto`` (log
    scale, σ = the last round's relative standard error); clipped ones are said already."""
    if auto is None:
        return []
    out = []
    bounds = (-float(np.log(SCALE_LIMIT)), float(np.log(SCALE_LIMIT)))
    for g, scale in auto.scales.items():
        gs = auto.groups.get(g)
        if g in auto.notes or gs is None or scale <= 0:
            continue
        w = prior_warning(
            f"noise auto, {g}: log of the scale ×{scale:.3g},",
            float(np.log(scale)),
            0.0,
            None,
            bounds=bounds,
            sigma=float(gs.relative_se),
        )
        if w is not None:
            out.append(w)
    return out


def prior_warnings(
    pb: Problem, sol: Solution, cfg: SmootherConfig, estimated: list[int]
) -> list[str]:
    """Every estimate with a prior against it (module docstring)."""
    return (
        calibration_prior_warnings(pb, sol, estimated)
        + bias_prior_warnings(pb, sol, cfg)
        + noise_scale_prior_warnings(sol.noise)
    )
