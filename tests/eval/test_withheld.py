"""The one withheld-fix metric: time alignment on the fixes seen, then the withheld fixes."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from gnss_ins.eval.withheld import (
    GROSS_SHARE,
    GROSS_SIGMA_M,
    GaussMarkov,
    Predictive,
    WithheldScore,
    gm_bridge,
    score_withheld,
    track_at,
)

SPEED = 10.0  # m/s on a circle of radius 50 m
RADIUS = 50.0
DELAY_S = 0.6  # the lab's pucks: fixes ~0.6 s late
NS = 1_000_000_000


def circle(t: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    w = SPEED / RADIUS
    p = RADIUS * np.column_stack([np.cos(w * t), np.sin(w * t), np.zeros_like(t)])
    v = SPEED * np.column_stack([-np.sin(w * t), np.cos(w * t), np.zeros_like(t)])
    return p, v


def setup(delay_track_s: float = 0.0) -> dict[str, NDArray]:  # type: ignore[type-arg]
    """A perfect 1 Hz estimate and fixes stamped DELAY_S late; an outage at 100-130 s."""
    t = np.arange(0.0, 200.0, 1.0)
    p, v = circle(t - delay_track_s)
    fix_t = np.arange(0.3, 200.0, 1.0)  # fixes between the states
    z, _ = circle(fix_t - DELAY_S)
    withheld = (fix_t >= 100.0) & (fix_t < 130.0)
    return {
        "ts": (t * NS).astype(np.int64),
        "p": p,
        "v": v,
        "fs": (fix_t * NS).astype(np.int64),
        "z": z,
        "w": withheld,
    }


def test_a_perfect_estimate_of_late_fixes_scores_zero_and_reports_the_delay() -> None:
    d = setup()
    s = score_withheld(d["ts"], d["p"], d["fs"], d["z"], d["w"], track_vel_enu_mps=d["v"])
    assert s.offset_s == pytest.approx(DELAY_S, abs=0.001)
    assert s.n == 30
    assert s.stat("max") < 0.02  # 1 ms of offset at 10 m/s, plus the Hermite error
    assert s.align_median_m < 0.02
    assert s.to_dict()["time_offset_s"] == s.offset_s


def test_without_alignment_the_same_estimate_shows_delay_times_speed() -> None:
    d = setup()
    s = score_withheld(
        d["ts"], d["p"], d["fs"], d["z"], d["w"], track_vel_enu_mps=d["v"], max_offset_s=0.0
    )
    assert s.offset_s == 0.0
    chord = 2 * RADIUS * np.sin(SPEED * DELAY_S / RADIUS / 2)  # 6 m of arc
    assert s.stat("median") == pytest.approx(chord, rel=1e-3)


def test_an_estimate_in_receive_time_scores_alike_with_zero_offset() -> None:
    d = setup(delay_track_s=DELAY_S)  # the estimate itself lags like the fixes
    s = score_withheld(d["ts"], d["p"], d["fs"], d["z"], d["w"], track_vel_enu_mps=d["v"])
    assert s.offset_s == pytest.approx(0.0, abs=0.001)
    assert s.stat("max") < 0.02


def test_the_alignment_ignores_the_outage_and_its_margin() -> None:
    """A drifting estimate inside the outage (and 10 s around) does not move the offset."""
    d = setup()
    t = d["ts"] / NS
    drift = (t >= 90.0) & (t < 140.0)
    p = d["p"].copy()
    p[drift, 0] += 5.0 + 0.3 * (t[drift] - 90.0)
    s = score_withheld(d["ts"], p, d["fs"], d["z"], d["w"], track_vel_enu_mps=d["v"])
    assert s.offset_s == pytest.approx(DELAY_S, abs=0.002)
    assert s.stat("median") > 5.0  # the drift is what the withheld fixes measure


def test_linear_interpolation_sags_in_turns_hermite_does_not() -> None:
    d = setup()
    q = np.arange(0.5, 10.0, 1.0)
    truth, _ = circle(q)
    t = d["ts"] / NS
    lin = np.hypot(*(track_at(t, d["p"], None, q) - truth[:, :2]).T)
    her = np.hypot(*(track_at(t, d["p"], d["v"], q) - truth[:, :2]).T)
    assert lin.max() > 0.2 and her.max() < 1e-3
    assert np.isnan(track_at(t, d["p"], d["v"], np.array([-1.0, 500.0]))).all()


def test_too_few_fixes_to_align_leaves_the_offset_unfitted() -> None:
    d = setup()
    keep = d["w"] | (np.arange(len(d["w"])) < 3)
    s = score_withheld(d["ts"], d["p"], d["fs"][keep], d["z"][keep], d["w"][keep])
    assert s.n_align == 0 and s.offset_s == 0.0 and s.n == 30


# --- the model's prediction of a withheld fix: Gauss-Markov bridge and its likelihood ---


def conditional(t_seen: list[float], e_seen: list[float], sigma: float, tau: float, t: float):  # type: ignore[no-untyped-def]
    """Gaussian conditioning of an OU process on all its seen values, by linear algebra."""
    ts = np.array(t_seen)
    K = sigma**2 * np.exp(-np.abs(ts[:, None] - ts[None, :]) / tau)
    k = sigma**2 * np.exp(-np.abs(ts - t) / tau)
    w = np.linalg.solve(K, k)
    return float(w @ np.array(e_seen)), float(sigma**2 - k @ w)


def test_the_bridge_is_the_conditional_mean_and_variance_of_the_process() -> None:
    sigma, tau = 2.0, 10.0
    t_seen, e_seen = [0.0, 10.0], [1.0, 3.0]
    q = np.array([4.0])
    mean, var = gm_bridge(np.array(t_seen), np.array([[1.0, 0.0], [3.0, 0.0]]), sigma, tau, q)
    ra, rb, rab = np.exp(-0.4), np.exp(-0.6), np.exp(-1.0)  # by hand
    assert mean[0, 0] == pytest.approx(
        ((ra - rb * rab) * 1.0 + (rb - ra * rab) * 3.0) / (1 - rab**2)
    )
    assert var[0] == pytest.approx(4.0 * (1 - ra**2) * (1 - rb**2) / (1 - rab**2))
    assert mean[0, 1] == 0.0
    # the process is Markov: values farther out change nothing
    t_all, e_all = [-30.0, -5.0, 0.0, 10.0, 12.0, 40.0], [0.5, -2.0, 1.0, 3.0, 2.5, -1.0]
    m_all, v_all = conditional(t_all, e_all, sigma, tau, 4.0)
    m, v = gm_bridge(np.array(t_all), np.array(e_all)[:, None], sigma, tau, q)
    assert m[0, 0] == pytest.approx(m_all, abs=1e-9) and v[0] == pytest.approx(v_all, abs=1e-9)
    # one-sided past the last value, at a seen value, and with nothing seen
    m, v = gm_bridge(
        np.array(t_seen), np.array(e_seen)[:, None], sigma, tau, np.array([15.0, 10.0])
    )
    assert m[0, 0] == pytest.approx(np.exp(-0.5) * 3.0) and v[0] == pytest.approx(
        4 * (1 - np.exp(-1))
    )
    assert m[1, 0] == pytest.approx(3.0) and v[1] == pytest.approx(0.0, abs=1e-12)
    m, v = gm_bridge(np.zeros(0), np.zeros((0, 2)), sigma, tau, q)
    assert m.tolist() == [[0.0, 0.0]] and v[0] == pytest.approx(4.0)


def gm_setup(err_scale: float = 1.0, seed: int = 11) -> tuple[dict[str, NDArray], Predictive]:  # type: ignore[type-arg]
    """A perfect track; fixes = track + a known correlated error (a slow drift); withheld
    100-130 s, where errors of ``err_scale`` × the stated σ are added; the model knows the
    error at the seen fixes exactly."""
    rng = np.random.default_rng(seed)
    d = setup(delay_track_s=DELAY_S)  # the track in the fixes' time base: offset 0
    ft = d["fs"] / NS
    g_err = np.column_stack([2.0 + 0.02 * (ft - 100.0), -1.0 + 0.0 * ft])
    seen = ~d["w"]
    d["z"] = d["z"].copy()
    d["z"][:, :2] += g_err
    white, track_sigma = 0.3, 0.2
    _, v_g = gm_bridge(ft[seen], g_err[seen], 1.5, 60.0, ft[d["w"]])
    s_k = np.sqrt(track_sigma**2 + white**2 + v_g)
    d["z"][d["w"], :2] += err_scale * rng.normal(0.0, 1.0, (len(s_k), 2)) * s_k[:, None]
    gm = GaussMarkov(d["fs"][seen], g_err[seen], 1.5, 60.0)
    sig = np.full((len(d["ts"]), 2), track_sigma)
    return d, Predictive(sig, white, gm)


def test_the_prediction_adds_the_bridged_error_and_the_nll_is_computed_by_hand() -> None:
    d, pr = gm_setup(err_scale=0.0)  # no white noise drawn: residual = the bridge's miss
    s = score_withheld(
        d["ts"], d["p"], d["fs"], d["z"], d["w"], track_vel_enu_mps=d["v"], predictive=pr
    )
    assert s.offset_s == pytest.approx(0.0, abs=0.002)
    ft = d["fs"][d["w"]] / NS
    g_true = np.column_stack([2.0 + 0.02 * (ft - 100.0), np.full(len(ft), -1.0)])
    assert s.stat("median") > 1.9  # the antenna misses the fixes by the error
    seen_t = d["fs"][~d["w"]] / NS
    g_hat, v_g = gm_bridge(seen_t, pr.gm.error_en_m, 1.5, 60.0, ft)  # type: ignore[union-attr]
    assert s.residual_en_m is not None and s.sigma_en_m is not None
    np.testing.assert_allclose(s.residual_en_m, g_true - g_hat, atol=0.02)
    var = 0.2**2 + 0.3**2 + v_g
    np.testing.assert_allclose(s.sigma_en_m, np.sqrt(np.column_stack([var, var])), rtol=1e-6)
    r, sg = s.residual_en_m, s.sigma_en_m
    gauss = (1 - GROSS_SHARE) * np.prod(np.exp(-0.5 * (r / sg) ** 2) / (np.sqrt(2 * np.pi) * sg), 1)
    broad = GROSS_SHARE * np.prod(
        np.exp(-0.5 * (r / GROSS_SIGMA_M) ** 2) / (np.sqrt(2 * np.pi) * GROSS_SIGMA_M), 1
    )
    assert s.nll == pytest.approx(-np.mean(np.log(gauss + broad)), rel=1e-9)
    assert s.prediction_median_m < 0.1 < s.stat("median")
    assert s.to_dict()["nll"] == s.nll and s.n_gross == 0


def test_the_nll_is_smallest_for_the_sigma_the_errors_came_from_and_gross_errors_cap() -> None:
    d, pr = gm_setup()
    kw = {"track_vel_enu_mps": d["v"]}
    s = score_withheld(d["ts"], d["p"], d["fs"], d["z"], d["w"], predictive=pr, **kw)
    assert 0.8 < s.sigma_ratio_rms < 1.25  # errors drawn from the stated σ (30 fixes)
    for wrong in (0.5, 2.0):  # a proper score: σ too small or too large both cost
        g = pr.gm
        assert g is not None
        gw = GaussMarkov(g.stamp_ns, g.error_en_m, g.sigma_h_m * wrong, g.tau_s)
        pw = Predictive(pr.track_sigma_en_m * wrong, pr.white_sigma_h_m * wrong, gw)
        sw = score_withheld(d["ts"], d["p"], d["fs"], d["z"], d["w"], predictive=pw, **kw)
        assert sw.nll > s.nll + 0.1
    z = d["z"].copy()
    k = int(np.flatnonzero(d["w"])[5])
    z[k, 0] += 30.0  # a multipath fix
    sg = score_withheld(d["ts"], d["p"], d["fs"], z, d["w"], predictive=pr, **kw)
    assert sg.n_gross == 1 and sg.to_dict()["gross"] == 1
    assert s.nll < sg.nll < s.nll + 12.0 / 30  # costs its share, not a thousand σ²
    assert sg.sigma_ratio_rms == pytest.approx(
        np.sqrt(np.mean(np.delete(np.sum(s.residual_en_m**2, 1) / np.sum(s.sigma_en_m**2, 1), 5))),  # type: ignore[operator]
        rel=1e-6,
    )
    plain = score_withheld(d["ts"], d["p"], d["fs"], d["z"], d["w"], **kw)
    assert np.isnan(plain.nll) and plain.residual_en_m is None and plain.n_gross == 0
    assert "nll" not in plain.to_dict()


def test_pooled_scores_are_the_runs_fixes_together() -> None:
    d, pr = gm_setup()
    kw = {"track_vel_enu_mps": d["v"], "predictive": pr}
    a = score_withheld(d["ts"], d["p"], d["fs"], d["z"], d["w"], **kw)  # type: ignore[arg-type]
    d2, pr2 = gm_setup(err_scale=2.0, seed=12)
    b = score_withheld(d2["ts"], d2["p"], d2["fs"], d2["z"], d2["w"], **kw | {"predictive": pr2})  # type: ignore[arg-type]
    both = WithheldScore.pooled([a, b])
    assert both.n == a.n + b.n and both.n_align == a.n_align + b.n_align
    assert both.nll == pytest.approx((a.nll * a.n + b.nll * b.n) / (a.n + b.n))
    assert both.sigma_ratio_rms**2 == pytest.approx(
        (a.sigma_ratio_rms**2 + b.sigma_ratio_rms**2) / 2
    )
    plain = score_withheld(d["ts"], d["p"], d["fs"], d["z"], d["w"])
    assert WithheldScore.pooled([a, plain]).residual_en_m is None
