"""Noise scales from one solve: a toy track with known white and AR(1) errors, the hat
matrix's redundancy against the exact one, and ``smooth --noise auto`` end to end."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.factors.residuals import XC
from gnss_ins.smoother.noise_auto import (
    GROUPS,
    SCALE_LIMIT,
    TAU_KEY,
    ChainLikelihood,
    GroupMoments,
    RoundFit,
    TauBounds,
    ar1_draws,
    ar1_filter,
    estimate_group,
    estimate_in_rounds,
    lag_sums,
    noise_text,
    noise_warnings,
    scaled_config,
    settled,
    system_moments,
)
from gnss_ins.smoother.noise_result import AutoNoise
from gnss_ins.smoother.redundancy import GROUPS as ROW_GROUPS
from gnss_ins.smoother.redundancy import HatSolver, LabelledSystem
from gnss_ins.smoother.solve import Solution


def ar1(n: int, rho: float, sigma: float, seed: int) -> np.ndarray:
    """A stationary AR(1) series with marginal std ``sigma`` and lag-1 correlation ``rho``."""
    return sigma * ar1_draws([n], rho, 1, np.random.default_rng(seed))[:, 0]


def test_ar1_draws_have_unit_variance_and_their_lag1_correlation() -> None:
    x = ar1_draws([20000, 20000], 0.8, 4, np.random.default_rng(1))
    assert x.shape == (40000, 4)
    assert np.var(x) == pytest.approx(1.0, abs=0.04)
    c0, c1 = lag_sums(x, [np.arange(20000), np.arange(20000, 40000)])
    assert np.mean(c1 / c0) == pytest.approx(0.8, abs=0.01)


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.95])
@pytest.mark.parametrize("n", [1, 63, 64, 65, 1000])
def test_ar1_filter_is_lfilters_recursion(rho: float, n: int) -> None:
    from scipy.signal import lfilter

    rng = np.random.default_rng(n)
    u, start = rng.standard_normal((n, 3)), rng.standard_normal(3)
    want = lfilter([1.0], [1.0, -rho], u, axis=0, zi=(rho * start)[None, :])[0]
    np.testing.assert_allclose(ar1_filter(u, rho, start), want, rtol=0, atol=1e-13)


def test_lag_sums() -> None:
    r = np.array([1.0, 2.0, 3.0, 10.0, 20.0])
    c0, c1 = lag_sums(r, [np.array([0, 1, 2]), np.array([3, 4])])
    assert float(c0) == 1 + 4 + 9 + 100 + 400
    assert float(c1) == 1 * 2 + 2 * 3 + 10 * 20  # never across two series
    _, c12 = lag_sums(r, [np.array([0, 1, 2]), np.array([3, 4])], lags=2)
    assert float(c12) == float(c1) + 1 * 3


# A 1-D track of n states observed by positions z (group "mag" here: a group whose
# correlated error has no states of its own) and increments d (group "nhc").
TRACK = 600


def _toy(
    z_err: np.ndarray,
    d_err: np.ndarray,
    sigma0: Mapping[str, float],
    groups: tuple[str, ...] = ("mag", "nhc"),
    seed: int = 0,
) -> Callable[[Mapping[str, float], float | None], RoundFit]:
    """The track solved at σ0 × scales; the moments of ``groups`` (the others' σ stay)."""
    rng = np.random.default_rng(seed)
    n = len(z_err)
    x = np.cumsum(rng.normal(0.0, 0.3, n))
    z = x + z_err
    d = np.diff(x) + d_err
    I_n = sp.identity(n, format="csr")
    D = (sp.eye(n - 1, n, k=1) - sp.eye(n - 1, n)).tocsr()
    labels = np.r_[np.full(n, ROW_GROUPS.index("mag")), np.full(n - 1, ROW_GROUPS.index("nhc"))]
    series = np.r_[np.zeros(n, dtype=np.intp), np.ones(n - 1, dtype=np.intp)]
    series_group = np.array([ROW_GROUPS.index("mag"), ROW_GROUPS.index("nhc")])

    def solve_at(scales: Mapping[str, float], _tau_s: float | None = None) -> RoundFit:
        sz = sigma0["mag"] * scales.get("mag", 1.0)
        sd = sigma0["nhc"] * scales.get("nhc", 1.0)
        A = sp.vstack([I_n / sz, D / sd]).tocsr()
        y = np.r_[z / sz, d / sd]
        xhat = sp.linalg.spsolve((A.T @ A).tocsc(), A.T @ y)
        b = -(A @ xhat - y)
        system = LabelledSystem(A, b, labels.astype(np.intp), series, series_group)
        return RoundFit(system_moments(system, groups=groups))

    return solve_at


@pytest.mark.parametrize("seed", [11, 12])
def test_white_errors_give_their_sigma(seed: int) -> None:
    rng = np.random.default_rng(seed)
    solve_at = _toy(
        rng.normal(0.0, 2.0, TRACK), rng.normal(0.0, 0.1, TRACK - 1), {"mag": 1.0, "nhc": 0.1}
    )
    out = estimate_in_rounds(solve_at, max_rounds=6)
    assert out.settled
    assert out.scales["mag"] == pytest.approx(2.0, rel=0.08)  # the fixes' true σ
    assert out.groups["mag"].rho < 0.08
    # The increments fix the track's shape: about 16 of their 599 rows are redundant, so
    # their σ is known to ±20 %; they stay near the truth they started at.
    assert out.scales["nhc"] == pytest.approx(1.0, rel=0.3)
    assert out.groups["nhc"].redundancy < 25


@pytest.mark.parametrize("seed", [5, 6, 7])
def test_ar1_errors_give_the_information_equivalent_sigma(seed: int) -> None:
    # Positions with AR(1) errors (ρ 0.6, σ 2): the independent model carries their
    # information with σ² τ, τ = 1.6 / 0.4 = 4, i.e. σ 4. The residuals alone say τ ≈ 1 (the
    # fit absorbs the slow part): the moments through the fit see it.
    rng = np.random.default_rng(seed)
    z_err, d_err = ar1(4 * TRACK, 0.6, 2.0, seed + 1), rng.normal(0.0, 0.1, 4 * TRACK - 1)
    out = estimate_in_rounds(_toy(z_err, d_err, {"mag": 1.0, "nhc": 0.1}, ("mag",)))
    g = out.groups["mag"]
    assert out.settled
    assert g.rho == pytest.approx(0.6, abs=0.05)
    assert out.scales["mag"] == pytest.approx(4.0, rel=0.1)
    assert g.scale_white < 2.1  # the classic component misses the correlation
    assert g.n_effective == pytest.approx(g.redundancy / g.tau_samples)


def test_the_estimate_does_not_follow_the_sigma_it_was_solved_at() -> None:
    # The trap of iterating with correlated errors: a smaller σ lets the fit absorb more
    # slow error. One round from σ × 0.5, × 2 and × 8 must agree on the total scale.
    rng = np.random.default_rng(8)
    z_err, d_err = ar1(4 * TRACK, 0.7, 2.0, 9), rng.normal(0.0, 0.1, 4 * TRACK - 1)
    solve_at = _toy(z_err, d_err, {"mag": 1.0, "nhc": 0.1}, ("mag",))
    truth = 2.0 * np.sqrt(1.7 / 0.3)  # σ √τ
    totals = []
    for start in (0.5, 2.0, 8.0):
        g = estimate_group("mag", solve_at({"mag": start}).moments["mag"])
        totals.append(start * g.scale)
        assert start * g.scale_white < 0.5 * truth  # the classic component: no correlation
    assert max(totals) / min(totals) < 1.2, totals  # measured 4.19, 4.84, 4.97
    assert all(abs(t / truth - 1.0) < 0.15 for t in totals), totals  # truth 4.76


def test_too_few_effective_samples_keep_the_scale() -> None:
    mo = GroupMoments(
        30, 28.0, 60.0, 54.0, np.array([0.0, 0.9]), np.array([28.0, 20.0]),
        np.array([0.0, 18.0]), 0.0, 0.0,
    )  # fmt: skip
    g = estimate_group("mag", mo)
    assert g.scale == 1.0 and "effective samples" in g.note
    assert g.rho == pytest.approx(0.9)


def test_far_off_scales_are_clipped_and_said() -> None:
    rng = np.random.default_rng(3)
    solve_at = _toy(
        rng.normal(0.0, 30.0, TRACK),
        rng.normal(0.0, 0.1, TRACK - 1),
        {"mag": 1.0, "nhc": 0.1},
        ("mag",),
    )
    out = estimate_in_rounds(solve_at, max_rounds=3)
    assert out.scales["mag"] == SCALE_LIMIT
    assert "clipped" in out.notes["mag"]


def test_scaled_config_multiplies_each_groups_sigma() -> None:
    cfg = SmootherConfig()
    out = scaled_config(cfg, {"imu": 0.5, "nhc": 2.0, "mag": 3.0, "gnss": 0.1})
    assert out.imu.gyro_noise_density_radps_rthz == pytest.approx(0.5 * 2e-3)
    assert out.imu.accel_bias_walk_mps2_rts == pytest.approx(0.5 * 5e-4)
    assert out.nhc.sigma_vertical_mps == pytest.approx(0.3)
    assert out.mag.sigma_deg_floor == pytest.approx(6.0)
    assert out.gnss.sigma_v_m == pytest.approx(0.1)
    assert out.gnss.correlated_sigma_h_m == cfg.gnss.correlated_sigma_h_m  # its own group
    assert out.gnss.correlation_time_s == cfg.gnss.correlation_time_s
    assert out.solver == cfg.solver
    gm = scaled_config(cfg, {"gnss_gm": 0.5}, tau_s=20.0)
    assert gm.gnss.correlated_sigma_v_m == pytest.approx(1.5)
    assert gm.gnss.correlation_time_s == 20.0 and gm.gnss.sigma_h_m == cfg.gnss.sigma_h_m


def test_settled() -> None:
    assert settled({"nhc": 1.0}, {"nhc": 1.04})
    assert not settled({"nhc": 1.0}, {"nhc": 1.2})


# --- The real system: a simulated drive -------------------------------------------------


@pytest.fixture(scope="module")
def sim_drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from gnss_ins.config.sim import resolve_sim_config
    from gnss_ins.sim.simulate import simulate, write_simulation

    root = tmp_path_factory.mktemp("auto")
    write_simulation(simulate(resolve_sim_config("city", duration_s=240.0, seed=4)), root)
    return root


def test_hat_traces_match_the_exact_hat_matrix(tmp_path: Path) -> None:
    from gnss_ins.config.sim import resolve_sim_config
    from gnss_ins.factors.problem import build_problem
    from gnss_ins.io.load import load_recording
    from gnss_ins.sim.simulate import simulate, write_simulation
    from gnss_ins.smoother.solve import fitted_system, solve

    # A 120 s drive: the exact hat matrix is a dense QR, cubic in the drive's length (the
    # 240 s drive of the other tests took 65 s for the same identity)
    write_simulation(simulate(resolve_sim_config("city", duration_s=120.0, seed=4)), tmp_path)
    cfg = SmootherConfig()
    pb = build_problem(load_recording([tmp_path / "drive.bag"]), cfg, declination_deg=0.0)
    system, final = fitted_system(pb, cfg, solve(pb, cfg))
    m, p = system.A.shape
    assert len(system.group) == m and np.all(system.group >= 0)
    hat = HatSolver(system, final.marginals.factor.solve)  # the solve's own factorisation
    own = HatSolver(system)  # SuperLU on AᵀA: the same projection
    Z = hat.probes(system.rows_of("nhc"), probes=4)
    np.testing.assert_allclose(hat.apply(Z), own.apply(Z), rtol=1e-6, atol=1e-8)
    q, _ = np.linalg.qr(system.A.toarray())
    leverage = np.sum(q * q, axis=1)  # diag(H), exactly
    assert leverage.sum() == pytest.approx(p, rel=1e-9)  # a projection on p unknowns
    # from the covariance blocks: the same traces (measured 4e-12 relative for the IMU,
    # 2.3e-10 for the priors: the calibration's, condition ~1e10)
    exact = final.group_traces()
    assert set(exact) == {ROW_GROUPS[i] for i in np.unique(system.group)}
    for g in exact:
        assert exact[g] == pytest.approx(leverage[system.rows_of(g)].sum(), rel=1e-9), g
    for g in ROW_GROUPS:
        rows = system.rows_of(g)
        if len(rows) < 10:
            continue
        est, se = hat.trace(rows, probes=32)
        assert abs(est - leverage[rows].sum()) < 4 * se + 1e-6, g
    for g in GROUPS:  # every estimated group has rows, in series of time order
        assert sum(len(s) for s in system.series_of(g)) == len(system.rows_of(g)) > 0


@pytest.mark.slow
def test_smooth_noise_auto_on_a_simulated_drive(sim_drive: Path, tmp_path: Path) -> None:
    from gnss_ins.config.smoother import SmoothConfig
    from gnss_ins.runs.smooth import run_smooth

    base = SmoothConfig()
    config = dataclasses.replace(
        base, noise=dataclasses.replace(base.noise, estimate_gauss_markov=True)
    )
    res = run_smooth(
        [sim_drive / "drive.bag"], tmp_path / "run", config=config, noise="auto", baseline=False
    )
    noise = res.summary["noise"]
    assert noise["mode"] == "auto" and noise["settled"]
    sc = noise["scales"]
    assert set(sc) == set(GROUPS)
    # The simulated VN-100 and car are far quieter than the real drive1 the defaults fit:
    # the IMU and non-holonomic σ come down (sim-matched: ×0.1 and ×0.2 of the defaults).
    assert sc["imu"] < 0.3 and sc["nhc"] < 0.3
    g = noise["groups"]["nhc"]
    assert g["n_effective"] == pytest.approx(g["redundancy"] / g["tau_samples"])
    assert noise["sigma_used"]["nhc.sigma_lateral_mps"] == pytest.approx(0.15 * sc["nhc"])
    # The Gauss-Markov σ and τ: used, the last step, every round's τ (the simulator's σ and
    # τ are the config's here: 1.5 m, 60 s)
    tau = noise["correlation_time_s"]
    assert tau == noise["sigma_used"][TAU_KEY]
    assert res.summary["config"]["gnss"]["correlation_time_s"] == 60.0  # the one given
    assert 5.0 <= tau <= 1200.0
    assert noise["sigma_used"]["gnss.correlated_sigma_h_m"] == pytest.approx(1.5 * sc["gnss_gm"])
    corr = noise["correlation_time"]
    assert set(corr) >= {"tau_s", "scale_step", "tau_relative_standard_error", "bound"}
    assert [h[TAU_KEY] for h in noise["history"]][-1] == pytest.approx(corr["tau_s"], rel=0.2)
    text = noise_text(noise)
    assert text is not None and "nhc ×" in text and "gnss_gm ×" in text
    assert "Gauss-Markov τ" in text
    assert res.summary["config"]["noise"]["mode"] == "auto"
    html = (tmp_path / "run" / "report.html").read_text(encoding="utf-8")
    assert "Noise scales (--noise auto" in html and "nhc.sigma_lateral_mps" in html
    assert "gnss_gm τ" in html and "gnss.correlation_time_s" in html


def test_the_gauss_markov_part_as_configured(sim_drive: Path) -> None:
    """``[noise] estimate_gauss_markov = false`` (the default): the Gauss-Markov σ and τ stay
    the config's."""
    from gnss_ins.io.load import load_recording
    from gnss_ins.smoother.drive import smooth_recording

    cfg = SmootherConfig()
    assert not cfg.noise.estimate_gauss_markov
    cfg = dataclasses.replace(cfg, noise=dataclasses.replace(cfg.noise, mode="auto"))
    _, sol, _, _ = smooth_recording(load_recording([sim_drive / "drive.bag"]), cfg)
    auto = sol.noise
    assert auto is not None and "gnss_gm" not in auto.scales and "gnss" in auto.scales
    assert auto.correlation_time_s is None and auto.correlation is None
    assert all(TAU_KEY not in h for h in auto.history)


def test_the_config_mode_and_its_override() -> None:
    from gnss_ins.config.common import dataclass_from_dict
    from gnss_ins.config.smoother import SmoothConfig
    from gnss_ins.errors import ConfigError

    cfg = dataclass_from_dict(SmoothConfig, {"noise": {"mode": "auto"}}, "t.toml")
    assert cfg.smoother.noise.mode == "auto"
    with pytest.raises(ConfigError, match="mode"):
        dataclass_from_dict(SmoothConfig, {"noise": {"mode": "magic"}}, "t.toml")
    assert dataclasses.replace(cfg.noise, mode="config").mode == "config"


def _drive1_auto(real_dir: Path, *, estimate_gauss_markov: bool) -> Solution:
    """drive1 smoothed with --noise auto, the magnetometer calibrated from the circles."""
    from gnss_ins.calib.drive import calibrate_recording
    from gnss_ins.config.calib import CalibConfig
    from gnss_ins.config.common import Config
    from gnss_ins.io.load import load_recording
    from gnss_ins.smoother.drive import mag_model_from, smooth_recording

    team = real_dir / "freecode23-2024-03-24"
    circles = [team / "circles" / "circle_imu.bag", team / "circles" / "circle_gps.bag"]
    cal = calibrate_recording(
        load_recording(circles, require=("imu",)), CalibConfig(), Config().stationary, []
    )
    cfg = SmootherConfig()
    noise = dataclasses.replace(cfg.noise, mode="auto", estimate_gauss_markov=estimate_gauss_markov)
    cfg = dataclasses.replace(cfg, noise=noise)
    rec = load_recording([team / "drive1" / "drive1.bag"])
    _, sol, _, _ = smooth_recording(rec, cfg, mag_model=mag_model_from(cal, cfg, "circles"))
    return sol


@pytest.mark.real
def test_drive1_noise_auto(real_dir: Path) -> None:
    """drive1 from the shipped defaults, measured: imu ×0.57, nhc ×3.75 (its errors
    correlated over seconds: ρ at the grid's end, 0.95, matched over 5 s), mag ×3.84 (ρ 0.82
    at 1 Hz); the GNSS white σ runs to the clip (the Gauss-Markov part takes the fixes'
    wander) and says its residuals are correlated. The looser non-holonomic σ moves x_c
    from 0.93 m to 1.21 m."""
    from gnss_ins.smoother.noise_auto import RHO_GRID

    sol = _drive1_auto(real_dir, estimate_gauss_markov=False)
    auto = sol.noise
    assert auto is not None and auto.settled and auto.rounds <= 5
    assert auto.scales["imu"] == pytest.approx(0.57, abs=0.06)
    assert auto.scales["nhc"] == pytest.approx(3.75, abs=0.35)
    assert auto.scales["mag"] == pytest.approx(3.84, abs=0.35)
    assert auto.groups["nhc"].rho == RHO_GRID[-1]
    assert auto.groups["mag"].rho == pytest.approx(0.82, abs=0.04)
    assert auto.scales["gnss"] == pytest.approx(1 / SCALE_LIMIT)
    assert "correlated" in auto.groups["gnss"].note
    assert sol.calib[XC] == pytest.approx(1.21, abs=0.08)  # x_c


@pytest.mark.slow
@pytest.mark.real
def test_drive1_noise_auto_with_the_gauss_markov_estimate(real_dir: Path) -> None:
    """drive1 from the shipped defaults with ``estimate_gauss_markov``, measured: imu ×0.73,
    nhc ×4.40 (ρ at the grid's end, 0.95, matched over 5 s), mag ×3.89 (ρ 0.82 at 1 Hz);
    the Gauss-Markov σ ×0.75 (1.12 m) and τ 120 s (±39 %, σ and τ correlated by 0.99: 11
    minutes see σ²/τ). The GNSS white σ still runs to the clip (×0.096 asked) and its
    residuals stay correlated (0.95 at lag 1): the puck's 1 Hz error is smoother than a
    first-order Gauss-Markov process plus white noise, whatever its σ and τ. The looser
    non-holonomic σ moves x_c from 0.93 m to 1.25 m."""
    from gnss_ins.smoother.noise_auto import RHO_GRID

    sol = _drive1_auto(real_dir, estimate_gauss_markov=True)
    auto = sol.noise
    assert auto is not None and auto.settled and auto.rounds <= 5
    assert auto.scales["imu"] == pytest.approx(0.73, abs=0.06)
    assert auto.scales["nhc"] == pytest.approx(4.40, abs=0.35)
    assert auto.scales["mag"] == pytest.approx(3.89, abs=0.35)
    assert auto.groups["nhc"].rho == RHO_GRID[-1]
    assert auto.groups["mag"].rho == pytest.approx(0.82, abs=0.04)
    assert auto.scales["gnss_gm"] == pytest.approx(0.75, abs=0.07)
    assert auto.correlation_time_s == pytest.approx(120.0, rel=0.15)
    assert auto.correlation is not None and auto.correlation.correlation > 0.98
    assert auto.scales["gnss"] == pytest.approx(1 / SCALE_LIMIT, rel=0.1)
    assert "clipped" in auto.notes["gnss"]  # asked: ×0.096
    assert "correlated" in auto.groups["gnss"].note
    assert sol.calib[XC] == pytest.approx(1.25, abs=0.08)  # x_c


# --- The Gauss-Markov chain's σ and τ: a toy with the solve's layout --------------------


def _chain_toy(
    sigma_m: float, tau_s: float, white_m: float, n: int, seed: int
) -> Callable[[float, float], ChainLikelihood]:
    """n states at 1 Hz whose only observed unknowns are the GNSS error E (3 axes): fixes
    y = E + white (σ ``white_m``), E a Gauss-Markov process (σ ``sigma_m``, τ ``tau_s``; the
    vertical axis 2σ, as the config's); every other column held by a unit prior. Returns
    the chain's likelihood at a chain σ scale (of σ_h 1.5 m, σ_v 3 m) and τ."""
    from gnss_ins.smoother.linear import GNSS_ERROR, Layout, Normal, RowBlock

    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    truth = np.array([sigma_m, sigma_m, 2 * sigma_m])
    e = ar1_draws([n] * 3, float(np.exp(-1.0 / tau_s)), 1, rng).reshape(3, n).T * truth
    y = e + rng.standard_normal((n, 3)) * white_m
    L = Layout(n, 18, 1)
    rows = [
        RowBlock("prior", np.arange(n), np.broadcast_to(np.eye(15), (n, 15, 15)).copy(),
                 np.zeros((n, 15)), cols=slice(0, 15)),
        RowBlock("prior", np.zeros(1, np.intp), np.zeros((1, 1, 0)), np.zeros((1, 1)),
                 A_calib=np.ones((1, 1, 1)), cols=slice(0, 0)),
        RowBlock("gnss", np.arange(n), np.broadcast_to(np.eye(3) / white_m, (n, 3, 3)).copy(),
                 y / white_m, cols=GNSS_ERROR),
    ]  # fmt: skip
    base = Normal.of(L, rows)  # linear: linearised at E = 0, the chain's rows have b = 0
    sigma0 = np.array([1.5, 1.5, 3.0])
    return lambda scale, tau: ChainLikelihood(base, t, np.zeros((n, 3)), sigma0 * scale, tau)


def _chain_rounds(
    at: Callable[[float, float], ChainLikelihood], bounds: TauBounds, max_rounds: int = 12
) -> AutoNoise:
    """:func:`estimate_in_rounds` on the toy: the chain's group always determined."""
    white = GroupMoments(
        2000, 1000.0, 1000.0, 0.0, np.array([0.0, 0.9]), np.array([1000.0, 900.0]),
        np.array([0.0, 800.0]), 0.0, 0.0,
    )  # fmt: skip
    return estimate_in_rounds(
        lambda scales, tau: RoundFit(
            {"gnss_gm": white}, at(scales.get("gnss_gm", 1.0), float(tau or 60.0))
        ),
        max_rounds=max_rounds,
        tol=0.01,
        tau=bounds,
    )


@pytest.mark.slow
def test_the_chains_likelihood_recovers_its_sigma_and_tau() -> None:
    """40 min of fixes at 1 Hz, Gauss-Markov σ 1 m and τ 20 s (the config's: 1.5 m, 60 s)
    plus white 0.3 m: measured σ ×0.665 (1.00 m), τ 19.3 s in 3 rounds, ±3.6 % and ±7.7 % by
    the likelihood's curvature; started at τ 20 s or 180 s it ends within 3 %."""
    at = _chain_toy(1.0, 20.0, 0.3, 2400, seed=3)
    bounds = TauBounds(60.0, 5.0, 1200.0)
    out = _chain_rounds(at, bounds)
    assert out.settled and out.correlation is not None
    sigma_h = 1.5 * out.scales["gnss_gm"]
    tau = out.correlation_time_s
    assert tau is not None
    fit = out.correlation
    assert fit.tau_determined and not fit.bound and TAU_KEY not in out.notes
    assert fit.tau_relative_se == pytest.approx(0.077, abs=0.01)
    assert fit.scale_relative_se == pytest.approx(0.036, abs=0.005)
    assert sigma_h == pytest.approx(1.0, rel=2 * fit.scale_relative_se)
    assert tau == pytest.approx(20.0, rel=2 * fit.tau_relative_se)
    assert [TAU_KEY in h for h in out.history] == [True] * out.rounds
    for start in (TauBounds(20.0, 5.0, 1200.0), TauBounds(180.0, 5.0, 1200.0)):
        again = _chain_rounds(at, start)
        assert again.correlation_time_s == pytest.approx(tau, rel=0.03)
        assert again.scales["gnss_gm"] == pytest.approx(out.scales["gnss_gm"], rel=0.03)


def test_tau_stays_within_its_bounds_and_says_so() -> None:
    # Nearly white (τ 0.5 s at 1 Hz): τ runs down to correlation_time_min_s, warned.
    out = _chain_rounds(_chain_toy(1.0, 0.5, 0.3, 1200, seed=4), TauBounds(60.0, 5.0, 1200.0))
    assert out.correlation_time_s == 5.0
    assert out.correlation is not None and out.correlation.bound == "min"
    assert "correlation_time_min_s" in out.notes[TAU_KEY]
    assert any("bound" in w for w in noise_warnings(out))
    # A random walk over the drive (τ 10⁵ s): up to correlation_time_max_s at most.
    out = _chain_rounds(_chain_toy(1.0, 1e5, 0.3, 600, seed=5), TauBounds(60.0, 5.0, 300.0))
    assert out.correlation_time_s is not None and out.correlation_time_s <= 300.0


def test_gauss_markov_sigma_and_tau_on_a_simulated_drive(tmp_path: Path) -> None:
    """A 600 s city drive whose GNSS error is Gauss-Markov σ 1 m (2 m vertical), τ 20 s,
    plus white 0.3 m (0.6 m), smoothed from the config's 1.5 m, 60 s, 0.5 m: measured σ_h
    1.20 m, τ 31.9 s, their standard errors ±18 % and ±38 % (σ and τ correlated by 0.98:
    ten minutes see σ²/τ far better than either), white σ 0.304 m — not clipped, as it was
    on real drives with τ fixed."""
    from gnss_ins.config.sim import resolve_sim_config
    from gnss_ins.io.load import load_recording
    from gnss_ins.sim.simulate import simulate, write_simulation
    from gnss_ins.smoother.drive import smooth_recording

    sim = resolve_sim_config("city", duration_s=600.0, seed=5)
    gnss = dataclasses.replace(
        sim.gnss,
        correlated_sigma_h_m=1.0,
        correlated_sigma_v_m=2.0,
        correlation_time_s=20.0,
        white_sigma_h_m=0.3,
        white_sigma_v_m=0.6,
    )
    write_simulation(simulate(dataclasses.replace(sim, gnss=gnss)), tmp_path)
    cfg = SmootherConfig()
    on = dataclasses.replace(cfg.noise, mode="auto", estimate_gauss_markov=True)
    cfg = dataclasses.replace(cfg, noise=on)
    _, sol, _, _ = smooth_recording(
        load_recording([tmp_path / "drive.bag"]), cfg, declination_deg=0.0
    )
    auto = sol.noise
    assert auto is not None and auto.settled and auto.correlation is not None
    fit, tau = auto.correlation, auto.correlation_time_s
    assert tau is not None and fit.tau_determined and not fit.bound
    sigma_h = cfg.gnss.correlated_sigma_h_m * auto.scales["gnss_gm"]
    assert sigma_h == pytest.approx(1.20, rel=0.05)  # measured
    assert tau == pytest.approx(31.1, rel=0.05)  # measured (31.9 before the slip unknown)
    assert fit.tau_relative_se == pytest.approx(0.38, abs=0.05)
    assert abs(np.log(sigma_h / 1.0)) < 2 * fit.scale_relative_se  # the truth within 2σ
    assert abs(np.log(tau / 20.0)) < 2 * fit.tau_relative_se
    white_h = cfg.gnss.sigma_h_m * auto.scales["gnss"]
    assert white_h == pytest.approx(0.3, rel=0.1) and "gnss" not in auto.notes


def test_tau_bounds_must_be_ordered() -> None:
    from gnss_ins.errors import ConfigError
    from gnss_ins.smoother.noise_auto import auto_noise

    cfg = SmootherConfig()
    bad = dataclasses.replace(
        cfg,
        noise=dataclasses.replace(
            cfg.noise, estimate_gauss_markov=True, correlation_time_min_s=1500.0
        ),
    )
    with pytest.raises(ConfigError, match="correlation_time_min_s = 1500 is not below"):
        auto_noise(lambda _c, _m: pytest.fail("built"), bad, None, lambda _l: None)


def test_the_scales_do_not_depend_on_the_receivers_rate(tmp_path: Path) -> None:
    """The same simulated drive with its fixes at 1 Hz and at 5 Hz (states at every fix):
    the non-holonomic, magnetometer and GNSS scales settle at the same values, measured
    within 3 %, 25 % and 6 % of each other (benchmarks/noise_auto_rates.py; the IMU's is at
    its ×0.1 clip at 1 Hz and ×0.18 at 5 Hz). With the declination left at 0 (the sim's is
    −14°) the 5 Hz magnetometer ran to its ×10 clip and dragged the IMU to ×0.55: a heading
    error the magnetometer's per-state rows weigh five times over."""
    from gnss_ins.config.sim import resolve_sim_config
    from gnss_ins.io.load import load_recording
    from gnss_ins.sim.simulate import simulate, write_simulation
    from gnss_ins.smoother.drive import smooth_recording

    scales = {}
    for rate in (1.0, 5.0):
        cfg = resolve_sim_config("city", duration_s=300.0, seed=5)
        cfg = dataclasses.replace(cfg, gnss=dataclasses.replace(cfg.gnss, rate_hz=rate))
        root = tmp_path / f"{rate:g}hz"
        write_simulation(simulate(cfg), root)
        _, sol, _, _ = smooth_recording(load_recording([root / "drive.bag"]), SmootherConfig())
        assert sol.noise is not None
        scales[rate] = sol.noise.scales
    slow, fast = scales[1.0], scales[5.0]
    for group, within in (("nhc", 0.1), ("mag", 0.4), ("gnss", 0.1)):
        assert fast[group] == pytest.approx(slow[group], rel=within), group
    assert fast["imu"] < 0.3 and slow["imu"] < 0.3
