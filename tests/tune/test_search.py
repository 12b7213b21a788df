"""The tune search on known objectives: the minimum found, the run count kept."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import pytest

from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.errors import ConfigError
from gnss_ins.tune.search import GRID, run_count, search
from gnss_ins.tune.space import BY_NAME, PARAMETERS, config_at, parameters, tuned_values

TARGET = {"nhc": math.log(0.4), "mag": math.log(2.5), "gnss_white": 0.0}


class Quadratic:
    """A bowl in the log-scales with its minimum at TARGET; records every batch."""

    def __init__(self) -> None:
        self.batches: list[int] = []

    def __call__(self, points: Sequence[Mapping[str, float]]) -> list[float]:
        self.batches.append(len(points))
        return [
            1.0 + sum((p.get(k, 0.0) - c) ** 2 * (1 + i) for i, (k, c) in enumerate(TARGET.items()))
            for p in points
        ]


def test_search_finds_the_minimum_within_the_run_count() -> None:
    params = parameters("nhc,mag,gnss_white")
    f = Quadratic()
    res = search(params, f, refine_runs=30)
    assert res.runs == sum(f.batches) <= run_count(3, 30)
    assert f.batches[0] == 1 + 3 * len(GRID)  # the profiles go to the engine as one batch
    for k, c in TARGET.items():
        assert res.best.get(k, 0.0) == pytest.approx(c, abs=0.1)
    assert res.best_score == pytest.approx(1.0, abs=0.01)


def test_profiles_are_the_metric_along_each_parameter() -> None:
    res = search(parameters("nhc,mag"), Quadratic(), refine_runs=5)
    prof = res.profile("nhc")
    assert [x for x, _ in prof] == sorted([0.0, *GRID])
    best_x = min(prof, key=lambda r: r[1])[0]
    assert best_x == pytest.approx(-math.log(2.0))  # ½ is the grid value nearest 0.4


def test_failed_runs_count_as_worst_and_the_budget_holds() -> None:
    def f(points: Sequence[Mapping[str, float]]) -> list[float]:
        return [
            float("nan") if p.get("nhc", 0.0) < -1.0 else abs(p.get("nhc", 0.0) + 0.5)
            for p in points
        ]

    res = search(parameters("nhc"), f, refine_runs=4)
    assert res.runs <= run_count(1, 4)
    assert all(t.score == math.inf for t in res.trials if t.point.get("nhc", 0.0) < -1.0)
    assert res.best["nhc"] == pytest.approx(-0.5, abs=0.15)


def test_config_at_multiplies_the_named_values() -> None:
    cfg = SmootherConfig()
    at = config_at(cfg, {"nhc": math.log(2.0), "gnss_gm_tau": math.log(0.5)})
    assert at.nhc.sigma_lateral_mps == pytest.approx(2 * cfg.nhc.sigma_lateral_mps)
    assert at.nhc.sigma_vertical_mps == pytest.approx(2 * cfg.nhc.sigma_vertical_mps)
    assert at.gnss.correlation_time_s == pytest.approx(30.0)
    assert at.gnss.sigma_h_m == cfg.gnss.sigma_h_m
    values = tuned_values(cfg, {"mag": 0.0})
    assert values == {
        "mag.sigma_deg": 5.0,
        "mag.sigma_deg_floor": 2.0,
        "mag.sigma_calibration_factor": 2.0,
    }


def test_every_parameter_names_real_keys() -> None:
    cfg = SmootherConfig()
    for p in PARAMETERS:
        assert tuned_values(cfg, {p.name: 0.0}).keys() == set(p.keys)
    assert parameters(None) == PARAMETERS
    assert parameters(" nhc , mag ") == (BY_NAME["nhc"], BY_NAME["mag"])


def test_unknown_parameter_is_refused() -> None:
    with pytest.raises(ConfigError, match="unknown parameter 'nhcc'; known: imu_white"):
        parameters("nhcc")
    with pytest.raises(ConfigError, match="at least one"):
        parameters(" , ")


def test_level_multiplies_every_sigma_but_tau() -> None:
    cfg = SmootherConfig()
    at = config_at(cfg, {"level": math.log(0.5), "nhc": math.log(4.0)})
    assert at.nhc.sigma_lateral_mps == pytest.approx(cfg.nhc.sigma_lateral_mps * 2.0)
    assert at.zupt.sigma_mps == pytest.approx(cfg.zupt.sigma_mps * 0.5)
    assert at.gnss.correlated_sigma_v_m == pytest.approx(cfg.gnss.correlated_sigma_v_m * 0.5)
    assert at.gnss.correlation_time_s == cfg.gnss.correlation_time_s
    with pytest.raises(ConfigError, match="unknown parameter 'level'"):
        parameters("level")  # set after the search, not searched
