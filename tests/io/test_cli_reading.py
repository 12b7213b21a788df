"""The reading faults of issue 12 through the command line: one line on stderr, exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from gnss_ins.cli import main
from gnss_ins.io.sample import make_sample_recording
from gnss_ins.io.writer import write_bag


@pytest.fixture
def drive(tmp_path: Path) -> Path:
    path = tmp_path / "drive.bag"
    write_bag(make_sample_recording(20.0), path)
    return path


def _one_line(capsys: pytest.CaptureFixture[str], argv: list[str], expect: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err  # progress lines (smooth) may come before the error
    errors = [x for x in err.splitlines() if x.startswith("gnss-ins:")]
    assert len(errors) == 1 and expect in errors[0] and "Traceback" not in err, err


def test_reading_faults_are_one_line(
    tmp_path: Path, drive: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = str(tmp_path / "run")
    _one_line(
        capsys, ["baseline", str(drive), "--calib", str(drive), "-o", out], "not a calibration file"
    )
    _one_line(
        capsys, ["smooth", str(drive), "--calib", str(drive), "-o", out], "not a calibration file"
    )
    _one_line(
        capsys, ["baseline", str(drive), str(drive), "-o", out], "the same file is given twice"
    )
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"[read]\nmax_header_offset_s = nan\n")
    _one_line(capsys, ["inspect", str(drive), "--config", str(bad)], "must be a finite number")
    bad.write_bytes(b"[read]\n# \xff\n")
    _one_line(capsys, ["inspect", str(drive), "--config", str(bad)], "not a text file")
    _one_line(
        capsys,
        ["inspect", str(drive), "--imu-topic", "/nothere"],
        "drive.bag:/imu/data (sensor_msgs/msg/Imu, imu not chosen)",
    )
