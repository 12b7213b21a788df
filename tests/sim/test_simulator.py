"""The simulator against its own truth: kinematics, noiseless sensors, error statistics."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from gnss_ins.config.common import dataclass_from_dict
from gnss_ins.config.sim import (
    GnssConfig,
    ImuConfig,
    ScenarioConfig,
    SimConfig,
    TerrainConfig,
    VehicleConfig,
    load_sim_config,
)
from gnss_ins.conventions import GAUSS_TO_TESLA, enu_R_flu_from_vn_ypr, frd_to_flu
from gnss_ins.errors import ConfigError, OutputError
from gnss_ins.io.load import load_recording
from gnss_ins.io.trajectory import TRAJECTORY_COLUMNS, read_trajectory_csv
from gnss_ins.runs.inspect import format_text, inspect_inputs
from gnss_ins.runs.simulate import simulate_command
from gnss_ins.sim.kinematics import Kinematics, point_kinematics
from gnss_ins.sim.scenario import build_scenario
from gnss_ins.sim.simulate import as_read, simulate, write_simulation
from tests.sim.strapdown import integrate


def _cfg(
    kind: str = "city", duration: float = 120.0, rate: float = 40.0, **sections: object
) -> SimConfig:
    base = SimConfig(
        scenario=dataclasses.replace(ScenarioConfig(), kind=kind, duration_s=duration),
        imu=dataclasses.replace(ImuConfig(), rate_hz=rate),
    )
    return dataclasses.replace(base, **sections)  # type: ignore[arg-type]


HILLY = TerrainConfig(grade_max_deg=2.0, roll_per_lateral_accel_deg=0.5)


SLIPPING = dataclasses.replace(VehicleConfig(), rear_slip_s=0.03)


@pytest.mark.parametrize(
    ("terrain", "vehicle"),
    [(TerrainConfig(), VehicleConfig()), (HILLY, VehicleConfig()), (HILLY, SLIPPING)],
    ids=["planar", "hilly", "hilly-slipping"],
)
def test_kinematics_are_self_consistent(terrain: TerrainConfig, vehicle: VehicleConfig) -> None:
    """v = dp/dt, R·f − g = dv/dt and ω = vee(Rᵀ dR/dt) at a lever-armed point."""
    cfg = _cfg("city", 200.0, terrain=terrain, vehicle=vehicle)
    path, plan = build_scenario(cfg)
    kin = Kinematics(cfg, path, plan)
    dt = 0.002
    t = np.arange(0.0, 200.0, dt)
    m = kin.motion(t)
    g = 9.80
    f, v, p = point_kinematics(m, np.array([0.3, 0.1, 0.2]), g)
    v_num = (p[2:] - p[:-2]) / (2 * dt)
    a_num = (v[2:] - v[:-2]) / (2 * dt)
    a_f = (m.enu_R_body @ f[..., None])[..., 0][1:-1] + np.array([0.0, 0.0, -g])
    # Central differences are exact to O(dt²) except at the few kinks of jerk.
    assert np.percentile(np.abs(v_num - v[1:-1]).max(axis=1), 99.9) < 1e-5
    assert np.percentile(np.abs(a_num - a_f).max(axis=1), 99.9) < 1e-4
    Rd = (m.enu_R_body[2:] - m.enu_R_body[:-2]) / (2 * dt)
    W = np.swapaxes(m.enu_R_body[1:-1], 1, 2) @ Rd
    w_num = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
    assert np.percentile(np.abs(w_num - m.omega_body_radps[1:-1]).max(axis=1), 99.9) < 1e-5


def test_steady_circle_has_the_lever_arm_terms() -> None:
    """On a circle at constant speed the IMU at x_c ahead feels −ω²x_c along x, s·ω across."""
    cfg = _cfg("circles", 150.0, vehicle=dataclasses.replace(VehicleConfig(), x_c_m=0.5))
    path, plan = build_scenario(cfg)
    kin = Kinematics(cfg, path, plan)
    t = np.array([60.0, 80.0])
    m = kin.motion(t)
    f, _, _ = point_kinematics(m, np.array([0.5, 0.0, 0.0]), 9.8)
    w = 5.0 / 20.0
    assert f[:, 0] == pytest.approx(-(w**2) * 0.5, abs=1e-9)
    assert f[:, 1] == pytest.approx(5.0 * w, abs=1e-9)
    assert f[:, 2] == pytest.approx(9.8, abs=1e-9)
    assert m.omega_body_radps[:, 2] == pytest.approx(w, abs=1e-12)


def test_the_rear_axle_slips_outward_in_proportion_to_the_lateral_acceleration() -> None:
    """City drive, 0.03 s of slip: the centre's lateral velocity in the car's axes is
    −0.03 s × s²κ (to the right in left turns, ω_z > 0); without slip it is nil."""
    for slip in (0.0, 0.03):
        cfg = _cfg("city", 200.0, vehicle=dataclasses.replace(VehicleConfig(), rear_slip_s=slip))
        path, plan = build_scenario(cfg)
        kin = Kinematics(cfg, path, plan)
        t = np.arange(0.0, 200.0, 0.05)
        m = kin.motion(t)
        u = np.einsum("nji,nj->ni", m.enu_R_body, m.v_cor_enu_mps)  # centre, car axes
        sigma, s, _ = plan.evaluate(t)
        _, kappa, _ = path.evaluate(sigma)
        np.testing.assert_allclose(u[:, 1], -slip * s**2 * kappa, atol=1e-12)
        np.testing.assert_allclose(np.hypot(u[:, 0], u[:, 1]), s, atol=1e-12)
        turning = m.omega_body_radps[:, 2] > 0.2
        assert turning.sum() > 50
        if slip:
            assert np.all(u[turning, 1] < -0.01)  # outward of the left turns
        else:
            assert np.abs(u[:, 1]).max() < 1e-12


def test_a_slip_no_tyre_holds_is_one_line() -> None:
    cfg = _cfg("city", 120.0, vehicle=dataclasses.replace(VehicleConfig(), rear_slip_s=0.9))
    with pytest.raises(ConfigError, match=r"vehicle\.rear_slip_s = 0\.9 s .* hundredths"):
        simulate(cfg)


MOUNTED = dataclasses.replace(
    VehicleConfig(), imu_mount_yaw_deg=-7.0, imu_mount_pitch_deg=2.0, imu_mount_roll_deg=1.0
)


@pytest.mark.parametrize(
    ("rate", "tol_m", "vehicle"),
    [
        (100.0, 0.02, VehicleConfig()),
        (400.0, 0.002, VehicleConfig()),
        (100.0, 0.02, MOUNTED),
        (100.0, 0.02, SLIPPING),
    ],
    ids=["100Hz", "400Hz", "100Hz-mounted", "100Hz-slipping"],
)
def test_noiseless_imu_integrates_to_the_truth(
    rate: float, tol_m: float, vehicle: VehicleConfig
) -> None:
    """Strapdown from the true initial state reproduces the truth, converging with rate;
    with a turned IMU the truth is the IMU's attitude, and the sensor measures in its axes."""
    cfg = _cfg("city", 120.0, rate, terrain=HILLY, vehicle=vehicle)
    r = simulate(cfg, noiseless=True)
    imu, tr = r.recording.imu, r.truth
    assert imu is not None
    ts = (imu.stamp_ns - imu.stamp_ns[0]) / 1e9
    R0 = enu_R_flu_from_vn_ypr(tr.heading_deg[0], tr.pitch_deg[0], tr.roll_deg[0])
    gyro, accel = frd_to_flu(imu.gyro_radps), frd_to_flu(imu.accel_mps2)  # bag frame is FRD
    R, v, p = integrate(
        ts, gyro, accel, R0, tr.vel_enu_mps[0], tr.enu_m[0], r.params["gravity_mps2"]
    )
    assert np.max(np.abs(p - tr.enu_m)) < tol_m
    assert np.max(np.abs(v - tr.vel_enu_mps)) < tol_m / 10
    heading = np.degrees(np.arctan2(R[:, 0, 0], R[:, 1, 0])) % 360
    dh = (heading - tr.heading_deg + 180) % 360 - 180
    assert np.max(np.abs(dh)) < 0.01


