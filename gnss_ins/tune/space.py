"""The tuned parameters: log-scales of the smoother's noise levels.

Every parameter multiplies a set of config values by ``exp(x)``; ``x = 0`` is the starting
config (the shipped defaults, or those with the ``[imu]`` section from ``gnss-ins allan``).
Working in log-scales makes "half" and "double" equally far, keeps every σ positive and
lets the search (scipy) use one step size for all parameters.

=============  ==========================================================  ===========
parameter      multiplies                                                  bounds
=============  ==========================================================  ===========
imu_white      [imu] gyro/accel noise densities                            1/10 .. 10
imu_walk       [imu] gyro/accel bias walks                                 1/10 .. 10
nhc            [nhc] sigma_lateral_mps, sigma_vertical_mps                 1/10 .. 10
mag            [mag] sigma_deg, sigma_deg_floor, sigma_calibration_factor  1/10 .. 10
gnss_white     [gnss] sigma_h_m, sigma_v_m                                 1/10 .. 10
gnss_gm_sigma  [gnss] correlated_sigma_h_m, correlated_sigma_v_m           1/10 .. 10
gnss_gm_tau    [gnss] correlation_time_s                                   1/10 .. 10
=============  ==========================================================  ===========

``level`` (not searched: set after the search, see :mod:`gnss_ins.tune.run`) multiplies
every σ above except τ, and the rest factor's σ.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from gnss_ins.errors import ConfigError
from gnss_ins.smoother.config import SmootherConfig, config_value, scaled_values

LOG_BOUND = math.log(10.0)


@dataclass(frozen=True)
class Parameter:
    name: str
    keys: tuple[str, ...]  # dotted config keys it multiplies
    low: float = -LOG_BOUND  # log-scale bounds
    high: float = LOG_BOUND


PARAMETERS = (
    Parameter(
        "imu_white", ("imu.gyro_noise_density_radps_rthz", "imu.accel_noise_density_mps2_rthz")
    ),
    Parameter("imu_walk", ("imu.gyro_bias_walk_radps_rts", "imu.accel_bias_walk_mps2_rts")),
    Parameter("nhc", ("nhc.sigma_lateral_mps", "nhc.sigma_vertical_mps")),
    Parameter("mag", ("mag.sigma_deg", "mag.sigma_deg_floor", "mag.sigma_calibration_factor")),
    Parameter("gnss_white", ("gnss.sigma_h_m", "gnss.sigma_v_m")),
    Parameter("gnss_gm_sigma", ("gnss.correlated_sigma_h_m", "gnss.correlated_sigma_v_m")),
    Parameter("gnss_gm_tau", ("gnss.correlation_time_s",)),
)
BY_NAME = {p.name: p for p in PARAMETERS}

# Every σ of the graph's factors: multiplied together they leave the estimate (nearly: the
# priors and the robust kernels' thresholds stay) and scale its σ (the ``level`` step).
LEVEL = Parameter(
    "level",
    (*(k for p in PARAMETERS if p.name != "gnss_gm_tau" for k in p.keys), "zupt.sigma_mps"),
)
BY_NAME["level"] = LEVEL


def parameters(names: str | None) -> tuple[Parameter, ...]:
    """The parameters named in a comma list (``None``: all of them)."""
    if names is None:
        return PARAMETERS
    known = {p.name: p for p in PARAMETERS}
    out = []
    for name in (n.strip() for n in names.split(",") if n.strip()):
        if name not in known:
            raise ConfigError(f"--params: unknown parameter {name!r}; known: {', '.join(known)}")
        out.append(known[name])
    if not out:
        raise ConfigError("--params: name at least one parameter, e.g. nhc,mag")
    return tuple(out)


def config_at(cfg: SmootherConfig, log_scales: Mapping[str, float]) -> SmootherConfig:
    """``cfg`` with every parameter's values multiplied by ``exp(log_scales[name])``
    (scales of parameters sharing a key multiply)."""
    factor: dict[str, float] = {}
    for name, x in log_scales.items():
        for dotted in BY_NAME[name].keys:
            factor[dotted] = factor.get(dotted, 1.0) * math.exp(x)
    return scaled_values(cfg, factor)


def tuned_values(cfg: SmootherConfig, log_scales: Mapping[str, float]) -> dict[str, float]:
    """The dotted key → value of every config value the parameters touch, at ``log_scales``."""
    at = config_at(cfg, log_scales)
    return {k: config_value(at, k) for name in log_scales for k in BY_NAME[name].keys}
