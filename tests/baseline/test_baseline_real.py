"""The whole commands on the real freecode23 circles and drive1, outputs read back.

Measured on drive1 (gnss-ins 0.1.0, default config; see benchmarks/baseline_drive1.py):
complementary heading − GPS course 4.7° RMS while moving (calibrated magnetometer alone
10.3°), mounting yaw −8.8 ± 1.1°, GPS latency 0.67 s, ω·Ẋ correlation 0.93, dead
reckoning within 2 m for 27 s. The bounds below leave room for small changes of method,
not for a broken pipeline.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gnss_ins.calib.ellipse import fit_ellipse
from gnss_ins.calib.magcal import load_calibration
from gnss_ins.cli import main
from gnss_ins.io.load import load_recording
from gnss_ins.io.trajectory import TRAJECTORY_COLUMNS, read_trajectory_csv
from gnss_ins.runs.baseline import FIGURES

pytestmark = pytest.mark.real

HEADING_RMS_MAX_DEG = 8.0
OUTAGE = (300.0, 60.0)


@pytest.fixture(scope="module")
def drive1_run(real_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    base = real_dir / "freecode23-2024-03-24"
    tmp = tmp_path_factory.mktemp("drive1")
    calib = tmp / "calib.json"
    circles = [base / "circles" / "circle_imu.bag", base / "circles" / "circle_gps.bag"]
    assert main(["calibrate", *map(str, circles), "-o", str(calib), "--plots", str(tmp)]) == 0
    out = tmp / "run"
    drive = base / "drive1" / "drive1.bag"
    outage = f"{OUTAGE[0]:g}:{OUTAGE[1]:g}"
    args = ["baseline", str(drive), "--calib", str(calib), "-o", str(out), "--gps-outage", outage]
    assert main(args) == 0
    return {"out": out, "calib": calib, "drive": drive, "plots": tmp}


def test_calibration_makes_the_drive_field_round(drive1_run: dict[str, Any]) -> None:
    cal = load_calibration(drive1_run["calib"])
    field = load_recording([drive1_run["drive"]], require=("mag",)).mag
    assert field is not None
    raw = fit_ellipse(field.field_t[:, :2]).axis_ratio
    corrected = fit_ellipse(cal.correct(field.field_t)[:, :2]).axis_ratio
    assert raw < 0.9 and corrected > 0.93  # the circles' calibration holds on the drive
    assert (drive1_run["plots"] / "calibration.png").exists()


def test_complementary_heading_follows_the_gps_course(drive1_run: dict[str, Any]) -> None:
    s = json.loads((drive1_run["out"] / "summary.json").read_text())
    h = s["details"]["heading_vs_gps_course"]
    assert h["complementary"]["rms_deg"] < HEADING_RMS_MAX_DEG
    assert h["complementary"]["rms_deg"] < h["calibrated_mag"]["rms_deg"] < h["raw_mag"]["rms_deg"]
    assert h["complementary"]["n"] > 300
    mount = s["details"]["mount_yaw"]["yaw_deg"]
    assert -12.0 < mount < -4.0  # the IMU sits about 7° clockwise of the car's axis


def test_outputs_match_the_contract(drive1_run: dict[str, Any]) -> None:
    out = drive1_run["out"]
    s = json.loads((out / "summary.json").read_text())
    assert s["estimator"] == "baseline"
    assert s["declination_deg"] == pytest.approx(-14.1, abs=0.3)  # Boston, March 2024
    assert s["origin"]["lat_deg"] == pytest.approx(42.3372, abs=1e-3)
    assert s["gps_outages"][0]["fixes_withheld"] >= 55
    assert s["omega_xdot_agreement"]["correlation"] > 0.85
    assert np.isfinite(s["x_c_m"]) and s["x_c_sigma_m"] > 0
    assert s["dead_reckoning_within"]["time_s"] > 19.0  # the car stands for the first 19 s
    origin = (s["origin"]["lat_deg"], s["origin"]["lon_deg"], s["origin"]["alt_m"])
    traj, _ = read_trajectory_csv(out / "trajectory.csv", origin)
    assert (out / "trajectory.csv").read_text().split("\n", 1)[0] == ",".join(TRAJECTORY_COLUMNS)
    assert np.max(np.diff(traj.stamp_ns)) <= 1_000_000_000
    assert (traj.stamp_ns[-1] - traj.stamp_ns[0]) / 1e9 == pytest.approx(671.4, abs=0.5)
    dr, _ = read_trajectory_csv(out / "dead_reckoning.csv", origin)
    assert np.array_equal(dr.stamp_ns, traj.stamp_ns)
    assert np.all(np.isfinite(traj.enu_m)) and np.all(np.isfinite(traj.lat_deg))
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(FIGURES)
    assert "[yaw]" in (out / "config.toml").read_text()


def test_outage_is_bridged_by_dead_reckoning(drive1_run: dict[str, Any]) -> None:
    """During the withheld minute the estimate is dead reckoning from the last fix."""
    s = json.loads((drive1_run["out"] / "summary.json").read_text())
    o = s["gps_outages"][0]
    assert (o["start_s"], o["duration_s"]) == OUTAGE
    assert 0.0 < o["error_max_m"] < 100.0


def _track_error_at_fixes(out: Path, drive: Path) -> tuple[np.ndarray, np.ndarray]:
    """(seconds from the first fix, horizontal distance of the estimate to every fix)."""
    from gnss_ins.geo import LocalFrame

    s = json.loads((out / "summary.json").read_text())
    o = s["origin"]
    traj, _ = read_trajectory_csv(out / "trajectory.csv", (o["lat_deg"], o["lon_deg"], o["alt_m"]))
    g = load_recording([drive]).gnss
    assert g is not None
    z = LocalFrame(o["lat_deg"], o["lon_deg"], o["alt_m"]).to_enu(
        g.lat_deg, g.lon_deg, np.nan_to_num(g.alt_m)
    )
    stamps = g.stamp_ns - round(s["details"]["gps"]["latency_s"] * 1e9)
    p = np.column_stack([np.interp(stamps, traj.stamp_ns, traj.enu_m[:, k]) for k in (0, 1)])
    return (g.stamp_ns - g.stamp_ns[0]) / 1e9, np.hypot(*(p - z[:, :2]).T)


def test_without_a_calibration_the_gate_keeps_the_gps(
    drive1_run: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The simplest command: before, 434 of 664 fixes were gated out and the track ended
    1.4 km from the GPS (median 967 m); now every fix is used, within 14 m (median 1.3 m).

    The drive calibrates itself (residual 10.6 %): at 283 s, standing, its magnetometer
    heading swings once around while the gyro stays still. The filter unwrapped the
    difference and slid the heading a whole turn over the next minutes: complementary 62.1°
    RMS against the GPS course (spread 61.6°) from a magnetometer at 8.6° and a gyro at 9.0°
    (spread 3.1°), dead reckoning 1512 m off at the end, 14 re-acquisitions. Filtering the
    difference as an angle: 3.8° (spread 2.7°), 158 m, none."""
    out = tmp_path / "nocal"
    assert main(["baseline", str(drive1_run["drive"]), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    s = json.loads((out / "summary.json").read_text())
    gps = s["details"]["gps"]
    assert gps["used"] == gps["valid"] == 664
    _, err = _track_error_at_fixes(out, drive1_run["drive"])
    assert np.median(err) < 2.0 and err.max() < 20.0 and err[-1] < 1.0
    h = s["details"]["heading_vs_gps_course"]
    better = min(h["calibrated_mag"]["rms_deg"], h["gyro"]["rms_deg"])
    assert h["complementary"]["rms_deg"] < 5.0 < better  # 3.8° from 8.6° and 9.0°
    assert h["complementary"]["std_deg"] < h["gyro"]["std_deg"]  # 2.7° against 3.1°
    assert s["details"]["dead_reckoning"]["end_error_m"] < 300.0  # 158 m (was 1512 m)
    assert not gps["reacquired_at_s"] and "worse than both its inputs" not in text


def test_after_an_outage_the_gate_reacquires(drive1_run: dict[str, Any], tmp_path: Path) -> None:
    """With the circles' calibration and 450:60 withheld: before, 100 fixes after the GPS
    returned were gated out and the track stayed 84-177 m off for 100 s; now 1.3 m at most."""
    out = tmp_path / "out450"
    argv = ["baseline", str(drive1_run["drive"]), "--calib", str(drive1_run["calib"])]
    assert main([*argv, "--gps-outage", "450:60", "-o", str(out)]) == 0
    gps = json.loads((out / "summary.json").read_text())["details"]["gps"]
    assert gps["left_out_by_gate"] == 0 and gps["withheld_by_outages"] == 60
    t, err = _track_error_at_fixes(out, drive1_run["drive"])
    assert err[(t > 512) & (t < 612)].max() < 3.0
