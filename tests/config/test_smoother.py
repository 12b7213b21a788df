"""configs/smoother.toml is the built-in defaults; the simulator's file differs only in noise."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gnss_ins.config.smoother import SmootherConfig, load_smoother_config
from gnss_ins.errors import ConfigError
from gnss_ins.factors.problem import _state_times

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_smoother_toml_is_the_defaults() -> None:
    assert load_smoother_config(CONFIGS / "smoother.toml") == SmootherConfig()


def test_sim_toml_changes_only_noise_levels() -> None:
    """The simulator's σ, used as written (the shipped default rescales them: auto)."""
    sim = load_smoother_config(CONFIGS / "smoother-sim.toml")
    default = SmootherConfig()
    assert default.noise.mode == "auto" and sim.noise.mode == "config"
    assert sim.noise == dataclasses.replace(default.noise, mode="config")
    same = dataclasses.replace(sim, imu=default.imu, mag=default.mag, nhc=default.nhc)
    assert dataclasses.replace(same, noise=default.noise) == default
    assert sim.imu.accel_noise_density_mps2_rthz < default.imu.accel_noise_density_mps2_rthz
    assert sim.mag.sigma_deg < default.mag.sigma_deg
    same_sigma = dataclasses.replace(
        sim.nhc,
        sigma_lateral_mps=default.nhc.sigma_lateral_mps,
        sigma_vertical_mps=default.nhc.sigma_vertical_mps,
    )
    assert same_sigma == default.nhc


def test_unknown_key_names_file_and_key(tmp_path: Path) -> None:
    bad = tmp_path / "s.toml"
    bad.write_text("[zupt]\nsigma = 0.1\n")
    with pytest.raises(ConfigError, match=r"s\.toml.*zupt\.sigma"):
        load_smoother_config(bad)


@pytest.mark.parametrize("rate_hz", [0.5, 1.0, 2.0])
def test_state_times_hold_every_fix_and_fill_gaps(rate_hz: float) -> None:
    rng = np.random.default_rng(int(rate_hz * 10))
    fixes = np.sort(np.concatenate([rng.uniform(0, 40, 30), rng.uniform(70, 100, 25)]))
    t = _state_times(fixes, 100.0, rate_hz)
    assert np.isin(fixes, t).all()
    filler = t[~np.isin(t, fixes)]
    gap = 1.0 / rate_hz
    # No filler state within 0.6 steps of a fix; no hole as long as two steps.
    assert np.min(np.abs(filler[:, None] - fixes[None, :])) >= 0.6 * gap
    assert np.max(np.diff(t)) < 2.0 * gap
    assert t[0] == pytest.approx(0.0, abs=0.6 * gap) and t[-1] <= 100.0


def test_calibration_warnings_flag_implausible_and_unobserved_values() -> None:
    from gnss_ins.factors.residuals import ARM, LATENCY, MOUNT_YAW, N_CALIB, XC
    from gnss_ins.smoother.drive import calibration_warnings

    c = np.zeros(N_CALIB)
    c[ARM] = [0.3, 0.0, 0.5]
    c[LATENCY], c[XC] = 0.3, 0.9
    sigma = np.full(N_CALIB, 0.01)
    assert calibration_warnings(c, sigma) == []
    bad = c.copy()
    bad[ARM.start], bad[LATENCY], bad[XC], bad[MOUNT_YAW] = -10.0, -0.8, -2.0, np.radians(51.0)
    text = " ".join(calibration_warnings(bad, sigma))
    for part in ("x_c -2.00", "latency -0.80", "10.0 m from the IMU", "yaw 51.0°"):
        assert part in text
    loose = sigma.copy()
    loose[XC] = 0.4
    assert any("poorly observed" in w for w in calibration_warnings(c, loose))
