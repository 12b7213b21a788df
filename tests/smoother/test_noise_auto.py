"""Noise scales from whitened residuals: white and AR(1) series with known σ and ρ."""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
import pytest

from gnss_ins.smoother.config import SmootherConfig
from gnss_ins.smoother.noise_auto import (
    MAX_ROUNDS,
    MIN_EFFECTIVE,
    SCALE_LIMIT,
    Residuals,
    autocorrelation,
    estimate_group,
    estimate_in_rounds,
    estimate_scales,
    integrated_time,
    scaled_config,
    settled,
)


def ar1(n: int, rho: float, sigma: float, seed: int) -> np.ndarray:
    """A stationary AR(1) series with marginal std ``sigma`` and lag-1 correlation ``rho``."""
    rng = np.random.default_rng(seed)
    e = rng.normal(0.0, sigma * np.sqrt(1.0 - rho**2), n)
    x = np.empty(n)
    x[0] = rng.normal(0.0, sigma)
    for k in range(1, n):
        x[k] = rho * x[k - 1] + e[k]
    return x


def test_autocorrelation_of_ar1() -> None:
    rho = autocorrelation(ar1(20000, 0.6, 1.0, 1))
    assert rho[0] == pytest.approx(1.0)
    assert rho[1] == pytest.approx(0.6, abs=0.02)
    assert rho[2] == pytest.approx(0.36, abs=0.03)


@pytest.mark.parametrize("rho", [0.0, 0.3, 0.6, 0.8])
def test_integrated_time_of_ar1(rho: float) -> None:
    # τ = (1 + ρ) / (1 − ρ) for AR(1)
    expected = (1 + rho) / (1 - rho)
    taus = [integrated_time(ar1(20000, rho, 1.0, seed)) for seed in range(3)]
    assert np.mean(taus) == pytest.approx(expected, rel=0.1)


def test_white_residuals_give_their_sigma_and_full_sample() -> None:
    rng = np.random.default_rng(4)
    series = [rng.normal(0, 2.0, 5000), rng.normal(0, 2.0, 5000)]
    g = estimate_group("gnss", series)
    assert g.scale == pytest.approx(2.0, rel=0.03)
    assert g.n == 10000
    assert g.n_effective == pytest.approx(10000, rel=0.15)
    assert g.note == ""


def test_correlated_residuals_are_inflated_by_their_integrated_time() -> None:
    # The drive1 situation: residuals 0.3 of the configured σ, lag-1 correlation 0.6.
    series = [ar1(8000, 0.6, 0.3, s) for s in (5, 6)]
    g = estimate_group("nhc", series)
    assert g.scale_naive == pytest.approx(0.3, rel=0.05)  # what the naive estimate gives
    assert g.lag1 == pytest.approx(0.6, abs=0.03)
    assert g.tau_samples == pytest.approx(4.0, rel=0.1)
    assert g.scale == pytest.approx(0.3 * 2.0, rel=0.07)  # √τ = 2
    assert g.n_effective == pytest.approx(16000 / 4.0, rel=0.1)
    assert g.relative_se == pytest.approx(np.sqrt(2 / g.n_effective))


