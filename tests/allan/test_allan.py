"""``gnss-ins allan``: the noise terms of simulated IMUs with known densities and walks, the
real parked recordings, the free-inertial model against Monte-Carlo double integration, and
the command's errors."""

from __future__ import annotations

import dataclasses
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from gnss_ins.allan.deviation import AxisFit, combined, fit_axis, segments_of
from gnss_ins.allan.inertial import (
    G_MPS2,
    ImuNoiseTerms,
    horizontal_error_m,
    horizontal_error_nhc_m,
    time_within_s,
)
from gnss_ins.allan.model import RestSegment, analyse, imu_section, imu_toml
from gnss_ins.cli import main
from gnss_ins.config.sim import SimConfig, resolve_sim_config
from gnss_ins.config.smoother import ImuNoise, load_smoother_config
from gnss_ins.sim.simulate import simulate, write_simulation
from tests.drives import Drives

WHITE_TOL = 0.03  # measured ≤ 1.2 % per axis over 4 h (seeds 11, 12)
WALK_TOL = 0.30  # measured ≤ 25 % per axis over 4 h; the target
WALK_COMBINED_TOL = 0.15  # RMS over the axes: measured ≤ 9 %


def static_config(duration_s: float, seed: int) -> SimConfig:
    cfg = resolve_sim_config("circles", duration_s=duration_s, seed=seed)
    return dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, kind="static"))


