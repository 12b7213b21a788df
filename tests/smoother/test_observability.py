"""Observability: what a drive cannot determine is said, with its correlations."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.factors.residuals import CALIB
from gnss_ins.sim.simulate import as_read, simulate
from gnss_ins.smoother.drive import (
    OBSERVABILITY_LIMIT,
    PRIOR_IS_THE_SPECIFICATION,
    calibration_correlations,
    observability,
    observability_warnings,
    smooth_recording,
)
from tests.smoother.test_smoother import SIM_CFG


def test_a_level_city_drive_cannot_see_the_antenna_height() -> None:
    r = simulate(resolve_sim_config("city", duration_s=300.0, seed=4))
    # every accelerometer-scale axis at a 2 % prior, so what the drive itself sees shows (the
    # shipped x, y prior, 0.2 %, is the sensor's class: tighter than a drive sees them)
    imu = dataclasses.replace(SIM_CFG.imu, accel_scale_prior_sigma=(0.02, 0.02, 0.02))
    cfg = dataclasses.replace(SIM_CFG, imu=imu)
    pb, sol, _, _ = smooth_recording(as_read(r), cfg)
    obs = observability(pb, sol, cfg)
    # everything is estimated with the sim config but the pitch centre (held at the rear
    # axle unless nhc.estimate_pitch_centre)
    assert set(obs) == set(CALIB) - {"pitch_centre_m"}
    # Only p_z + l_z shows on level roads: the marginal is the prior's (measured 0.97).
    assert obs["arm_z_m"] == pytest.approx(1.0, abs=0.05)
    # The soft iron's scale is held by its prior: its shape is well determined (0.04-0.05).
    for name in ("soft_iron_dxx", "soft_iron_dyy", "soft_iron_dxy"):
        assert obs[name] < 0.2
    # The accelerometer's scale: x and y show in speed changes and turns (measured 0.18,
    # 0.20); z hardly (0.70): f_z ≈ g throughout, so b_z and s_z·g trade.
    assert obs["accel_scale_x"] < 0.3 and obs["accel_scale_y"] < 0.3
    assert 0.5 < obs["accel_scale_z"] < 0.9
    warned = [k for k, v in obs.items() if v is not None and v > OBSERVABILITY_LIMIT]
    texts = observability_warnings(pb, sol, obs)
    assert "arm_z_m" in warned and "accel_scale_z" in warned
    # an unknown whose prior is the sensor's specification is not warned about
    assert len(texts) == len([k for k in warned if k not in PRIOR_IS_THE_SPECIFICATION])
    assert any(t.startswith("antenna arm z") and "gnss.arm_prior_m[2]" in t for t in texts)
    assert not any(t.startswith("accelerometer scale") for t in texts)
    corr = {(c["a"], c["b"]): c["r"] for c in calibration_correlations(sol)}
    assert corr[("soft_iron_dxx", "soft_iron_dyy")] < -0.9  # the scale prior ties them (−0.97)
    assert -1.0 <= corr[("arm_z_m", "p_z_m")] < -0.3  # they trade (measured −0.52)
    assert abs(corr[("arm_x_m", "latency_s")]) <= 1.0
    # Without marginals nothing is claimed.
    sol.sigma_calib = None
    assert observability_warnings(pb, sol, observability(pb, sol, SIM_CFG)) == []
    assert np.isfinite(pb.calib_prior_sigma).all()