def test_the_correlated_scale_matches_the_variance_of_averages() -> None:
    # The point of the inflation: σ_s²/m is the variance of an m-sample average.
    x = ar1(200000, 0.7, 1.0, 7)
    g = estimate_group("nhc", [x])
    m = 200
    means = x[: len(x) // m * m].reshape(-1, m).mean(axis=1)
    assert g.scale**2 / m == pytest.approx(means.var(), rel=0.15)


def test_robust_weights_leave_outliers_out() -> None:
    rng = np.random.default_rng(8)
    x = rng.normal(0, 1.0, 4000)
    w = np.ones_like(x)
    x[::100] = 50.0
    w[::100] = 0.0
    assert estimate_group("gnss", [x], [w]).scale == pytest.approx(1.0, rel=0.05)


def test_too_few_effective_samples_keep_scale_one() -> None:
    x = ar1(200, 0.95, 3.0, 9)
    g = estimate_group("mag", [x])
    assert g.n_effective < MIN_EFFECTIVE
    assert g.scale == 1.0
    assert "effective samples" in g.note


def test_far_off_scales_are_clipped_and_said() -> None:
    rng = np.random.default_rng(10)
    g = estimate_group("imu", [rng.normal(0, 30.0, 3000)])
    assert g.scale == SCALE_LIMIT
    assert "clipped" in g.note


def test_empty_group() -> None:
    g = estimate_scales({"mag": []})["mag"]
    assert g.scale == 1.0 and g.n == 0 and "no residuals" in g.note


def test_scaled_config_multiplies_each_groups_sigma() -> None:
    cfg = SmootherConfig()
    out = scaled_config(cfg, {"imu": 2.0, "nhc": 0.5, "mag": 3.0, "gnss": 1.5})
    assert out.imu.gyro_noise_density_radps_rthz == pytest.approx(
        2 * cfg.imu.gyro_noise_density_radps_rthz
    )
    assert out.imu.accel_bias_walk_mps2_rts == pytest.approx(2 * cfg.imu.accel_bias_walk_mps2_rts)
    assert out.imu.integration_sigma == cfg.imu.integration_sigma
    assert out.nhc.sigma_lateral_mps == pytest.approx(0.5 * cfg.nhc.sigma_lateral_mps)
    assert out.mag.sigma_deg_floor == pytest.approx(3 * cfg.mag.sigma_deg_floor)
    assert out.gnss.sigma_v_m == pytest.approx(1.5 * cfg.gnss.sigma_v_m)
    assert out.gnss.correlated_sigma_h_m == cfg.gnss.correlated_sigma_h_m
    assert scaled_config(cfg, {}) == cfg


def test_settled() -> None:
    assert settled({"nhc": 1.0}, {"nhc": 1.04})
    assert not settled({"nhc": 1.0}, {"nhc": 1.2})


def _toy_solve(
    x_true: np.ndarray, z: np.ndarray, d: np.ndarray, sigma0: dict[str, float]
) -> Callable[[Mapping[str, float]], Residuals]:
    """A 1-D track observed by positions z (group gnss) and increments d (group nhc):
    weighted least squares solved exactly, residuals whitened, exact redundancies."""
    n = len(x_true)
    A_g = np.eye(n)
    A_d = np.eye(n, k=1)[: n - 1] - np.eye(n)[: n - 1]

    def solve_at(scales: Mapping[str, float]) -> Residuals:
        sg = sigma0["gnss"] * scales.get("gnss", 1.0)
        sd = sigma0["nhc"] * scales.get("nhc", 1.0)
        A = np.vstack([A_g / sg, A_d / sd])
        b = np.concatenate([z / sg, d / sd])
        N_inv = np.linalg.inv(A.T @ A)
        x = N_inv @ (A.T @ b)
        r = A @ x - b
        h = np.einsum("ij,jk,ik->i", A, N_inv, A)  # diagonal of the hat matrix
        return Residuals(
            {"gnss": [r[:n]], "nhc": [r[n:]]},
            redundancy={"gnss": 1 - h[:n].mean(), "nhc": 1 - h[n:].mean()},
        )

    return solve_at


def _toy(
    seed: int, rho_z: float, rho_d: float
) -> tuple[Callable[[Mapping[str, float]], Residuals], int]:
    rng = np.random.default_rng(seed)
    n = 400
    x = np.cumsum(rng.normal(0, 0.3, n))
    z = x + ar1(n, rho_z, 2.0, seed + 1)
    d = np.diff(x) + ar1(n - 1, rho_d, 0.1, seed + 2)
    return _toy_solve(x, z, d, {"gnss": 1.0, "nhc": 0.5}), n


@pytest.mark.parametrize("seed", [11, 12])
def test_rounds_recover_the_white_sigma_and_refuse_the_low_redundancy_group(seed: int) -> None:
    solve_at, n = _toy(seed, 0.0, 0.0)
    out = estimate_in_rounds(solve_at)
    assert out.settled and out.rounds <= MAX_ROUNDS
    assert out.scales["gnss"] * 1.0 == pytest.approx(2.0, rel=0.08)  # true σ of the fixes
    assert out.groups["gnss"].tau_samples == pytest.approx(1.0, abs=0.05)
    assert out.groups["gnss"].n == n
    # The increments fix the track's shape: their residuals are the fit's, not the errors'.
    assert out.scales["nhc"] == 1.0
    assert "redundancy fraction" in out.groups["nhc"].note
    assert out.to_dict()["groups"]["nhc"]["scale"] == 1.0  # type: ignore[index]


def test_the_fit_absorbs_slow_error_so_residuals_cannot_show_it() -> None:
    # The documented limitation: AR(1) fixes (ρ 0.6) leave residuals whose τ is 1; the scale
    # that would match their information (2·√4 = 4) is out of the residuals' reach.
    solve_at, _ = _toy(11, 0.6, 0.0)
    g = estimate_in_rounds(solve_at).groups["gnss"]
    assert g.tau_samples == pytest.approx(1.0, abs=0.05)
    assert g.scale < 2.0
