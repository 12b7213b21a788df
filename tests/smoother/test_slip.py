"""The rear axle's slip: estimated beside x_c where turns are taken at different speeds, and
said to be undetermined where they are not.

Drives: 10-min city loops (seed 2) with every turn at a speed drawn between 3 and 7 m/s
(``scenario.city.turn_speed_max_mps``), with and without 0.03 s of rear-axle slip, smoothed
with ``configs/smoother-sim.toml``; and the stock city scenario, whose turns are all at
4.5 m/s. Measured (this seed): slip 0.03 s: x_c −1.0 cm (σ 3.9), k 25.2 ms (σ 6.4), and
−16.2 cm with k held at 0 (the model before the slip); slip 0: x_c +0.9 cm, k −1.6 ms,
+1.9 cm with k held at 0; one turn speed: σ_k / prior σ 0.90, ρ(x_c, k) 0.993.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.factors.residuals import CALIB, N_CALIB, SLIP, XC
from gnss_ins.recording import Recording
from gnss_ins.sim.simulate import SimResult, as_read, simulate
from gnss_ins.smoother.drive import (
    OBSERVABILITY_LIMIT,
    calibration_correlations,
    calibration_warnings,
    observability,
    observability_warnings,
    smooth_recording,
)
from tests.smoother.test_smoother import SIM_CFG

SLIP_S = 0.03
X_C_TOL_M = 0.02  # the target; measured 1.0 cm with slip, 0.9 cm without
K_TOL_S = 0.012  # measured 4.8 ms off (σ 6.4 ms)
K_Z_MAX = 2.0  # |k − truth| / σ; measured 0.75 and 0.24
# x_c with k estimated vs held at 0 on a drive without slip: measured 0.94 cm. Not a bound
# the model can promise: with k free x_c's σ is 3.9 cm (0.8 with k held), so the two
# estimates may differ by a few cm on another seed, each within its σ of the truth.
SAME_X_C_M = 0.015


def _drive(slip_s: float, varied_turns: bool) -> tuple[SimResult, Recording]:
    cfg = resolve_sim_config("city", duration_s=600.0, seed=2)
    vehicle = dataclasses.replace(cfg.vehicle, rear_slip_s=slip_s)
    city = cfg.scenario.city
    if varied_turns:
        city = dataclasses.replace(city, turn_speed_mps=3.0, turn_speed_max_mps=7.0)
    scenario = dataclasses.replace(cfg.scenario, city=city)
    r = simulate(dataclasses.replace(cfg, vehicle=vehicle, scenario=scenario))
    return r, as_read(r)


def _without_slip(cfg: SmootherConfig) -> SmootherConfig:
    """The model before the slip: k held at 0 by its prior."""
    return dataclasses.replace(cfg, nhc=dataclasses.replace(cfg.nhc, rear_slip_prior_sigma_s=1e-6))


def test_the_rear_axle_slip_is_estimated_and_x_c_comes_back() -> None:
    r, rec = _drive(SLIP_S, varied_turns=True)
    assert r.params["rear_slip_s"] == SLIP_S
    _, sol, _, _ = smooth_recording(rec, SIM_CFG)
    assert sol.sigma_calib is not None
    k, sk = sol.calib[SLIP], sol.sigma_calib[SLIP]
    assert sol.calib[XC] == pytest.approx(r.params["x_c_m"], abs=X_C_TOL_M)
    assert k == pytest.approx(SLIP_S, abs=K_TOL_S)
    assert abs(k - SLIP_S) < K_Z_MAX * sk
    assert sk < 0.4 * SIM_CFG.nhc.rear_slip_prior_sigma_s  # the drive, not the prior (0.32)
    # Without k the slip is an x_c short by about k × the turns' speed (measured −16 cm).
    _, sol0, _, _ = smooth_recording(rec, _without_slip(SIM_CFG))
    assert sol0.calib[XC] < r.params["x_c_m"] - 0.05


def test_without_slip_k_is_nil_and_x_c_is_as_before() -> None:
    r, rec = _drive(0.0, varied_turns=True)
    _, sol, _, _ = smooth_recording(rec, SIM_CFG)
    assert sol.sigma_calib is not None
    assert abs(sol.calib[SLIP]) < K_Z_MAX * sol.sigma_calib[SLIP]
    assert sol.calib[XC] == pytest.approx(r.params["x_c_m"], abs=X_C_TOL_M)
    _, sol0, _, _ = smooth_recording(rec, _without_slip(SIM_CFG))
    assert sol.calib[XC] == pytest.approx(sol0.calib[XC], abs=SAME_X_C_M)


def test_turns_at_one_speed_cannot_tell_the_slip_from_x_c() -> None:
    """Every turn at 4.5 m/s: only x_c − 4.5 s·k is seen. The slip's σ stays near its prior's
    (measured 0.90 of it), the warning says why, and x_c and k are correlated ~1 (0.993)."""
    _, rec = _drive(SLIP_S, varied_turns=False)
    pb, sol, _, _ = smooth_recording(rec, SIM_CFG)
    obs = observability(pb, sol, SIM_CFG)
    assert set(obs) == set(CALIB) - {"pitch_centre_m"}  # the pitch centre is held
    ratio = obs["rear_slip_s"]
    assert ratio is not None and ratio > OBSERVABILITY_LIMIT
    texts = observability_warnings(pb, sol, obs)
    assert any(t.startswith("rear-axle slip") and "different speeds" in t for t in texts)
    corr = {(c["a"], c["b"]): c["r"] for c in calibration_correlations(sol)}
    assert corr[("x_c_m", "rear_slip_s")] > 0.9
    # What is seen is still right: x_c − k × the turn speed (truth 0.30 − 0.135 m; measured
    # 1.3 cm off).
    seen = sol.calib[XC] - 4.5 * sol.calib[SLIP]
    assert seen == pytest.approx(0.30 - 4.5 * SLIP_S, abs=0.02)
    # A prior holds k, so its σ is a number, not "undetermined" (the VIF stays finite).
    assert sol.sigma_calib is not None and np.isfinite(sol.sigma_calib[SLIP])
    assert not any("rear_slip" in u for u in sol.undetermined)


@pytest.mark.parametrize(("k_s", "warned"), [(-0.065, True), (-0.02, False), (0.05, False)])
def test_a_slip_inward_of_the_turns_is_a_warning(k_s: float, warned: bool) -> None:
    """Tyres slide outward; drive1 gives k = −0.065 ± 0.015 s (inward): said, with what to do."""
    c, sigma = np.zeros(N_CALIB), np.full(N_CALIB, 0.015)
    c[XC], c[SLIP] = 0.7, k_s
    texts = calibration_warnings(c, sigma)
    inward = [t for t in texts if "inward" in t]
    assert bool(inward) == warned
    if warned:
        # in ms, as every warning, table and console line shows the slip (CALIB_LAYOUT)
        assert "(−65.0 ± 15.0 ms)" in inward[0].replace("-", "−")
        assert "rear_slip_prior_sigma_s" in inward[0]