@pytest.fixture(scope="module")
def four_hours(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[SimConfig, list[AxisFit], list[AxisFit]]:
    """Four hours at rest (seed 12) and their fits, computed once for both xdist workers."""
    from tests.once import computed_once

    return computed_once(tmp_path_factory, "allan-static-4h-seed12", _four_hours)


def _four_hours() -> tuple[SimConfig, list[AxisFit], list[AxisFit]]:
    cfg = static_config(4 * 3600.0, 12)
    imu = simulate(cfg).recording.imu
    assert imu is not None
    segs = segments_of(imu.stamp_ns)
    assert len(segs) == 1
    s, e = segs[0]
    one = RestSegment("sim", 0.0, 4 * 3600.0, imu.gyro_radps[s:e], imu.accel_mps2[s:e])
    gyro, accel = analyse([one], cfg.imu.rate_hz)
    return cfg, gyro, accel


def test_white_noise_and_bias_walk_of_a_simulated_imu(four_hours) -> None:
    cfg, gyro, accel = four_hours
    c = cfg.imu
    for fits, n_true, k_true in (
        (gyro, c.gyro_noise_density_radps_rthz, c.gyro_bias_walk_radps_rts),
        (accel, c.accel_noise_density_mps2_rthz, c.accel_bias_walk_mps2_rts),
    ):
        for a in fits:
            n, k = a.value("N"), a.value("K")
            assert n is not None and k is not None, a.label
            assert abs(n / n_true - 1) < WHITE_TOL, (a.label, n, n_true)
            assert abs(k / k_true - 1) < WALK_TOL, (a.label, k, k_true)
        k_all = combined(fits, "K")
        assert k_all is not None and abs(k_all / k_true - 1) < WALK_COMBINED_TOL


def test_vibration_goes_into_the_slope_minus_one_term(four_hours) -> None:
    """The simulator's idle vibration oscillates, σ(w_k − w_{k−1})/√2: the difference of two
    m-sample means is σ(w_2m − 2w_m + w_0)/(√2 m), so its Allan variance is 1.5 σ² τ₀²/τ²
    = 3Q²/τ² with Q = σ τ₀ / √2 — and it must not leak into N."""
    cfg, gyro, accel = four_hours
    tau0 = 1.0 / cfg.imu.rate_hz
    for fits, sigma in (
        (gyro, cfg.vehicle.vibration_idle_gyro_radps),
        (accel, cfg.vehicle.vibration_idle_accel_mps2),
    ):
        q_true = sigma * tau0 / np.sqrt(2.0)
        for a in fits:
            q = a.value("Q")
            assert q is not None and abs(q / q_true - 1) < 0.02, (a.label, q, q_true)


def test_short_records_say_what_they_cannot_determine() -> None:
    rng = np.random.default_rng(4)
    rate, n_white = 40.0, 1e-3
    seg = rng.normal(0.0, n_white * np.sqrt(rate), 40 * 60)  # 60 s of white noise
    fit = fit_axis([seg], rate, "gyro x", "rad/s")
    n = fit.value("N")
    assert n is not None and abs(n / n_white - 1) < 0.1
    assert fit.value("K") is None and "1-2 h" in fit.terms["K"].reason
    assert fit.value("B") is None and "still falls" in fit.terms["B"].reason


def test_pooled_segments_give_the_noise_of_the_whole() -> None:
    rng = np.random.default_rng(5)
    rate, n_white = 40.0, 2e-3
    x = rng.normal(0.0, n_white * np.sqrt(rate), 40 * 1200)
    whole = fit_axis([x], rate, "x", "rad/s").value("N")
    parts = fit_axis([x[:20000], x[20000:30000], x[30000:]], rate, "x", "rad/s").value("N")
    assert whole is not None and parts is not None
    assert abs(parts / whole - 1) < 0.01


def test_segments_break_at_gaps_and_masks() -> None:
    stamps = np.arange(1000, dtype=np.int64) * 25_000_000
    stamps[500:] += 1_000_000_000  # a 1 s gap
    mask = np.ones(1000, dtype=bool)
    mask[700:710] = False
    assert segments_of(stamps, mask) == [(0, 500), (500, 700), (710, 1000)]


def test_toml_is_a_smoother_config_with_origins(four_hours, tmp_path: Path) -> None:
    _, gyro, accel = four_hours
    values, why = imu_section(gyro, accel)
    assert set(values) == {
        "gyro_noise_density_radps_rthz",
        "accel_noise_density_mps2_rthz",
        "gyro_bias_walk_radps_rts",
        "accel_bias_walk_mps2_rts",
    }
    path = tmp_path / "imu.toml"
    path.write_text(imu_toml(values, why, 14400.0, 1), encoding="utf-8")
    cfg = load_smoother_config(path)
    assert cfg.imu.gyro_noise_density_radps_rthz == pytest.approx(
        values["gyro_noise_density_radps_rthz"], rel=1e-3
    )
    assert path.read_text(encoding="utf-8").count("# from allan") == 4


# --- free-inertial prediction ------------------------------------------------------------


def test_free_inertial_error_matches_monte_carlo_double_integration() -> None:
    """Integrate accelerometer white noise and gyro white noise (through the tilt) twice for
    many runs: the RMS horizontal error equals the model's."""
    rng = np.random.default_rng(7)
    rate, t_end, runs = 50.0, 30.0, 4000
    n = int(rate * t_end)
    dt = 1.0 / rate
    terms = ImuNoiseTerms(gyro_white_radps_rthz=3e-4, accel_white_mps2_rthz=5e-3)
    pos = np.zeros((runs, 2))
    for axis in range(2):
        a = rng.normal(0.0, terms.accel_white_mps2_rthz / np.sqrt(dt), (runs, n))
        w = rng.normal(0.0, terms.gyro_white_radps_rthz / np.sqrt(dt), (runs, n))
        tilt = np.cumsum(w, axis=1) * dt
        acc = a + G_MPS2 * tilt
        vel = np.cumsum(acc, axis=1) * dt
        pos[:, axis] = np.sum(vel, axis=1) * dt
    mc = float(np.sqrt(np.mean(np.sum(pos**2, axis=1))))
    assert mc == pytest.approx(float(horizontal_error_m(terms, t_end)), rel=0.04)


def test_held_to_the_road_error_matches_monte_carlo_dead_reckoning() -> None:
    """A car at a constant speed along x, held to the road: the velocity follows the heading
    (heading error = the gyro's white noise integrated), the speed comes from the forward
    accelerometer (white noise + gravity through the pitch error); the RMS horizontal error
    of many runs equals the model's, and is far below the free-inertial one."""
    rng = np.random.default_rng(11)
    rate, t_end, runs, v = 50.0, 30.0, 4000, 8.0
    n = int(rate * t_end)
    dt = 1.0 / rate
    terms = ImuNoiseTerms(
        gyro_white_radps_rthz=3e-4, accel_white_mps2_rthz=5e-3, gyro_bias_radps=2e-4
    )
    sd = terms.gyro_white_radps_rthz / np.sqrt(dt)
    heading = np.cumsum(rng.normal(0.0, sd, (runs, n)) + terms.gyro_bias_radps, axis=1) * dt
    pitch = np.cumsum(rng.normal(0.0, sd, (runs, n)) + terms.gyro_bias_radps, axis=1) * dt
    fwd_acc = rng.normal(0.0, terms.accel_white_mps2_rthz / np.sqrt(dt), (runs, n))
    speed_err = np.cumsum(fwd_acc + G_MPS2 * pitch, axis=1) * dt
    along = np.sum(speed_err, axis=1) * dt
    cross = np.sum(v * heading, axis=1) * dt  # small heading errors: sin ψ ≈ ψ
    mc = float(np.sqrt(np.mean(along**2 + cross**2)))
    model = float(horizontal_error_nhc_m(terms, t_end, v))
    assert mc == pytest.approx(model, rel=0.04)
    assert model < 0.75 * float(horizontal_error_m(terms, t_end))  # the cross-track axis tamed


def test_free_inertial_bias_terms_and_times() -> None:
    b = 1e-4
    terms = ImuNoiseTerms(0.0, 0.0, gyro_bias_radps=b)
    t = 20.0
    assert float(horizontal_error_m(terms, t)) == pytest.approx(
        np.sqrt(2.0) * G_MPS2 * b * t**3 / 6.0
    )
    t2 = time_within_s(terms, 2.0)
    assert float(horizontal_error_m(terms, t2)) == pytest.approx(2.0, rel=1e-6)
    assert time_within_s(terms, 10.0) > t2


# --- the command ---------------------------------------------------------------------------


def test_command_on_a_simulated_stationary_bag(tmp_path: Path, capsys) -> None:
    sim = simulate(static_config(600.0, 3))
    write_simulation(sim, tmp_path / "rest")
    out = tmp_path / "imu_noise.toml"
    code = main(
        [
            "allan",
            str(tmp_path / "rest" / "drive.bag"),
            "-o",
            str(out),
            "--plots",
            str(tmp_path / "plots"),
            "--quiet",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    # 10 min show the bias walk only vaguely: its value and 1-σ interval, written commented
    # (the user decides), the default stays.
    walk = next(ln for ln in text.splitlines() if "gyro_bias_walk_radps_rts" in ln)
    assert "1-σ" in walk and "uncertain" in walk and "the default stays" in walk
    toml = out.read_text()
    assert re.search(r"^# gyro_bias_walk_radps_rts = [0-9.e-]+  # from allan, 1-σ", toml, re.M)
    cfg = load_smoother_config(out)
    assert cfg.imu.gyro_noise_density_radps_rthz == pytest.approx(
        sim.cfg.imu.gyro_noise_density_radps_rthz, rel=WHITE_TOL
    )
    assert cfg.imu.gyro_bias_walk_radps_rts == ImuNoise().gyro_bias_walk_radps_rts
    # Kalibr's imu.yaml beside the TOML: the same white noise, the walk's uncertain value.
    kalibr = dict(
        ln.split("#")[0].split(":", 1)
        for ln in (tmp_path / "imu.yaml").read_text().splitlines()
        if ln and not ln.startswith("#")
    )
    kalibr = {k.strip(): v.strip() for k, v in kalibr.items()}
    assert set(kalibr) == {
        "accelerometer_noise_density", "accelerometer_random_walk", "gyroscope_noise_density",
        "gyroscope_random_walk", "rostopic", "update_rate",
    }  # fmt: skip
    assert float(kalibr["gyroscope_noise_density"]) == pytest.approx(
        cfg.imu.gyro_noise_density_radps_rthz, rel=1e-4
    )
    assert float(kalibr["update_rate"]) == pytest.approx(40.0, abs=0.1)
    for name in ("allan_gyro.png", "allan_accel.png", "allan.json", "report.html"):
        assert (tmp_path / "plots" / name).stat().st_size > 0
    assert main(["allan", str(tmp_path / "rest" / "drive.bag"), "-o", str(out)]) == 2
    assert "exists already" in capsys.readouterr().err


def test_command_refuses_a_drive_as_a_stationary_recording(
    tmp_path: Path, capsys, drives: Drives
) -> None:
    bag = str(drives.bag("circles", 150.0))
    assert main(["allan", bag, "-o", str(tmp_path / "x.toml"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "turns" in err and "--stationary-from" in err and err.count("\n") == 1
    # its rest intervals (10 s at the start, 5 s at the end) are usable
    assert main(["allan", "--stationary-from", bag, "-o", str(tmp_path / "y.toml"), "--quiet"]) == 0


def test_command_needs_an_input(tmp_path: Path, capsys) -> None:
    assert main(["allan", "-o", str(tmp_path / "x.toml")]) == 2
    assert "--stationary-from" in capsys.readouterr().err


@pytest.mark.real
@pytest.mark.parametrize("name", ["idle_car", "engine_on"])
def test_real_parked_recordings(real_dir: Path, tmp_path: Path, capsys, name: str) -> None:
    """17 s / 37 s parked: the white noise is determined, the bias walk is not (and said:
    not shown, or shown with its interval but left to the user)."""
    out = tmp_path / "imu.toml"
    rec = real_dir / "olive326-2025-11-19" / name
    assert main(["allan", str(rec), "-o", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    data = tomllib.loads(out.read_text(encoding="utf-8"))["imu"]
    assert set(data) == {"gyro_noise_density_radps_rthz", "accel_noise_density_mps2_rthz"}
    # the VN-100's datasheet white noise or more (vibration), never less
    assert 5e-5 < data["gyro_noise_density_radps_rthz"] < 5e-3
    assert 1.2e-3 < data["accel_noise_density_mps2_rthz"] < 0.1
    for key in ("gyro_bias_walk_radps_rts", "accel_bias_walk_mps2_rts"):
        line = next(ln for ln in text.splitlines() if key in ln)
        # not shown, or shown with its interval but too uncertain to use unasked
        assert "the default stays" in line and ("not determined" in line or "1-σ" in line)
    assert "1-2 h" in text


@pytest.mark.real
def test_the_fit_matches_drive1s_stops(real_dir: Path) -> None:
    """drive1's 115 s of stops (the car rocking, the engine idling): one set of segments
    makes the whole curve (no jump where short stops drop out), the model with its
    Gauss-Markov humps stays within 1.5× of the curve over τ 0.05-2 s on every axis (the
    four lines alone missed by 3-10×), and the figure's legend names only drawn lines."""
    from gnss_ins.allan.model import read_rest
    from gnss_ins.config.common import Config
    from gnss_ins.report.allan import allan_figure

    drive = real_dir / "freecode23-2024-03-24" / "drive1" / "drive1.bag"
    gyro, accel = analyse(read_rest([], [drive], Config()).segments, 40.0)
    worst = 1.0
    for fit in (*gyro, *accel):
        c = fit.curve
        ratio = fit.model_adev / c.adev
        band = (c.tau_s >= 0.05) & (c.tau_s <= 2.0)
        worst = max(worst, float(np.max(np.maximum(ratio, 1 / ratio)[band])))
        slope = np.diff(np.log(c.adev[1:])) / np.diff(np.log(c.tau_s[1:]))  # past τ₀
        assert np.all(np.abs(slope) < 1.3), fit.label  # no cliff (measured ≤ 1.15; it was 8)
    assert worst < 1.5  # measured 1.46
    assert any(f.shown("G1") is not None for f in (*gyro, *accel))  # the humps
    for fits in (gyro, accel):
        ax = allan_figure(fits, "x").axes[0]
        styles = {str(ln.get_label()): ln for ln in ax.get_lines()}
        for text in (t.get_text() for t in ax.get_legend().get_texts()):
            assert text in styles  # named, drawn
        if all(f.shown("K") is None for f in fits):
            assert not any("bias walk" in t.get_text() for t in ax.get_legend().get_texts())


def test_a_hump_the_four_lines_cannot_draw_is_fitted_and_a_poor_fit_warned() -> None:
    """White noise plus a Gauss-Markov rate (σ 2e-3, T 0.3 s): the four lines miss the hump,
    the fit adds it (T within a grid step), and the fit then holds the curve."""
    rng = np.random.default_rng(5)
    rate, n, T, sg = 40.0, 40 * 1200, 0.3, 2e-3
    phi = np.exp(-1.0 / (rate * T))
    drive = rng.normal(0.0, sg * np.sqrt(1 - phi**2), n)
    gm = np.zeros(n)
    for i in range(1, n):
        gm[i] = phi * gm[i - 1] + drive[i]
    white = rng.normal(0.0, 1e-4 * np.sqrt(rate), n)
    fit = fit_axis([gm + white], rate, "gyro x", "rad/s")
    g = fit.terms["G1"]
    assert g.value is not None and g.time_s is not None
    assert g.value == pytest.approx(sg, rel=0.15) and g.time_s == pytest.approx(T, rel=0.25)
    ratio = fit.model_adev / fit.curve.adev
    short = fit.curve.tau_s <= 20.0  # beyond, a 20-min record's few degrees of freedom
    assert np.max(np.maximum(ratio, 1 / ratio)[short]) < 1.15 and not fit.warnings


def test_the_command_says_each_axis_and_the_report(tmp_path: Path) -> None:
    """Hours at rest take seconds per axis: a progress line before each, and before the
    figures and the report (the command is never silent for long)."""
    from gnss_ins.runs.allan import run_allan

    write_simulation(simulate(static_config(300.0, 5)), tmp_path / "rest")
    lines: list[str] = []
    run_allan(
        [tmp_path / "rest" / "drive.bag"],
        tmp_path / "imu.toml",
        plots_dir=tmp_path / "plots",
        progress=lines.append,
    )
    axes = [f"Allan deviation and fit: {s} {a}" for s in ("gyro", "accel") for a in "xyz"]
    at = [lines.index(a) for a in axes]
    assert at == sorted(at) and lines[at[0] - 1].startswith("Allan deviation of 300 s")
    assert lines[-1] == f"drawing the figures and the report in {tmp_path / 'plots'}"
