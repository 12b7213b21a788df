"""``gnss-ins calibrate`` and ``gnss-ins baseline``: output, and known errors as one line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from gnss_ins.cli import main


def test_calibrate_prints_a_summary(
    sim_circles_bl: tuple[Path, dict[str, Any]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "calib.json"
    assert main(["calibrate", str(sim_circles_bl[0]), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("magnetometer calibration (ellipse)") and "fit residual" in text
    assert json.loads(out.read_text())["method"] == "ellipse"
    assert main(["calibrate", str(sim_circles_bl[0]), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "exists already" in err


def test_baseline_errors_are_one_line(
    sim_city: tuple[Path, dict[str, Any]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["baseline", str(sim_city[0]), "-o", str(tmp_path / "run"), "--gps-outage", "12"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("gnss-ins: error: --gps-outage '12'")
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[yaw]\nmag_lowpass_hz = -1\n")
    assert (
        main(["baseline", str(sim_city[0]), "-o", str(tmp_path / "r"), "--config", str(cfg)]) == 2
    )
    err = capsys.readouterr().err
    assert err.startswith("gnss-ins: config error:") and "yaw.mag_lowpass_hz" in err


def test_calib_options_exclude_each_other(
    sim_city: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(
            [
                "baseline",
                str(sim_city[0]),
                "-o",
                str(tmp_path),
                "--calib",
                "a.json",
                "--calib-from",
                "b.bag",
            ]
        )
    assert exc.value.code == 2
