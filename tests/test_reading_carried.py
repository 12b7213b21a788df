"""Issue 21: what the reader counted and warned about reaches both estimators' summary,
console and report; fixes outside the IMU's span are named as such; a drive mostly without
GNSS is warned about. Every input is a real recording copied into tmp_path and damaged."""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pytest

from gnss_ins.cli import main
from tests.realcopy import copy_ros1

pytestmark = pytest.mark.real


def _damaged_csv(src: Path, dst: Path, changes: dict[str, tuple[Iterable[int], object]]) -> Path:
    """``src`` with ``column: (data rows, value)`` set; a callable value maps the old cell."""
    with src.open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    for column, (which, value) in changes.items():
        k = rows[0].index(column)
        for i in which:
            old = rows[i + 1][k]
            rows[i + 1][k] = value(old) if callable(value) else str(value)
    with dst.open("w", newline="", encoding="utf-8") as f:
        csv.writer(f).writerows(rows)
    return dst


def _scaled(factor: float) -> object:
    return lambda cell: repr(float(cell) * factor)


def test_read_counts_and_warnings_reach_the_smoother(
    real_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """sazgar001's circles: 96 IMU rows with a non-finite acceleration, 12 GPS rows without
    a position (latitude and raw GGA emptied), the field scaled to 17 µT (the raw $VNYMR
    column emptied). Before: notes [],
    no count and no warning in summary.json, console or report."""
    src = real_dir / "sazgar001-2024-03-26"
    n_imu = sum(1 for _ in (src / "going_in_circles_imu.csv").open()) - 1
    mag = {f"mag_field.magnetic_field.{a}": (range(n_imu), _scaled(0.4)) for a in "xyz"}
    mag["vnymr_read"] = (range(n_imu), "")  # (the raw lines would disagree with the field)
    imu = _damaged_csv(
        src / "going_in_circles_imu.csv",
        tmp_path / "imu.csv",
        {"imu.linear_acceleration.x": (range(1000, 1096), "nan"), **mag},
    )
    gps = _damaged_csv(
        src / "going_in_circles_gps.csv",
        tmp_path / "gps.csv",
        {"latitude": (range(40, 52), "nan"), "gpgga_read": (range(40, 52), "")},
    )
    out = tmp_path / "run"
    assert main(["smooth", str(imu), str(gps), "-o", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    s = json.loads((out / "summary.json").read_text())
    reading = s["reading"]
    assert reading["dropped"] == {"imu": 96, "mag": 0, "gps": 12}
    streams = {x["role"]: x for x in reading["streams"]}
    assert streams["imu"]["counts"]["nonfinite_rows"] == 96
    assert streams["gps"]["counts"]["no_position_dropped"] == 12
    field = [w for w in s["warnings"] if w.startswith("reading: ") and "20-70 µT" in w]
    assert len(field) == 1 and field[0][len("reading: ") :] in reading["warnings"]
    assert f"read imu csv:imu: {n_imu - 96} samples of {n_imu} messages; nonfinite_rows 96" in text
    assert "read gps csv:gps: 83 samples of 95 messages; no_position_dropped 12" in text
    assert f"warning: {field[0]}" in text
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "<h2>Reading</h2>" in page or ">Reading<" in page
    assert "nonfinite_rows 96" in page and "Left out in reading: imu 96, gps 12." in page


def test_read_counts_and_warnings_reach_the_baseline(
    real_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """drive1 as its team kept it (town_imu.csv + town_gps.bag), 96 IMU rows with a
    non-finite gyro and the field scaled to 18 µT: counted and warned in the baseline."""
    d = real_dir / "freecode23-2024-03-24" / "drive1"
    n_imu = sum(1 for _ in (d / "town_imu.csv").open()) - 1
    mag = {f"mag_{a}": (range(n_imu), _scaled(0.8)) for a in "xyz"}
    imu = _damaged_csv(
        d / "town_imu.csv", tmp_path / "imu.csv", {"gyro_z": (range(5000, 5096), "inf"), **mag}
    )
    out = tmp_path / "base"
    assert main(["baseline", str(imu), str(d / "town_gps.bag"), "-o", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    s = json.loads((out / "summary.json").read_text())
    assert s["reading"]["dropped"] == {"imu": 96, "mag": 0, "gps": 0}
    assert any(w.startswith("reading: ") and "20-70 µT" in w for w in s["warnings"])
    assert f"read imu csv:imu: {n_imu - 96} samples of {n_imu} messages; nonfinite_rows 96" in text
    assert "warning: reading: " in text
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "nonfinite_rows 96" in page and "Left out in reading: imu 96." in page


@pytest.fixture(scope="module")
def circles_calib(real_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    c = real_dir / "freecode23-2024-03-24" / "circles"
    out = tmp_path_factory.mktemp("calib") / "calib.json"
    argv = ["calibrate", str(c / "circle_imu.bag"), str(c / "circle_gps.bag"), "-o", str(out)]
    assert main([*argv, "--quiet"]) == 0
    return out


@pytest.mark.slow
def test_fixes_after_the_imu_ends_are_named_as_such(
    real_dir: Path, tmp_path: Path, circles_calib: Path
) -> None:
    """drive1's IMU CSV cut at 337 s, its GPS to 664 s: the smoother used 337 fixes and said
    nothing of the other 327; the baseline counted them as left out by its gate ("check the
    calibration")."""
    d = real_dir / "freecode23-2024-03-24" / "drive1"
    with (d / "town_imu.csv").open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    k = rows[0].index("elapsed_time")
    cut = [rows[0], *(r for r in rows[1:] if float(r[k]) <= 337.0)]
    imu = tmp_path / "imu.csv"
    with imu.open("w", newline="", encoding="utf-8") as f:
        csv.writer(f).writerows(cut)
    out = tmp_path / "run"
    argv = ["smooth", str(imu), str(d / "town_gps.bag"), "--calib", str(circles_calib)]
    assert main([*argv, "-o", str(out), "--quiet"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["gps_fixes_outside_imu"] == 327 and s["fixes_used"] == 337
    said = "327 of 664 usable GPS fixes lie outside the IMU's time span (327 after it ends"
    assert any(said in w and "not used" in w for w in s["warnings"]), s["warnings"]
    b = json.loads((out / "baseline" / "summary.json").read_text())
    gps = b["details"]["gps"]
    assert gps["outside_imu_span"] == 327 and gps["left_out_by_gate"] == 0
    assert gps["used"] == 337
    assert any(said in w for w in b["warnings"]), b["warnings"]
    assert not any("the gate left out" in w for w in b["warnings"])


@pytest.mark.slow
def test_a_drive_mostly_without_gnss_is_warned(real_dir: Path, tmp_path: Path) -> None:
    """drive1 with its GPS cut after 30 s: smoothed without a word (σ grew to 59 m)."""
    src = real_dir / "freecode23-2024-03-24" / "drive1" / "drive1.bag"
    first: list[int] = []

    def cut(c: object, t: int, raw: bytes, _r: object) -> tuple[int, bytes] | None:
        first.append(t) if not first else None
        return None if getattr(c, "topic", "") == "/gps" and t - first[0] > 30e9 else (t, raw)

    bag = copy_ros1(src, tmp_path / "cut.bag", cut)
    out = tmp_path / "run"
    assert main(["smooth", str(bag), "-o", str(out), "--quiet"]) == 0
    for s in (
        json.loads((out / "summary.json").read_text()),
        json.loads((out / "baseline" / "summary.json").read_text()),
    ):
        w = s["warnings"]
        assert any("the GNSS covers 4% of the drive" in x for x in w), w
        assert any("the GNSS leaves 1 gap(s) longer than the 19 s the IMU bridges" in x for x in w)
        assert any("642 s at 29-671 s" in x or "642 s at 30-671 s" in x for x in w), w


def test_gnss_only_at_the_start_of_a_simulated_drive_is_warned(tmp_path: Path) -> None:
    """300 s of city with fixes only in the first 30 s (a simulated outage to the end)."""
    import dataclasses

    from gnss_ins.config.sim import resolve_sim_config
    from gnss_ins.config.smoother import SmootherConfig
    from gnss_ins.factors.problem import build_problem
    from gnss_ins.io.load import load_recording
    from gnss_ins.sim.simulate import simulate, write_simulation

    def problem(cfg: Any, name: str) -> Any:
        bag = write_simulation(simulate(cfg), tmp_path / name)["bag"]
        return build_problem(load_recording([bag]), SmootherConfig())

    cfg = resolve_sim_config("city", duration_s=300.0, seed=4)
    assert problem(cfg, "full").warnings == []
    cfg = dataclasses.replace(cfg, gnss=dataclasses.replace(cfg.gnss, outages=((30.0, 280.0),)))
    pb = problem(cfg, "start")
    assert any("the GNSS covers 10% of the drive" in w for w in pb.warnings), pb.warnings
    long = [w for w in pb.warnings if "longer than the 19 s the IMU bridges" in w]
    assert len(long) == 1 and "271 s at 29-300 s" in long[0], pb.warnings  # last fix: 29.x s