def test_mounting_turns_the_imu_in_the_car() -> None:
    """The IMU's heading is the car's course turned by the mounting; the estimators'
    (yaw, pitch) of truth.json are the car's axis seen from the IMU."""
    r = simulate(_cfg("city", 120.0, vehicle=MOUNTED), noiseless=True)
    tr = r.truth
    speed = np.hypot(tr.vel_enu_mps[:, 0], tr.vel_enu_mps[:, 1])
    cruise = speed > 8.0  # straights at speed: the IMU's velocity is along the car's axis
    course = np.degrees(np.arctan2(tr.vel_enu_mps[:, 0], tr.vel_enu_mps[:, 1]))
    d = (tr.heading_deg - course + 180) % 360 - 180
    mount = r.params["imu_mounting"]
    # IMU x clockwise of the car's axis by the mounting yaw (x_c·ω shifts the course in turns)
    assert np.median(d[cruise]) == pytest.approx(mount["mount_yaw_deg"], abs=0.05)
    assert mount["mount_yaw_deg"] == pytest.approx(-7.0, abs=0.2)
    assert mount["mount_pitch_deg"] == pytest.approx(2.0, abs=0.2)
    C = np.array(mount["car_R_imu"])
    arm = np.array(r.params["imu_p_antenna_m"])
    assert C @ arm == pytest.approx(r.params["body_p_antenna_m"], abs=1e-12)


