"""The CLI: one line and exit 2 for known errors; inspect text and JSON; the demo."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from gnss_ins.cli import main
from tests.bagfactory import lab_rows, write_lab_bag


def test_inspect_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_lab_bag(tmp_path / "lab.bag", lab_rows(n_imu=400, n_gps=10))
    assert main(["inspect", str(bag), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    (inp,) = report["inputs"]
    roles = {s["role"]: s for s in inp["streams"]}
    assert set(roles) == {"imu", "mag", "gps", "attitude"}
    assert roles["imu"]["samples"] == 400 and roles["gps"]["samples"] == 10
    assert roles["imu"]["rate_hz"] == pytest.approx(40.0)
    decisions = {d["name"]: d["value"] for d in roles["mag"]["decisions"]}
    assert decisions["mag_unit"] == "gauss" and decisions["imu_frame"] == "frd"
    assert inp["gps_fix_histogram"] == {"1": 10}
    assert inp["stationary_intervals"][0]["duration_s"] > 8


def test_inspect_text(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_lab_bag(tmp_path / "lab.bag", lab_rows())
    assert main(["inspect", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "imu_frame: frd (mean accel z -9.81" in out
    assert "mag_unit: gauss" in out and "GPS fix quality: 5 GPS (quality 1)\n" in out
    assert "stationary: 1 interval: 0.0–" in out and "gravity: 9.8" in out
    assert "{" not in out and "1 intervals" not in out  # no dict reprs


def test_known_error_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(tmp_path / "missing.bag")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("gnss-ins: error: ") and "missing.bag" in err


def test_bad_config_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("[read]\nbogus = 1\n")
    bag = write_lab_bag(tmp_path / "lab.bag", lab_rows())
    assert main(["inspect", str(bag), "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown key read.bogus" in err


@pytest.mark.slow
def test_console_script_demo_runs(tmp_path: Path) -> None:
    def demo(*extra: str) -> subprocess.CompletedProcess[str]:
        cmd = [sys.executable, "-m", "gnss_ins.cli", "demo", *extra]
        return subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path)

    done = demo()
    assert done.returncode == 0, done.stderr
    out = done.stdout
    # It wrote into ./gnss-ins-demo (not the system temp folder), and says so.
    assert f"city drive in {Path('gnss-ins-demo')}" in out
    assert (tmp_path / "gnss-ins-demo" / "demo.json").is_file()
    assert "gnss-ins demo: simulated a 150 s circles and a 300 s city drive" in out
    assert "horizontal RMSE: smoother" in out and "GPS outage: max error smoother" in out
    report = out.strip().splitlines()[-1].split("report: ")[1].split(" ")[0]
    assert (tmp_path / report).read_text().startswith("<!DOCTYPE html>")
    # Run again: refused before anything is written, then replaced with --overwrite.
    again = demo()
    assert again.returncode == 2 and again.stderr.count("\n") == 1
    assert "not empty" in again.stderr and "--overwrite" in again.stderr
    assert demo("--overwrite").returncode == 0


def test_bundled_sample_bag_inspects(capsys: pytest.CaptureFixture[str]) -> None:
    bag = Path(__file__).resolve().parents[1] / "data" / "sample_circles.bag"
    assert main(["inspect", str(bag), "--json"]) == 0
    (inp,) = json.loads(capsys.readouterr().out)["inputs"]
    roles = {s["role"]: s["samples"] for s in inp["streams"]}
    assert roles["imu"] == 1200 and roles["gps"] == 30


SAMPLE_BAG = Path(__file__).resolve().parents[1] / "data" / "sample_circles.bag"


@pytest.mark.parametrize("command", ["inspect", "simulate"])
def test_a_closed_pipe_ends_quietly_as_unix_tools_do(tmp_path: Path, command: str) -> None:
    """``gnss-ins simulate … | head`` once head has gone: no traceback, the SIGPIPE status."""
    args = {
        "inspect": ["inspect", str(SAMPLE_BAG), "--json"],
        "simulate": ["simulate", "-o", str(tmp_path / "sim"), "--duration", "20", "--quiet"],
    }[command]
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before anything is written: EPIPE, for sure
    try:
        done = subprocess.run(
            [sys.executable, "-m", "gnss_ins.cli", *args],
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    finally:
        os.close(write_end)
    assert done.returncode == 128 + signal.SIGPIPE and done.stderr == ""


def test_a_full_stdout_is_one_line_exit_2() -> None:
    """``gnss-ins inspect … > /dev/full``: one line on stderr, not a traceback."""
    with open("/dev/full", "w") as full:
        done = subprocess.run(
            [sys.executable, "-m", "gnss_ins.cli", "inspect", str(SAMPLE_BAG)],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1
    assert done.stderr.startswith(
        "gnss-ins: error: cannot write to standard output (No space left on device)"
    )
