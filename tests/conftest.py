"""Shared fixtures: where the real recordings live, and the rule for when they are absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.drives import Drives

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
    """Simulated drives written once per session (:mod:`tests.drives`)."""
    return Drives(tmp_path_factory.mktemp("drives"))
