"""The accelerometer's scale: recovered on a simulated drive with a 2 % z scale error, ≈ 0
without one, and the prior rule's warnings (:mod:`gnss_ins.smoother.prior_check`).

One 5-min city drive (seed 1, ``configs/smoother-sim.toml``, the simulator's drawn scale
and axis errors on) with a fixed z scale error of +2 % (f_m,z = 1.02 f_z: the true
s_z = 1/1.02 − 1 = −1.96 %), and the same drive without any IMU scale or axis error.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.factors.residuals import ACCEL_SCALE
from gnss_ins.runs.smooth import run_smooth
from gnss_ins.sim.simulate import SimResult, as_read, simulate
from gnss_ins.smoother.consistency import calibration_truth, without_imu_errors
from gnss_ins.smoother.drive import _estimated, smooth_recording
from gnss_ins.smoother.noise_result import AutoNoise, GroupScale
from gnss_ins.smoother.prior_check import (
    noise_scale_prior_warnings,
    prior_warning,
    prior_warnings,
)
from tests.smoother.test_smoother import SIM_CFG

SIM_TOML = Path(__file__).resolve().parents[2] / "configs" / "smoother-sim.toml"
SCALE_Z = 0.02
SZ = ACCEL_SCALE.start + 2


def _drive(scale_z: float, imu_errors: bool) -> SimResult:
    cfg = resolve_sim_config("city", duration_s=300.0, seed=1)
    cfg = cfg if imu_errors else without_imu_errors(cfg)
    imu = dataclasses.replace(cfg.imu, accel_scale_error=(0.0, 0.0, scale_z))
    return simulate(dataclasses.replace(cfg, imu=imu))


def _with_imu(cfg: SmootherConfig, **changes: object) -> SmootherConfig:
    return dataclasses.replace(cfg, imu=dataclasses.replace(cfg.imu, **changes))


@pytest.fixture(scope="module")
def scaled() -> SimResult:
    return _drive(SCALE_Z, imu_errors=True)


@pytest.fixture(scope="module")
def scaled_solved(scaled: SimResult) -> tuple[Any, Any, np.ndarray]:
    # every axis at a 2 % prior, so what the drive itself determines shows (the shipped
    # x, y prior is 0.2 %, tighter than the drive sees them)
    cfg = _with_imu(SIM_CFG, accel_scale_prior_sigma=(0.02,) * 3)
    pb, sol, _, _ = smooth_recording(as_read(scaled), cfg)
    return pb, sol, calibration_truth(pb, sol, scaled.truth, scaled.params)


def test_the_simulator_sets_a_fixed_scale_error(scaled: SimResult) -> None:
    K = np.array(scaled.params["imu_errors"]["accel_K"])
    assert K[2, 2] == pytest.approx(1.02, abs=5e-3)  # + the drawn σ 0.1 %
    clean = _drive(SCALE_Z, imu_errors=False)
    assert np.array(clean.params["imu_errors"]["accel_K"])[2, 2] == 1.02


def test_a_z_scale_error_is_estimated_and_the_z_bias_no_longer_absorbs_it(
    scaled: SimResult, scaled_solved: tuple[Any, Any, np.ndarray]
) -> None:
    """On a car f_z ≈ g throughout: the z scale and the z bias are seen mostly as their sum
    b_z − s_z·g (the effective bias, well determined); the drive's small changes of f_z
    separate them a little (σ of s_z 70 % of the prior's 2 %). x and y are determined (σ
    about a fifth of the prior's). Measured: s_z −1.55 ± 1.41 % (true −1.98 %, 0.3σ);
    s_x, s_y off by 0.4σ, 0.3σ with σ 0.37 %, 0.41 %; the drive-mean z bias 0.043 m/s² off
    (0.198 with the scale held at zero); the effective bias 1.1e-3 m/s² off."""
    pb, sol, truth = scaled_solved
    s, sig = sol.calib[ACCEL_SCALE], sol.sigma_calib[ACCEL_SCALE]
    prior = pb.calib_prior_sigma[ACCEL_SCALE]
    assert truth[SZ] == pytest.approx(-0.0196, abs=1e-3)
    assert abs(s[2] - truth[SZ]) < 1.0 * sig[2]  # consistent
    assert s[2] < -0.01  # most of the error goes to the scale
    assert sig[2] < 0.75 * prior[2]  # the drive adds to the prior
    assert np.all(np.abs(s[:2] - truth[ACCEL_SCALE][:2]) < 1.0 * sig[:2])
    assert np.all(sig[:2] < 0.25 * prior[:2])  # x, y: determined by the drive
    g = float(scaled.params["gravity_mps2"])
    b_true = float(scaled.params["imu_bias"]["accel_mean_mps2"][2])
    b_est = float(sol.bias[:, 2].mean())
    assert abs(b_est - b_true) < 0.06
    assert abs((b_est - s[2] * g) - (b_true - truth[SZ] * g)) < 2e-3


def test_without_a_scale_error_the_scale_is_zero_within_sigma() -> None:
    """Measured: 0.48σ, 0.46σ, 0.39σ (x, y, z); no warning by the prior rule."""
    pb, sol, _, _ = smooth_recording(as_read(_drive(0.0, imu_errors=False)), SIM_CFG)
    s, sig = sol.calib[ACCEL_SCALE], sol.sigma_calib[ACCEL_SCALE]
    assert np.all(np.abs(s) < 1.0 * sig), (s, sig)
    assert prior_warnings(pb, sol, SIM_CFG, _estimated(pb, SIM_CFG)) == []


def test_a_prior_far_from_the_truth_is_warned(scaled: SimResult) -> None:
    """The scale held at zero and a z bias prior of 0.05 m/s²: the z bias takes the scale's
    0.19 m/s² (measured 0.188 at its farthest, 3.8 prior σ); the warning names it, its
    value and its prior σ."""
    cfg = _with_imu(SIM_CFG, accel_scale_prior_sigma=(1e-8,) * 3, accel_bias_prior_mps2=0.05)
    pb, sol, _, _ = smooth_recording(as_read(scaled), cfg)
    warnings = prior_warnings(pb, sol, cfg, _estimated(pb, cfg))
    z = [w for w in warnings if w.startswith("accelerometer bias z")]
    assert len(z) == 1, warnings
    assert "prior σ" in z[0] and "σ 0.05 m/s²" in z[0]


def test_defaults_on_a_clean_drive_warn_nothing_by_the_prior_rule(
    scaled_solved: tuple[Any, Any, np.ndarray],
) -> None:
    pb, sol, _ = scaled_solved
    assert prior_warnings(pb, sol, SIM_CFG, _estimated(pb, SIM_CFG)) == []


def test_the_rule() -> None:
    assert prior_warning("x_c", 0.25, 0.0, 0.1, "m") is not None
    assert prior_warning("x_c", 0.19, 0.0, 0.1, "m") is None
    assert prior_warning("x_c", -0.25, 0.0, 0.1, "m") is not None
    text = prior_warning("accelerometer scale error z", -4.5, 0.0, 2.0, "%")
    assert text is not None and text.startswith("accelerometer scale error z -4.5%")
    assert "σ 2%" in text
    # bounded, no prior σ: within 0.5σ of a bound (or past it)
    assert prior_warning("s", 2.26, 0.0, None, bounds=(-2.3, 2.3), sigma=0.1) is not None
    assert prior_warning("s", 2.2, 0.0, None, bounds=(-2.3, 2.3), sigma=0.1) is None
    assert prior_warning("s", -2.4, 0.0, None, bounds=(-2.3, 2.3), sigma=0.01) is not None
    assert prior_warning("s", 2.2, 0.0, None, bounds=(-2.3, 2.3), sigma=None) is None


def test_the_summary_and_the_report_carry_the_scale(tmp_path: Path) -> None:
    r = _drive(SCALE_Z, imu_errors=True)
    cut = dataclasses.replace(r.cfg, scenario=dataclasses.replace(r.cfg.scenario, duration_s=120.0))
    res = run_smooth(as_read(simulate(cut)), tmp_path / "out", config=SIM_TOML, baseline=False)
    s = res.summary
    assert len(s["accel_scale"]) == 3 and len(s["accel_scale_sigma"]) == 3
    assert set(s["calibration_observability"]) >= {"accel_scale_x", "accel_scale_z"}
    assert res.out_dir is not None
    html = (res.out_dir / "report.html").read_text()
    assert "accelerometer scale error z" in html
    line = next(x for x in res.text().splitlines() if "accelerometer scale error (x, y, z)" in x)
    assert f"{100 * s['accel_scale'][2]:.2f} ±" in line and "mean bias" in line


def test_noise_scales_near_their_clip_are_warned_by_the_same_rule() -> None:
    """Noise auto's scales are bounded to ×0.1..×10 (no prior σ): warned within 0.5σ (their
    relative standard error, in log scale) of a bound; a clipped one is said by its note."""

    def group(g: str, se: float) -> GroupScale:
        return GroupScale(g, 100, 50.0, 0.1, 1.2, 40.0, 1.0, 1.0, 1.0, se, 1.0)

    auto = AutoNoise(
        {"imu": 9.5, "nhc": 3.0, "gnss": 0.1},
        {"imu": group("imu", 0.2), "nhc": group("nhc", 0.2), "gnss": group("gnss", 0.2)},
        3,
        True,
        [],
        {"gnss": "the data ask for ×0.05 of the starting σ, clipped to ×0.1"},
    )
    w = noise_scale_prior_warnings(auto)
    assert len(w) == 1 and w[0].startswith("noise auto, imu") and "upper bound" in w[0], w
    assert noise_scale_prior_warnings(None) == []
