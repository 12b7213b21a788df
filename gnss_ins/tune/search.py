"""The search over the log-scales (:mod:`gnss_ins.tune.space`), given a scoring function.

Two phases, both with a run count fixed before the first run (:func:`run_count`):

1. **Profiles**: from the start point (all log-scales 0), each parameter alone on the grid
   :data:`GRID` (scales ¼, ½, 2, 4), the others at 0 — ``1 + P·(len(GRID) − 1)`` runs,
   independent, so the engine runs them in parallel. They are the report's "metric along
   each parameter"; the best of them is the refinement's start. (Combining every
   profile's best value instead was measured worse on drive1: 1.35 m against 0.79 m for
   the best single change — the parameters interact.)
2. **Refinement**: :func:`scipy.optimize.minimize` (Powell's derivative-free method,
   bounded, ``xtol`` 0.1 in log-scale ≈ 10 %) from that start, stopped after
   ``refine_runs`` evaluations. The score is a median of withheld-fix errors, piecewise
   constant in the parameters: a derivative-free line search suits it; repeated points are
   answered from a cache and cost no run.

The chosen point is the best point evaluated in either phase.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from gnss_ins.tune.space import Parameter

Point = dict[str, float]
Evaluate = Callable[[Sequence[Mapping[str, float]]], list[float]]
GRID = (-math.log(4.0), -math.log(2.0), math.log(2.0), math.log(4.0))
REFINE_RUNS = 20
XTOL = 0.1


@dataclass(frozen=True)
class Trial:
    point: Point
    score: float
    phase: str  # start | profile | refine


@dataclass
class SearchResult:
    best: Point
    best_score: float
    trials: list[Trial] = field(default_factory=list)

    def profile(self, name: str) -> list[tuple[float, float]]:
        """(log-scale, score) of ``name``'s profile, the start point included, sorted."""
        rows = [
            (t.point.get(name, 0.0), t.score)
            for t in self.trials
            if t.phase == "start" or (t.phase == "profile" and set(t.point) == {name})
        ]
        return sorted(rows)

    @property
    def runs(self) -> int:
        return len(self.trials)


def run_count(n_params: int, refine_runs: int = REFINE_RUNS, grid: Sequence[float] = GRID) -> int:
    """The most runs :func:`search` makes (the start, the profiles, the refinement)."""
    return 1 + n_params * len(grid) + refine_runs


class _BudgetSpentError(Exception):
    """The refinement has used its runs."""


def _key(point: Mapping[str, float]) -> tuple[tuple[str, float], ...]:
    return tuple(sorted((k, round(v, 6)) for k, v in point.items() if round(v, 6) != 0.0))


def search(
    params: Sequence[Parameter],
    evaluate: Evaluate,
    refine_runs: int = REFINE_RUNS,
    grid: Sequence[float] = GRID,
) -> SearchResult:
    """Minimise ``evaluate`` (a batch of points → their scores; lower is better) over the
    log-scales of ``params`` (module docstring). Non-finite scores count as +∞."""

    def clean(v: float) -> float:
        return float(v) if math.isfinite(v) else math.inf

    result = SearchResult({}, math.inf)
    cache: dict[tuple[tuple[str, float], ...], float] = {}

    def record(points: Sequence[Point], phases: Sequence[str]) -> list[float]:
        todo = [(p, ph) for p, ph in zip(points, phases, strict=True) if _key(p) not in cache]
        scores = evaluate([p for p, _ in todo]) if todo else []
        for (p, ph), s in zip(todo, scores, strict=True):
            cache[_key(p)] = clean(s)
            result.trials.append(Trial(dict(p), cache[_key(p)], ph))
            if cache[_key(p)] < result.best_score:
                result.best, result.best_score = dict(p), cache[_key(p)]
        return [cache[_key(p)] for p in points]

    names = [p.name for p in params]
    profile_points = [{p.name: float(x)} for p in params for x in grid]
    phases = ["start"] + ["profile"] * len(profile_points)
    record([dict.fromkeys(names, 0.0), *profile_points], phases)  # one parallel batch
    x0 = [result.best.get(n, 0.0) for n in names]  # the best point so far

    used = 0

    def objective(x: np.ndarray) -> float:
        nonlocal used
        point = {n: float(v) for n, v in zip(names, x, strict=True)}
        if _key(point) not in cache:
            if used >= refine_runs:
                raise _BudgetSpentError
            used += 1
        return record([point], ["refine"])[0]

    bounds = [(p.low, p.high) for p in params]
    with contextlib.suppress(_BudgetSpentError):
        minimize(
            objective,
            np.array(x0),
            method="Powell",
            bounds=bounds,
            options={"xtol": XTOL, "ftol": 1e-3, "maxfev": 10 * refine_runs + 10},
        )
    return result
