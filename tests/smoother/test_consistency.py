"""The smoother's σ is honest on simulated drives: RMS(error/σ) near 1, calibration in 3σ.

Four 10-min city drives (seeds 1-4), ``configs/smoother-sim.toml``, no calibration file. The
simulator's IMU scale-factor and axis errors are off: the smoother has no states for them
(with them the hard iron's z reaches 5.6 on seed 2: ``benchmarks/smoother_consistency.py
--imu-errors``). RMS(e/σ) is pooled over the seeds: the GNSS error wanders with a 60 s
correlation time, so one drive holds only a handful of independent position errors.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from gnss_ins.factors.residuals import CALIB
from gnss_ins.smoother.consistency import pooled, simulated_consistency
from tests.smoother.test_smoother import SIM_CFG

SEEDS = (1, 2, 3, 4)
CONSISTENT = (0.7, 1.4)  # RMS(e/σ) of a consistent estimator, with the seeds' scatter
# measured (seeds 1-4): horizontal 1.05, heading 0.99; worst calibration |z| 2.5 (arm y)


@pytest.fixture(scope="module")
def runs(
    tmp_path_factory: pytest.TempPathFactory,
) -> list[tuple[dict[str, float], dict[str, float]]]:
    """The four drives' consistency, computed once for both xdist workers."""
    from tests.once import computed_once

    def compute() -> list[tuple[dict[str, float], dict[str, float]]]:
        return [simulated_consistency(seed, 10.0, SIM_CFG) for seed in SEEDS]

    return computed_once(tmp_path_factory, "consistency-city-10min-seeds-1-4", compute)


def test_position_and_heading_sigma_are_honest(runs: list[Any]) -> None:
    horizontal = pooled([s[k] for s, _ in runs for k in ("east_nees", "north_nees")])
    heading = pooled([s["heading_nees"] for s, _ in runs])
    lo, hi = CONSISTENT
    assert lo < horizontal < hi
    assert lo < heading < hi


def test_calibration_errors_are_within_three_sigma(runs: list[Any]) -> None:
    for name in CALIB:
        inside = np.mean([abs(z[name]) <= 3.0 for _, z in runs])
        assert inside >= 0.95, (name, [round(z[name], 1) for _, z in runs])
