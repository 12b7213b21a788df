"""The baseline on simulated drives with known truth: heading, x_c, latency, outputs.

Named tolerances below are a few times the scatter seen over seeds 1-5 of the 600 s city
drive (see the numbers in each comment); the simulator's IMU has VN-100 noise, vibration
and biases, its GPS correlated errors, outliers, bad first fixes and 0.25 s of latency.
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gnss_ins.baseline.calibration import resolve_calibration
from gnss_ins.baseline.core import BaselineResult, compute_baseline
from gnss_ins.baseline.gps import Outage
from gnss_ins.baseline.yaw import wrap180
from gnss_ins.calib.magcal import MagCalibration
from gnss_ins.config.baseline import BaselineConfig
from gnss_ins.errors import CalibrationError, InputError, OutputError, TopicError
from gnss_ins.io.trajectory import TRAJECTORY_COLUMNS, read_trajectory_csv
from gnss_ins.recording import Recording
from gnss_ins.runs.baseline import FIGURES, run_baseline
from gnss_ins.series import GnssSeries, ImuSeries, MagSeries, Trajectory

X_C_TOL_M = 0.02  # |x_c − 0.30|: 0.2949-0.3007 m (SE 0.0014-0.013) over seeds 1-5
LATENCY_TOL_S = 0.05  # estimated GPS latency: 0.242-0.280 s for a true 0.25 s
MOUNT_TOL_DEG = 0.5  # the simulated IMU is on the car's axis: |yaw| ≤ 0.025°
SPEED_RMS_TOL_MPS = 0.3  # corrected speed − truth: 0.009-0.13 m/s RMS
HEADING_TOL_DEG = 1.0  # complementary − truth while moving: 0.03-0.11° RMS (raw: 14-15°)


@pytest.fixture(scope="module")
def city(sim_city_rec: Recording, sim_cal: MagCalibration) -> BaselineResult:
    return compute_baseline(sim_city_rec, sim_cal, BaselineConfig())


def _truth(sim_city: tuple[Path, dict[str, Any]]) -> Trajectory:
    traj, _ = read_trajectory_csv(sim_city[0].parent / "truth.csv")
    return traj


def _heading_rms(h: np.ndarray, truth: Trajectory, moving: np.ndarray) -> float:
    return float(np.sqrt(np.mean(wrap180(h - truth.heading_deg)[moving] ** 2)))


def test_complementary_heading_beats_the_raw_magnetometer(
    city: BaselineResult, sim_city: tuple[Path, dict[str, Any]]
) -> None:
    truth = _truth(sim_city)
    assert np.array_equal(truth.stamp_ns, city.stamp_ns)
    moving = np.linalg.norm(truth.vel_enu_mps, axis=1) > 1.0
    raw = _heading_rms(city.heading.raw_mag, truth, moving)
    comp = _heading_rms(city.heading.complementary, truth, moving)
    gyro = _heading_rms(city.heading.gyro, truth, moving)
    assert raw > 10.0  # the soft and hard iron
    assert comp < 0.1 * raw and comp < HEADING_TOL_DEG
    assert comp < gyro  # the magnetometer removes the gyro's drift
    assert city.declination_deg == pytest.approx(sim_city[1]["declination_deg"], abs=1e-3)


def test_x_c_is_recovered(city: BaselineResult, sim_city: tuple[Path, dict[str, Any]]) -> None:
    true_x_c = sim_city[1]["x_c_m"]
    assert abs(city.x_c.x_c_m - true_x_c) < X_C_TOL_M
    assert abs(city.x_c.x_c_m - true_x_c) < 3 * city.x_c.se_m
    assert city.x_c.se_m > city.x_c.se_naive_m  # correlated samples
    assert city.agreement.correlation > 0.99
    assert city.agreement.slope == pytest.approx(1.0, abs=0.05)


def test_latency_mount_and_speed(
    city: BaselineResult, sim_city: tuple[Path, dict[str, Any]]
) -> None:
    n = city.numbers
    assert n["gps"]["latency_s"] == pytest.approx(
        sim_city[1]["gnss"]["latency_s"], abs=LATENCY_TOL_S
    )
    assert abs(city.mount.yaw_deg) < MOUNT_TOL_DEG
    truth = _truth(sim_city)
    speed = np.linalg.norm(truth.vel_enu_mps[:, :2], axis=1)
    assert np.sqrt(np.mean((city.speed_corrected_mps - speed) ** 2)) < SPEED_RMS_TOL_MPS
    assert np.all(city.speed_corrected_mps >= 0.0)


def test_bad_fixes_are_gated_out(
    city: BaselineResult, sim_city: tuple[Path, dict[str, Any]]
) -> None:
    """The three bad first fixes and every outlier of the simulated receiver are left out
    (and at most a couple of good fixes next to them)."""
    g = sim_city[1]["gnss"]
    bad = g["first_fix_count"] + len(g["outliers"])
    gps = city.numbers["gps"]  # a first fix just before the IMU's first sample is outside
    assert gps["outside_imu_span"] <= 1  # its span, not left out by the gate
    assert bad <= gps["left_out_by_gate"] + gps["outside_imu_span"] <= bad + 2
    left_out = set(city.gps.stamp_ns[city.gps.available & ~city.fixes_used].tolist())
    latency_ns = round(city.numbers["gps"]["latency_s"] * 1e9)
    for o in g["outliers"]:
        assert o["stamp_ns"] - latency_ns in left_out
    origin = np.array(sim_city[1]["origin"]["lat_deg"]), np.array(sim_city[1]["origin"]["lon_deg"])
    # The start (median of the fixes at rest) is within the receiver's error of the truth.
    assert abs(city.frame.lat_deg - float(origin[0])) * 111e3 < 5.0


def test_outage_is_bridged_and_reported(sim_city_rec: Recording, sim_cal: MagCalibration) -> None:
    res = compute_baseline(sim_city_rec, sim_cal, BaselineConfig(), [Outage(200.0, 30.0)])
    (o,) = res.numbers["gps_outages"]
    assert o["fixes_withheld"] == 30
    assert 0.0 < o["error_max_m"] < 30.0  # dead reckoning over 30 s
    assert res.numbers["gps"]["withheld_by_outages"] == 30


def test_run_folder_contract(
    sim_city: tuple[Path, dict[str, Any]],
    sim_circles_bl: tuple[Path, dict[str, Any]],
    tmp_path: Path,
) -> None:
    out = tmp_path / "run"
    run = run_baseline([sim_city[0]], out, calib_from=[sim_circles_bl[0]], gps_outages=["100:20"])
    names = {p.name for p in out.iterdir()}
    assert {
        "trajectory.csv",
        "dead_reckoning.csv",
        "summary.json",
        "config.toml",
        "report.html",
    } <= names
    assert {p.stem for p in (out / "figures").iterdir()} == set(FIGURES)
    summary = json.loads((out / "summary.json").read_text())
    for key in (
        "estimator", "origin", "x_c_m", "x_c_sigma_m", "mag_calibration", "declination_deg",
        "dead_reckoning_within", "omega_xdot_agreement", "gps_outages", "inputs", "config",
        "version",
    ):  # fmt: skip
        assert key in summary, key
    assert summary["estimator"] == "baseline"
    assert set(summary["origin"]) == {"lat_deg", "lon_deg", "alt_m"}
    assert summary["gps_outages"][0]["start_s"] == 100.0
    assert summary["inputs"]["calibration"]["kind"] == "circles"
    assert summary["mag_calibration"]["format"] == "gnss-ins magnetometer calibration"
    origin = (
        summary["origin"]["lat_deg"],
        summary["origin"]["lon_deg"],
        summary["origin"]["alt_m"],
    )
    for name in ("trajectory.csv", "dead_reckoning.csv"):
        header = (out / name).read_text().split("\n", 1)[0].split(",")
        assert tuple(header) == TRAJECTORY_COLUMNS
        traj, extra = read_trajectory_csv(out / name, origin)
        assert not extra
        assert np.max(np.diff(traj.stamp_ns)) <= 1_000_000_000  # at least one row per second
        assert (
            traj.stamp_ns[0] == run.result.stamp_ns[0]
            and traj.stamp_ns[-1] == run.result.stamp_ns[-1]
        )
        assert np.all((traj.heading_deg >= 0) & (traj.heading_deg < 360))
    traj, _ = read_trajectory_csv(out / "trajectory.csv", origin)
    truth = _truth(sim_city)
    err = np.linalg.norm(
        traj.enu_m[:, :2]
        - np.array([np.interp(traj.stamp_ns, truth.stamp_ns, truth.enu_m[:, i]) for i in (0, 1)]).T,
        axis=1,
    )
    assert np.median(err) < 3.0  # GPS-grade where GPS is available
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(FIGURES)
    assert "http://" not in html and "https://" not in html
    assert "Free-inertial time" in html and "predicted, within 2 m" in html
    assert "dead reckoning from the start, within" in html
    cfg_text = (out / "config.toml").read_text()
    assert "[yaw]" in cfg_text and "mag_lowpass_hz = 0.002" in cfg_text
    assert "x_c" in run.text() and "report:" in run.text()
    yaw = run.summary["details"]["mount_yaw"]
    assert f"IMU mounting yaw {yaw['yaw_deg']:.1f} ± {yaw['se_deg']:.1f}°" in run.text()
    assert (out / "gnss_fixes.csv").is_file() and (out / "baseline_base_link.tum").is_file()
    # the calibration's σ in the report: hard iron, every soft-iron row, the heading removed
    sg = run.summary["mag_calibration"]["sigma"]
    page = (out / "report.html").read_text()
    h = run.summary["mag_calibration"]["hard_iron_t"]
    assert f"{h[0] * 1e6:.2f} ± {sg['hard_iron_t'][0] * 1e6:.2f}, " in page
    soft = re.search(r"soft iron, ±1σ \(x, y\)</th><td class=\"v\">([^<]*)", page)
    assert soft is not None and soft[1].count(";") == 2 and soft[1].count("±") == 4
    assert f" ± {sg['heading_error_removed_rms_deg']:.1f}° RMS" in page


def test_run_folder_is_not_overwritten(
    sim_city: tuple[Path, dict[str, Any]],
    sim_circles_bl: tuple[Path, dict[str, Any]],
    tmp_path: Path,
) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    with pytest.raises(OutputError, match=r"not empty.*--overwrite"):
        run_baseline([sim_city[0]], out)
    cal = tmp_path / "calib.json"
    from gnss_ins.runs.calibrate import run_calibrate

    run_calibrate([sim_circles_bl[0]], cal)
    # --overwrite replaces previous run folders only: a folder of one's own files is kept.
    with pytest.raises(OutputError, match=r"holds no summary.json"):
        run_baseline([sim_city[0]], out, calib=cal, overwrite=True)
    assert [p.name for p in out.iterdir()] == ["mine.txt"]
    run = tmp_path / "run2"
    run_baseline([sim_city[0]], run, calib=cal)
    (run / "trajectory.csv").write_text("stale")
    run_baseline([sim_city[0]], run, calib=cal, overwrite=True)
    assert (run / "trajectory.csv").read_text() != "stale"
    assert json.loads((run / "summary.json").read_text())["inputs"]["calibration"]["kind"] == "file"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no staging
    both = tmp_path / "both"
    with pytest.raises(InputError, match="either --calib FILE or --calib-from FILES, not both"):
        run_baseline([sim_city[0]], both, calib=cal, calib_from=[sim_circles_bl[0]])
    assert not both.exists()  # refused before a run folder is made


def test_without_a_calibration_the_drive_calibrates_itself(
    sim_city_rec: Recording, sim_city: tuple[Path, dict[str, Any]]
) -> None:
    src = resolve_calibration(sim_city_rec, BaselineConfig(), None, (), (), None)
    assert src.kind == "drive" and "fallback" in src.description
    soft = np.array(sim_city[1]["mag"]["soft_iron"])[:2, :2]
    assert src.calibration.soft_iron[:2, :2] == pytest.approx(soft, abs=0.02)


def test_calib_and_calib_from_together_are_refused(
    sim_city: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    with pytest.raises(InputError, match="either --calib FILE or --calib-from"):
        run_baseline(
            [sim_city[0]], tmp_path / "run", calib=tmp_path / "c.json", calib_from=[sim_city[0]]
        )


# --- bad input ------------------------------------------------------------------------


def _slice(rec: Recording, start_s: float, end_s: float, gps: bool = True) -> Recording:
    """The recording between two times (seconds from its first IMU sample)."""
    assert rec.imu is not None and rec.mag is not None and rec.gnss is not None
    t0 = rec.imu.stamp_ns[0]

    def sel(stamp: np.ndarray) -> np.ndarray:
        t = (stamp - t0) / 1e9
        out: np.ndarray = (t >= start_s) & (t < end_s)
        return out

    i, m, g = sel(rec.imu.stamp_ns), sel(rec.mag.stamp_ns), sel(rec.gnss.stamp_ns)
    gn = rec.gnss
    return dataclasses.replace(
        rec,
        imu=ImuSeries(rec.imu.stamp_ns[i], rec.imu.accel_mps2[i], rec.imu.gyro_radps[i]),
        mag=MagSeries(rec.mag.stamp_ns[m], rec.mag.field_t[m]),
        gnss=GnssSeries(gn.stamp_ns[g], gn.lat_deg[g], gn.lon_deg[g], gn.alt_m[g],
                        gn.fix_quality[g], gn.hdop[g], gn.num_sats[g]) if gps else None,
    )  # fmt: skip


def test_no_stationary_interval_is_a_clear_error(
    sim_city_rec: Recording, sim_cal: MagCalibration
) -> None:
    """A stretch of the city drive that never stops (between its first stops)."""
    moving = _slice(sim_city_rec, 20.0, 60.0)
    with pytest.raises(CalibrationError, match=r"no stationary interval.*record a few seconds"):
        compute_baseline(moving, sim_cal, BaselineConfig())


def test_no_gps_is_a_clear_error(sim_city_rec: Recording, sim_cal: MagCalibration) -> None:
    with pytest.raises(InputError, match="needs GPS fixes"):
        compute_baseline(_slice(sim_city_rec, 0.0, 600.0, gps=False), sim_cal, BaselineConfig())


def test_no_usable_fix_is_a_clear_error(sim_city_rec: Recording, sim_cal: MagCalibration) -> None:
    rec = _slice(sim_city_rec, 0.0, 600.0)
    assert rec.gnss is not None
    no_fix = dataclasses.replace(
        rec, gnss=dataclasses.replace(rec.gnss, fix_quality=np.zeros(len(rec.gnss), dtype=np.int64))
    )
    with pytest.raises(InputError, match=r"none of the \d+ GPS messages has a usable fix"):
        compute_baseline(no_fix, sim_cal, BaselineConfig())


def test_all_fixes_withheld_is_a_clear_error(
    sim_city_rec: Recording, sim_cal: MagCalibration
) -> None:
    with pytest.raises(InputError, match="withhold all"):
        compute_baseline(sim_city_rec, sim_cal, BaselineConfig(), [Outage(0.0, 10_000.0)])


def test_a_bag_without_gps_is_refused_by_the_command(
    tmp_path: Path, sim_city_rec: Recording
) -> None:
    from gnss_ins.io.writer import write_bag

    bag = tmp_path / "imu_only.bag"
    write_bag(dataclasses.replace(sim_city_rec, gnss=None), bag, "ros1")
    with pytest.raises(TopicError, match="gps"):
        run_baseline([bag], tmp_path / "run")
    assert not (tmp_path / "run").exists()  # nothing written


def test_a_drive_that_starts_moving(sim_city_rec: Recording, sim_cal: MagCalibration) -> None:
    """Cut 20 s into the drive: the speed starts at the GPS speed, the origin at the first
    fix, and the later stops still give the biases."""
    res = compute_baseline(_slice(sim_city_rec, 20.0, 600.0), sim_cal, BaselineConfig())
    assert res.numbers["starts_at_rest"] is False
    assert res.speed_corrected_mps[0] > 3.0
    assert res.agreement.correlation > 0.99
