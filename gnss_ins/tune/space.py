"""The tuned parameters: log-scales of the smoother's noise levels.

Every parameter multiplies a set of config values by ``exp(x)``; ``x = 0`` is the starting
config (the shipped defaults, or those with the ``[imu]`` section from ``gnss-ins allan``).
Working in log-scales makes "half" and "double" equally far, keeps every σ positive and
lets the search (scipy) use one step size for all parameters.

The parameters are the parts of the noise groups (:mod:`gnss_ins.smoother.groups`: which
σ each multiplies; the README's table of the groups lists them) and the Gauss-Markov τ,
each within 1/10 .. 10.

``level`` (not searched: set after the search, see :mod:`gnss_ins.tune.run`) multiplies
every σ above except τ, and the rest factor's σ.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from gnss_ins.config.smoother import SmootherConfig, config_value, scaled_values
from gnss_ins.errors import ConfigError
from gnss_ins.smoother.groups import CORRELATION_TIME, NOISE_GROUPS

LOG_BOUND = math.log(10.0)


@dataclass(frozen=True)
class Parameter:
    name: str
    keys: tuple[str, ...]  # dotted config keys it multiplies
    low: float = -LOG_BOUND  # log-scale bounds
    high: float = LOG_BOUND


# One per part of each noise group (gnss_ins/smoother/groups.py), then the chain's τ.
PARAMETERS = (
    *(Parameter(part.name, part.keys) for g in NOISE_GROUPS for part in g.parts),
    Parameter(CORRELATION_TIME.name, CORRELATION_TIME.keys),
)
BY_NAME = {p.name: p for p in PARAMETERS}

# Every σ of the graph's factors: multiplied together they leave the estimate (nearly: the
# priors and the robust kernels' thresholds stay) and scale its σ (the ``level`` step).
LEVEL = Parameter(
    "level",
    (*(k for g in NOISE_GROUPS for k in g.keys), "zupt.sigma_mps"),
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
