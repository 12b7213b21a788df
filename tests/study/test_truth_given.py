"""Issue 21: a truth is read only when given (``--truth``), never because a file named
``truth.csv`` lies beside the drive; when runs fail, the first failure's reason is shown."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest

from gnss_ins.cli import main

pytestmark = pytest.mark.real

FOREIGN_TRUTH = "timestamp tx ty tz qx qy qz qw\n0.0 0 0 0 0 0 0 1\n"  # a TUM file, other tool's


@pytest.fixture
def circles(real_dir: Path, tmp_path: Path) -> tuple[Path, Path, Path]:
    """freecode23's circles bags copied into a folder beside another tool's truth.csv."""
    src = real_dir / "freecode23-2024-03-24" / "circles"
    drive = tmp_path / "drive"
    drive.mkdir()
    imu, gps = (Path(shutil.copy(src / n, drive / n)) for n in ("circle_imu.bag", "circle_gps.bag"))
    truth = drive / "truth.csv"
    truth.write_text(FOREIGN_TRUTH, encoding="utf-8")
    return imu, gps, truth


@pytest.mark.slow
def test_a_truth_csv_beside_the_drive_is_not_read(
    circles: tuple[Path, Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Before: every smoother run failed (CsvError: ...truth.csv: not a trajectory CSV)."""
    imu, gps, _ = circles
    out = tmp_path / "study"
    argv = ["study", "outage", f"{imu}+{gps}", "--durations", "10", "--windows", "1"]
    assert main([*argv, "-o", str(out), "--workers", "1", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert " 0 failed)" in text and "warning:" not in text
    with (out / "results.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["estimator"] for r in rows] == ["baseline", "smoother"]
    assert [r["status"] for r in rows] == ["ok", "ok"], [r["error"] for r in rows]
    assert "horizontal_rmse_m" not in rows[0]  # no truth: no truth metrics


def test_failed_runs_show_the_first_reason(
    circles: tuple[Path, Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The same truth given explicitly fails every run: the study and tune say why."""
    imu, gps, truth = circles
    out = tmp_path / "study"
    argv = ["study", "outage", f"{imu}+{gps}", "--durations", "10", "--windows", "1"]
    argv += ["--truth", f"{gps}:{truth}", "-o", str(out), "--workers", "1", "--quiet"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    with (out / "results.csv").open(newline="") as f:
        first = next(r["error"] for r in csv.DictReader(f) if r["status"] != "ok")
    assert str(truth.parent) in first  # (the truth's reader wants truth.json beside it)
    assert f"warning: 1 runs failed (the first: {first}); every error is in results.csv" in text
    tune = ["tune", str(imu), str(gps), "-o", str(tmp_path / "t.toml"), "--truth", str(truth)]
    tune += ["--params", "nhc", "--windows", "1", "--folds", "1", "--refine-runs", "0"]
    tune += ["--duration", "10", "--workers", "1", "--quiet"]
    assert main(tune) == 2  # tune reads the drive (and its truth) once, before any run
    err = capsys.readouterr().err
    assert err.startswith("gnss-ins: error: ") and first.split(": ", 1)[1] in err
    assert err.count("\n") == 1


@pytest.mark.parametrize(
    ("truth", "message"),
    [
        ("{t}", "2 drives are given; name the drive as DRIVE_FILE:TRUTH_CSV"),
        ("elsewhere.bag:{t}", "elsewhere.bag is not a file of any drive given"),
    ],
)
def test_a_truth_for_no_drive_is_one_line(
    circles: tuple[Path, Path, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    truth: str,
    message: str,
) -> None:
    imu, gps, t = circles
    argv = ["study", "outage", str(imu), str(gps), "--truth", truth.format(t=t)]
    assert main([*argv, "-o", str(tmp_path / "s"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
