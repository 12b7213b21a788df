"""The pitch centre (``nhc.estimate_pitch_centre``): the vertical row pivots about its own
point, so x_c is the lateral row's alone and does not move with how the vertical row is
weighted.

Drive: a 5-min city loop (seed 4) of a long car (x_c 1.2 m), turns at 3-7 m/s, smoothed with
``configs/smoother-sim.toml`` at the vertical row's σ (0.03 m/s) and ten times it. Measured:
held at the rear axle, x_c 1.2176 → 1.2440 m (the row's ω_y·x_c, where the simulator's pitch
rate is vibration with no vertical motion behind it, pulls x_c towards 0 the harder the
tighter the row); estimated, 1.2413 → 1.2440 m (σ 5.3 cm), the pitch centre 1.21 ± 0.37 m:
the IMU's vertical velocity does not follow that pitch rate.
"""

from __future__ import annotations

import dataclasses

import pytest

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.factors.residuals import PITCH_CENTRE, XC
from gnss_ins.recording import Recording
from gnss_ins.sim.simulate import as_read, simulate
from gnss_ins.smoother.drive import smooth_recording
from tests.smoother.test_smoother import SIM_CFG

X_C_M = 1.2
HELD_MOVES_M = 0.015  # x_c held: moves 2.6 cm with the vertical row's σ ×10
ESTIMATED_MOVES_M = 0.005  # estimated: 0.27 cm
X_C_TOL_M = 0.08  # 1.5 σ (5.3 cm); measured 4.1 and 4.4 cm


@pytest.fixture(scope="module")
def long_car() -> Recording:
    cfg = resolve_sim_config("city", duration_s=300.0, seed=4)
    city = dataclasses.replace(cfg.scenario.city, turn_speed_mps=3.0, turn_speed_max_mps=7.0)
    return as_read(
        simulate(
            dataclasses.replace(
                cfg,
                vehicle=dataclasses.replace(cfg.vehicle, x_c_m=X_C_M),
                scenario=dataclasses.replace(cfg.scenario, city=city),
            )
        )
    )


def _x_c(rec: Recording, estimate: bool, vertical_factor: float) -> tuple[float, float, float]:
    nhc = dataclasses.replace(
        SIM_CFG.nhc,
        estimate_pitch_centre=estimate,
        sigma_vertical_mps=SIM_CFG.nhc.sigma_vertical_mps * vertical_factor,
    )
    _, sol, _, _ = smooth_recording(rec, dataclasses.replace(SIM_CFG, nhc=nhc))
    assert sol.sigma_calib is not None
    return float(sol.calib[XC]), float(sol.calib[PITCH_CENTRE]), float(sol.sigma_calib[XC])


def test_x_c_is_the_lateral_rows_once_the_pitch_centre_is_estimated(long_car: Recording) -> None:
    held = [_x_c(long_car, False, f) for f in (1.0, 10.0)]
    free = [_x_c(long_car, True, f) for f in (1.0, 10.0)]
    assert abs(held[1][0] - held[0][0]) > HELD_MOVES_M
    assert abs(free[1][0] - free[0][0]) < ESTIMATED_MOVES_M
    assert abs(held[0][1]) < 1e-6  # held at the prior's mean, the rear axle
    for x_c, _, sigma in free:
        assert abs(x_c - X_C_M) < X_C_TOL_M and sigma < 0.07
    # The simulator's IMU does not move vertically with its (vibration) pitch rate: the
    # vertical row puts the pivot at the IMU, d ≈ x_c.
    assert free[0][1] == pytest.approx(X_C_M, abs=0.4)