def test_scale_and_axis_errors_are_in_the_gyro() -> None:
    """Regressing the gyro on the truth's own rate (differentiated attitude) finds K."""
    imu_cfg = dataclasses.replace(ImuConfig(), gyro_scale_sigma=0.02)
    r = simulate(_cfg("city", 300.0, imu=imu_cfg))
    tr, imu = r.truth, r.recording.imu
    assert imu is not None
    R = enu_R_flu_from_vn_ypr(tr.heading_deg, tr.pitch_deg, tr.roll_deg)
    dt = 1.0 / imu_cfg.rate_hz
    dR = np.swapaxes(R[:-2], -1, -2) @ R[2:]  # rotation over 2 dt, centred
    w = np.stack(
        [dR[:, 2, 1] - dR[:, 1, 2], dR[:, 0, 2] - dR[:, 2, 0], dR[:, 1, 0] - dR[:, 0, 1]], -1
    )
    w = w / 2 / (2 * dt)
    gyro = frd_to_flu(imu.gyro_radps)[1:-1]
    X = np.column_stack([w, np.ones(len(w))])
    K_fit = np.linalg.lstsq(X, gyro, rcond=None)[0][:3].T
    K = np.array(r.params["imu_errors"]["gyro_K"])
    # A level drive turns about z only: the yaw rate's column of K is what shows.
    assert abs(K[2, 2] - 1) > 0.01  # the drawn scale error is there
    assert K_fit[:, 2] == pytest.approx(K[:, 2], abs=3e-3)


def test_noiseless_magnetometer_gives_the_true_heading() -> None:
    cfg = _cfg("circles", 150.0)
    r = simulate(cfg, noiseless=True)
    mag = r.recording.mag
    assert mag is not None
    m_meas = frd_to_flu(mag.field_t) * GAUSS_TO_TESLA  # written FRD, gauss
    A = np.array(r.params["mag"]["soft_iron"])
    b = np.array(r.params["mag"]["hard_iron_t"])
    m_cal = np.linalg.solve(A, (m_meas - b).T).T
    heading = (np.degrees(np.arctan2(m_cal[:, 1], m_cal[:, 0])) + r.params["declination_deg"]) % 360
    dh = (heading - r.truth.heading_deg + 180) % 360 - 180
    assert np.max(np.abs(dh)) < 1e-6
    # Uncalibrated, the same drive is off by degrees: the distortion is really there.
    raw = (np.degrees(np.arctan2(m_meas[:, 1], m_meas[:, 0])) + r.params["declination_deg"]) % 360
    assert np.max(np.abs((raw - r.truth.heading_deg + 180) % 360 - 180)) > 5


