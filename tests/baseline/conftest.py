"""Simulated drives (bags + truth) shared by the baseline tests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from gnss_ins.calib.drive import calibrate_recording
from gnss_ins.calib.magcal import MagCalibration
from gnss_ins.config.baseline import BaselineConfig
from gnss_ins.io.load import load_recording
from gnss_ins.recording import Recording
from tests.drives import Drives


@pytest.fixture(scope="session")
def sim_circles_bl(drives: Drives) -> tuple[Path, dict[str, Any]]:
    """150 s of left circles: the calibration drive of the simulated city drive."""
    folder = drives.folder("circles", 150.0)
    return folder / "drive.bag", json.loads((folder / "truth.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="session")
def sim_city(drives: Drives) -> tuple[Path, dict[str, Any]]:
    """600 s of city blocks (turns, stops, 15 m/s), x_c = 0.30 m, GPS latency 0.25 s."""
    folder = drives.folder("city", 600.0)
    return folder / "drive.bag", json.loads((folder / "truth.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="session")
def sim_city_rec(sim_city: tuple[Path, dict[str, Any]]) -> Recording:
    return load_recording([sim_city[0]])


@pytest.fixture(scope="session")
def sim_cal(sim_circles_bl: tuple[Path, dict[str, Any]]) -> MagCalibration:
    cfg = BaselineConfig()
    rec = load_recording([sim_circles_bl[0]], require=("mag",))
    return calibrate_recording(rec, cfg.calib, cfg.stationary, [str(sim_circles_bl[0])])
