"""Shared fixtures: where the real recordings live, and the rule for when they are absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.drives import CITY_RUN_OUTAGE, Drives
from tests.once import built_once

REAL_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real"


@pytest.fixture(scope="session")
def real_dir() -> Path:
    """``../shared/data/real``: skip when absent, but fail under CI (``CI`` set)."""
    if not REAL_DIR.is_dir():
        if os.environ.get("CI"):
            pytest.fail(f"CI is set but the real recordings are missing at {REAL_DIR}")
        pytest.skip(f"real recordings not found at {REAL_DIR}")
    return REAL_DIR


@pytest.fixture(scope="session")
def drives(tmp_path_factory: pytest.TempPathFactory) -> Drives:
    """Simulated drives written once per run of the tests (:mod:`tests.drives`)."""
    return Drives(tmp_path_factory)


@pytest.fixture(scope="session")
def city_run(tmp_path_factory: pytest.TempPathFactory, drives: Drives) -> Path:
    """The run folder of ``smooth`` on the 150 s city drive (seed 1): calibrated from the
    150 s circles, :data:`CITY_RUN_OUTAGE` withheld, its truth given, the baseline beside.
    Made once for all the xdist workers (:func:`tests.once.built_once`): read it; a test that
    writes into a run folder copies it first."""

    def build(folder: Path) -> None:
        from gnss_ins.runs.smooth import run_smooth

        sim = drives.folder("city", 150.0)
        run_smooth(
            [sim / "drive.bag"],
            folder / "run",
            calib_from=[drives.bag("circles", 150.0)],
            outages=[CITY_RUN_OUTAGE],
            truth=sim / "truth.csv",
        )

    return built_once(tmp_path_factory, "smooth-city-150s-circles-150s-outage-60-20", build) / "run"
