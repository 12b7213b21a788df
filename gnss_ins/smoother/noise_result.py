"""What ``--noise auto`` found (:mod:`gnss_ins.smoother.noise_auto`), as records the solve's
:class:`~gnss_ins.smoother.solve.Solution` carries: per group its scale step, the
Gauss-Markov chain's σ and τ step, and the rounds' outcome. Kept apart from the estimation,
which runs solves: the solve's result type needs these, not the other way round.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from gnss_ins.smoother.rows import Point


@dataclass(frozen=True)
class GroupScale:
    """The estimate for one factor group in one round."""

    group: str
    n: int  # rows of the group
    redundancy: float  # r_g = n − tr H_gg
    rho: float  # lag-1 correlation of the errors (per sample), ρ̂
    tau_samples: float  # τ = (1 + ρ̂)/(1 − ρ̂)
    n_effective: float  # r_g / τ
    rms_whitened: float  # √(c₀ / n) at the σ of the solve
    scale: float  # the step √(s² τ), 1 when undetermined
    scale_white: float  # √(c₀ / r_g): the classic variance component, no correlation
    relative_se: float  # of the scale: √(1 / (2 n_eff))
    own_share: float  # of the residuals' lag-0 sum expected from the group's own errors
    note: str = ""  # undetermined, in words
    determined: bool = True  # False: too few effective samples, the scale kept at 1

    def to_dict(self) -> dict[str, float | int | str]:
        return {
            "scale_step": self.scale,
            "scale_without_correlation": self.scale_white,
            "n": self.n,
            "redundancy": self.redundancy,
            "error_lag1_correlation": self.rho,
            "tau_samples": self.tau_samples,
            "n_effective": self.n_effective,
            "rms_whitened": self.rms_whitened,
            "relative_standard_error": self.relative_se,
            "own_share": self.own_share,
            "note": self.note,
            "scale_determined": self.determined,
        }


@dataclass(frozen=True)
class ChainFit:
    """One round's Newton step on the chain's likelihood (:func:`estimate_chain`): the σ
    step and τ̂, their standard errors at the solve, and whether τ was determined."""

    scale: float  # the σ step (relative to the solve's σ)
    tau_s: float  # τ̂ (the solve's when undetermined)
    tau_solved_s: float  # τ of the solve
    scale_relative_se: float  # from the likelihood's curvature at the solve (nan: none)
    tau_relative_se: float
    correlation: float  # of the two (in log); near ±1: only σ²/τ is seen
    correlation_times: float  # the drive's duration / τ̂: how many independent stretches
    tau_determined: bool = True
    bound: str = ""  # "min" or "max" when τ̂ is at a bound

    def to_dict(self) -> dict[str, float | str | bool]:
        return {
            "tau_s": self.tau_s,
            "tau_solved_s": self.tau_solved_s,
            "scale_step": self.scale,
            "scale_relative_standard_error": self.scale_relative_se,
            "tau_relative_standard_error": self.tau_relative_se,
            "scale_tau_correlation": self.correlation,
            "correlation_times": self.correlation_times,
            "tau_determined": self.tau_determined,
            "bound": self.bound,
        }


@dataclass(frozen=True)
class AutoNoise:
    """The outcome of :func:`gnss_ins.smoother.noise_auto.estimate_in_rounds`: total scales
    (relative to the starting σ), each round's, and the last round's estimate per group;
    with the GNSS error modelled, the Gauss-Markov correlation time and its last step."""

    scales: dict[str, float]
    groups: dict[str, GroupScale]
    rounds: int
    settled: bool
    history: list[dict[str, float]]  # the scales (and TAU_KEY: τ) after each round
    notes: dict[str, str]  # clipped scales, τ at a bound, in words
    last_point: Point | None = None  # the last round's solution (the final solve starts there)
    correlation_time_s: float | None = None  # the Gauss-Markov τ to solve with
    correlation: ChainFit | None = None  # the last round's σ and τ step of the chain
    last_fixes: NDArray[np.bool_] | None = None  # the fixes the last round used

    def to_dict(self) -> dict[str, object]:
        return {
            "scales": self.scales,
            "correlation_time_s": self.correlation_time_s,
            "correlation_time": None if self.correlation is None else self.correlation.to_dict(),
            "rounds": self.rounds,
            "settled": self.settled,
            "history": self.history,
            "groups": {g: gs.to_dict() for g, gs in self.groups.items()},
            "notes": self.notes,
        }
