"""A simulated circles drive (bag + truth), shared by the calibration tests."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.baseline.simdata import sim_config, write_sim


@pytest.fixture(scope="session")
def sim_circles(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """150 s of left circles (4-5 turns) with the simulator's hard and soft iron."""
    return write_sim(tmp_path_factory.mktemp("circles"), sim_config("circles", 150.0))