def test_imu_noise_and_bias_statistics() -> None:
    quiet = dataclasses.replace(VehicleConfig(), vibration_idle_accel_mps2=0.0,
                                vibration_moving_accel_mps2=0.0, vibration_idle_gyro_radps=0.0,
                                vibration_moving_gyro_radps=0.0)  # fmt: skip
    cfg = _cfg("circles", 600.0, vehicle=quiet)
    r = simulate(cfg)
    imu, c = r.recording.imu, r.clean
    assert imu is not None
    gyro, accel = frd_to_flu(imu.gyro_radps), frd_to_flu(imu.accel_mps2)
    ic = cfg.imu
    n_g = gyro - c.gyro_radps - c.gyro_bias_radps
    n_a = accel - c.accel_mps2 - c.accel_bias_mps2
    sg = ic.gyro_noise_density_radps_rthz * np.sqrt(ic.rate_hz)
    sa = ic.accel_noise_density_mps2_rthz * np.sqrt(ic.rate_hz)
    # 24001 samples per axis: the sample std is within ~1 % of σ (3 % allowed).
    assert np.std(n_g, axis=0) == pytest.approx([sg] * 3, rel=0.03)
    assert np.std(n_a, axis=0) == pytest.approx([sa] * 3, rel=0.03)
    assert np.abs(np.mean(n_g, axis=0)).max() < 4 * sg / np.sqrt(len(n_g))
    # Bias random walk: increments over 1 s have std walk·1 s^½.
    db = np.diff(c.gyro_bias_radps[:: int(ic.rate_hz)], axis=0)
    assert np.std(db) == pytest.approx(ic.gyro_bias_walk_radps_rts, rel=0.1)
    # Biases differ between seeds and are of the configured size (6 draws: loose bound).
    assert 0 < np.abs(c.gyro_bias_radps[0]).max() < 4 * ic.gyro_bias_sigma_radps


def test_gnss_error_statistics() -> None:
    gn = dataclasses.replace(GnssConfig(), outlier_probability=0.02, first_fix_count=0)
    cfg = _cfg("circles", 7200.0, rate=1.0, gnss=gn)
    r = simulate(cfg)
    err = r.clean.gnss_error_enu_m
    outliers = {int(o["fix_time_s"]) for o in r.params["gnss"]["outliers"]}
    clean = np.array([i not in outliers for i in range(len(err))])
    e = err[clean]
    sh = np.hypot(gn.correlated_sigma_h_m, gn.white_sigma_h_m)
    sv = np.hypot(gn.correlated_sigma_v_m, gn.white_sigma_v_m)
    # 7200 s / 60 s correlation time: ~60 independent values per axis, std within ~25 %.
    assert np.std(e[:, :2]) == pytest.approx(sh, rel=0.25)
    assert np.std(e[:, 2]) == pytest.approx(sv, rel=0.3)
    # Correlation over one step ≈ exp(-1/60) (white part lowers it a little).
    rho = np.corrcoef(e[:-1, 0], e[1:, 0])[0, 1]
    expect = (gn.correlated_sigma_h_m**2 * np.exp(-1 / 60)) / sh**2
    assert rho == pytest.approx(expect, abs=0.03)
    # Outliers: binomial(7201, 0.02) = 144 ± 12; sizes in the configured range.
    assert 100 < len(outliers) < 190
    big = np.hypot(err[~clean, 0], err[~clean, 1])
    assert big.min() > gn.outlier_min_m - 8 and big.max() < gn.outlier_max_m + 8
    # Latency: every stamp is the fix instant plus latency within the jitter.
    gnss = r.recording.gnss
    assert gnss is not None
    t0 = r.truth.stamp_ns[0]
    lag = (gnss.stamp_ns - t0) / 1e9 - np.round((gnss.stamp_ns - t0) / 1e9 - gn.latency_s)
    assert np.all(np.abs(lag - gn.latency_s) <= gn.latency_jitter_s + 1e-9)


