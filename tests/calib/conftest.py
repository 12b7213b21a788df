"""A simulated circles drive (bag + truth), shared by the calibration tests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from tests.drives import Drives


@pytest.fixture(scope="session")
def sim_circles(drives: Drives) -> tuple[Path, dict[str, Any]]:
    """150 s of left circles (4-5 turns) with the simulator's hard and soft iron (the
    session's drive: read only)."""
    folder = drives.folder("circles", 150.0)
    return folder / "drive.bag", json.loads((folder / "truth.json").read_text(encoding="utf-8"))