def test_outages_and_first_fix_jump() -> None:
    gn = dataclasses.replace(GnssConfig(), outages=((30.0, 20.0), (80.0, 5.0)))
    r = simulate(_cfg("circles", 150.0, gnss=gn))
    gnss = r.recording.gnss
    assert gnss is not None
    fix_t = (gnss.stamp_ns - r.truth.stamp_ns[0]) / 1e9 - gn.latency_s
    assert not np.any((fix_t > 29.9) & (fix_t < 49.9)) and not np.any(
        (fix_t > 79.9) & (fix_t < 84.9)
    )
    assert r.params["gnss"]["fixes_total"] - r.params["gnss"]["fixes_written"] == 25
    e = r.clean.gnss_error_enu_m
    assert np.allclose(e[:3, 0] - e[3, 0], gn.first_fix_offset_m[0], atol=15)


def test_simulated_bag_reads_through_inspect(tmp_path: Path) -> None:
    summary = simulate_command(tmp_path / "sim", scenario="city", duration_s=120.0, seed=4)
    assert "simulated city drive: 120 s" in summary
    report = inspect_inputs([tmp_path / "sim" / "drive.bag"])
    streams = {s["role"]: s for s in report["inputs"][0]["streams"]}
    assert streams["imu"]["samples"] == 4801 and streams["imu"]["rate_hz"] == pytest.approx(40.0)
    assert streams["gps"]["samples"] == 121
    dec = {d["name"]: d["value"] for d in streams["mag"]["decisions"]}
    assert dec["mag_unit"] == "gauss" and dec["imu_frame"] == "frd"
    assert streams["imu"]["counts"] == {"raw_ok": 4801}
    assert report["inputs"][0]["stationary_intervals"][0]["start_s"] == 0.0
    # The reader turns it back into body FLU / tesla equal to the simulator's own output.
    rec = load_recording([tmp_path / "sim" / "drive.bag"])
    assert rec.mag is not None and rec.imu is not None
    assert 40e-6 < np.median(np.linalg.norm(rec.mag.field_t, axis=1)) < 60e-6
    assert rec.imu.accel_mps2[:40, 2].mean() == pytest.approx(9.80, abs=0.05)


def test_outputs_contract(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    simulate_command(out, scenario="circles", duration_s=60.0)
    truth, extra = read_trajectory_csv(out / "truth.csv")
    assert (out / "truth.csv").read_text().startswith(",".join(TRAJECTORY_COLUMNS))
    assert len(truth) == 2401 and "gyro_bias_x_radps" in extra
    assert np.all((truth.heading_deg >= 0) & (truth.heading_deg < 360))
    params = json.loads((out / "truth.json").read_text())
    for key in (
        "x_c_m",
        "body_p_antenna_m",
        "mag",
        "declination_deg",
        "imu_bias",
        "gnss",
        "seed",
        "config",
    ):
        assert key in params
    assert -15.0 < params["declination_deg"] < -13.0  # Boston, 2024
    with pytest.raises(OutputError, match="not empty"):
        simulate_command(out, scenario="circles", duration_s=60.0)
    simulate_command(out, scenario="circles", duration_s=30.0, overwrite=True)


def test_city_loop_returns_near_start_and_obeys_limits() -> None:
    cfg = load_sim_config(None, "city")
    r = simulate(cfg, noiseless=True)
    speed = np.linalg.norm(r.truth.vel_enu_mps, axis=1)
    assert speed.max() <= cfg.scenario.city.speed_max_mps + 0.5
    # Each loop closes on its start: the car passes within a sample step of it again.
    t = (r.truth.stamp_ns - r.truth.stamp_ns[0]) / 1e9
    later = t > 100.0
    assert np.min(np.hypot(r.truth.enu_m[later, 0], r.truth.enu_m[later, 1])) < 0.5
    turns = np.abs(np.diff(np.unwrap(np.radians(r.truth.heading_deg))))
    assert turns.sum() > np.radians(2 * 360)  # loops of six 90° turns
    stops = np.flatnonzero(np.diff((speed < 0.01).astype(int)) == 1)
    assert len(stops) >= 3  # stops at lights
    assert r.truth.stamp_ns[-1] - r.truth.stamp_ns[0] == int(cfg.scenario.duration_s * 1e9)


def test_configs_load_and_reject_unknown_keys(tmp_path: Path) -> None:
    for name in ("circles", "city"):
        assert load_sim_config(None, name).scenario.kind == name
    hills = load_sim_config(None, "hills")
    assert hills.scenario.kind == "city" and hills.terrain.grade_max_deg == 2.0
    assert hills.scenario == load_sim_config(None, "city").scenario  # the same blocks
    mounted = load_sim_config(None, "mounted")
    assert mounted.scenario == hills.scenario and mounted.vehicle.imu_mount_yaw_deg == -7.0
    bad = tmp_path / "bad.toml"
    bad.write_text("[imu]\nrate = 40\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: unknown key imu\.rate"):
        load_sim_config(bad)
    with pytest.raises(ConfigError, match=r"scenario\.kind = 'highway' must be one of"):
        dataclass_from_dict(SimConfig, {"scenario": {"kind": "highway"}}, "x.toml")


def test_flu_tesla_output_reads_back_the_same(tmp_path: Path) -> None:
    """A bag in FLU / tesla (ROS conventions) reads to the same series as the FRD / gauss one."""
    from gnss_ins.config.sim import MagConfig
    from gnss_ins.sim.simulate import write_simulation

    base = _cfg("circles", 40.0)
    ros = dataclasses.replace(
        base,
        imu=dataclasses.replace(base.imu, output_frame="flu"),
        mag=dataclasses.replace(MagConfig(), unit="tesla"),
    )
    recs = []
    for name, cfg in (("vn", base), ("ros", ros)):
        write_simulation(simulate(cfg), tmp_path / name)
        recs.append(load_recording([tmp_path / name / "drive.bag"]))
    a, b = recs
    assert a.imu is not None and b.imu is not None and a.mag is not None and b.mag is not None
    assert np.allclose(a.imu.accel_mps2, b.imu.accel_mps2, atol=1e-12)
    assert np.allclose(a.mag.field_t, b.mag.field_t, atol=1e-15)
    mag_rep = b.report.stream("mag")
    assert mag_rep is not None
    dec = {d.name: d.value for d in mag_rep.decisions}
    assert dec["imu_frame"] == "flu" and dec["mag_unit"] == "tesla"


def test_magnetometer_noise_statistics() -> None:
    r = simulate(_cfg("circles", 300.0))
    mag = r.recording.mag
    assert mag is not None
    noise = frd_to_flu(mag.field_t) * GAUSS_TO_TESLA - r.clean.mag_t - r.clean.mag_disturbance_t
    cfg = r.cfg
    sigma = cfg.mag.noise_density_t_rthz * np.sqrt(cfg.imu.rate_hz)
    assert np.std(noise, axis=0) == pytest.approx([sigma] * 3, rel=0.05)
    # The disturbance: Gauss-Markov at the configured σ and τ (a long drive for its std).
    d = simulate(_cfg("circles", 3600.0)).clean.mag_disturbance_t
    assert np.std(d) == pytest.approx(cfg.mag.disturbance_sigma_t, rel=0.2)
    lag = round(cfg.mag.disturbance_time_s * cfg.imu.rate_hz)  # one correlation time
    rho = np.mean([np.corrcoef(d[:-lag, k], d[lag:, k])[0, 1] for k in range(3)])
    assert rho == pytest.approx(np.exp(-1.0), abs=0.1)


@pytest.mark.parametrize(
    ("argv", "toml", "short_by"),
    [
        (["--duration", "5"], "", "by 10 s"),  # the default circles: 10 s at rest first
        (["--scenario", "city", "--duration", "5"], "", "by 10 s"),
        (
            ["--scenario", "city"],
            "[scenario]\nduration_s = 120.0\nstationary_start_s = 200.0\n",
            "by 85 s",
        ),
    ],
)
def test_a_drive_too_short_for_its_scenario_is_one_line(
    argv: list[str], toml: str, short_by: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 21: these printed "config error: internal: cannot cover distance at zero speed"
    (city), or wrote a circles drive that never moved (0 m)."""
    from gnss_ins.cli import main

    if toml:
        (tmp_path / "short.toml").write_text(toml, encoding="utf-8")
        argv = [*argv, "--config", str(tmp_path / "short.toml")]
    assert main(["simulate", "-o", str(tmp_path / "sim"), "--quiet", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "internal" not in err, err
    assert "too short for the" in err and short_by in err and "--duration" in err
    assert not (tmp_path / "sim").exists()


def test_in_range_glitches_change_only_their_samples(tmp_path: Path) -> None:
    """``imu.glitch_count`` single samples of ±140 m/s² on one axis (or ±3 rad/s on a gyro
    axis), from their own random stream: every other value of the drive is unchanged, each
    glitch sits between unglitched neighbours, truth.json lists them, and the reader drops
    exactly these samples."""
    cfg = _cfg("city", 120.0)
    on = dataclasses.replace(
        cfg, imu=dataclasses.replace(cfg.imu, glitch_count=8, glitch_gyro_radps=3.0)
    )
    a, b = simulate(cfg), simulate(on)
    assert "imu_glitches" not in a.params
    listed = b.params["imu_glitches"]
    assert len(listed) == 8 and {g["sensor"] for g in listed} == {"accel", "gyro"}
    ia, ib = a.recording.imu, b.recording.imu
    assert ia is not None and ib is not None
    frd = {"x": 0, "y": 1, "z": 2}
    changed = np.zeros((len(ia), 6), dtype=bool)
    for g in listed:
        i, k = g["sample"], frd[g["axis_flu"]] + (3 if g["sensor"] == "gyro" else 0)
        changed[i, k] = True
        sensor = ib.accel_mps2 if g["sensor"] == "accel" else ib.gyro_radps
        value = sensor[i, frd[g["axis_flu"]]] * (1 if g["axis_flu"] == "x" else -1)  # FRD
        assert value == g["value"] and abs(value) == (140.0 if g["sensor"] == "accel" else 3.0)
        assert g["stamp_ns"] == ib.stamp_ns[i]
    both_a = np.hstack([ia.accel_mps2, ia.gyro_radps])
    both_b = np.hstack([ib.accel_mps2, ib.gyro_radps])
    assert np.array_equal(both_a[~changed], both_b[~changed])
    samples = sorted(g["sample"] for g in listed)
    assert min(np.diff(samples)) >= 3 and samples[0] > 0 and samples[-1] < len(ia) - 1
    assert ia.raw != ib.raw and sum(x != y for x, y in zip(ia.raw, ib.raw, strict=True)) == 8
    ma, mb = a.recording.mag, b.recording.mag
    assert ma is not None and mb is not None and np.array_equal(ma.field_t, mb.field_t)
    ga, gb = a.recording.gnss, b.recording.gnss
    assert ga is not None and gb is not None and np.array_equal(ga.lat_deg, gb.lat_deg)
    assert np.array_equal(a.truth.enu_m, b.truth.enu_m)
    assert "imu_glitches" not in simulate(on, noiseless=True).params

    bag = write_simulation(b, tmp_path / "sim")["bag"]
    rec = load_recording([bag])
    imu = rec.report.stream("imu")
    assert imu is not None and imu.counts["imu_glitches_dropped"] == 8
    assert rec.imu is not None and len(rec.imu) == len(ib) - 8
    assert not np.isin(rec.imu.stamp_ns, [g["stamp_ns"] for g in listed]).any()
    direct = as_read(b)  # without a bag: the same samples left out
    assert direct.imu is not None and np.array_equal(direct.imu.stamp_ns, rec.imu.stamp_ns)
    # the reader's own note, the source named "simulator"
    (bag_note,) = [n for n in rec.report.notes if "single-sample IMU glitches" in n]
    said = bag_note[bag_note.index("8 single-sample IMU glitches dropped") :]
    assert direct.report.notes[-1] == f"simulator: {said}"
    report = inspect_inputs([bag])
    streams = {s["role"]: s for s in report["inputs"][0]["streams"]}
    assert streams["imu"]["counts"]["imu_glitches_dropped"] == 8
    text = format_text(report)
    assert "imu_glitches_dropped 8" in text and "8 single-sample IMU glitches dropped" in text

    many = dataclasses.replace(cfg, imu=dataclasses.replace(cfg.imu, glitch_count=2000))
    with pytest.raises(ConfigError, match=r"imu\.glitch_count = 2000 glitches do not fit 4801"):
        simulate(many)
