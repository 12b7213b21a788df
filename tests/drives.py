"""Simulated drives shared by the whole test session, keyed by scenario, length and seed.

A drive is simulated once per test process and written once per run of the tests, for all
the xdist workers (ROS1 bag, ``truth.csv``, ``truth.json``, ``config.toml``); every test
that asks for the same key gets the same drive.
The written folders are shared: read them, write outputs elsewhere (``tmp_path``). The
simulated result is handed out as a copy, so a test may change it.
"""

from __future__ import annotations

import copy
import functools
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.sim.simulate import SimResult, simulate, write_simulation
from tests.once import built_once

# The GPS outage of the session's smoothed city run (``city_run`` in conftest.py).
CITY_RUN_OUTAGE = (60.0, 20.0)


@functools.cache
def _simulated(kind: str, duration_s: float, seed: int, noiseless: bool) -> SimResult:
    return simulate(resolve_sim_config(kind, duration_s=duration_s, seed=seed), noiseless=noiseless)


def simulated(kind: str, duration_s: float, seed: int = 1, *, noiseless: bool = False) -> SimResult:
    """The built-in scenario ``kind``'s drive (a copy of the session's one)."""
    return copy.deepcopy(_simulated(kind, float(duration_s), seed, noiseless))


@dataclass
class Drives:
    """The session's written drives, each in a folder named by its key, written once for
    all the xdist workers (:func:`tests.once.built_once`)."""

    tmp_path_factory: pytest.TempPathFactory
    _folders: dict[tuple[str, float, int, bool], Path] = field(default_factory=dict)

    def folder(
        self, kind: str, duration_s: float, seed: int = 1, *, noiseless: bool = False
    ) -> Path:
        """The folder of the drive as ``gnss-ins simulate`` writes it (read only)."""
        key = (kind, float(duration_s), seed, noiseless)
        if key not in self._folders:
            name = f"{kind}-{duration_s:g}s-seed{seed}" + ("-noiseless" if noiseless else "")

            def build(folder: Path) -> None:
                write_simulation(_simulated(*key), folder / "drive")

            self._folders[key] = built_once(self.tmp_path_factory, name, build) / "drive"
        return self._folders[key]

    def bag(self, kind: str, duration_s: float, seed: int = 1, *, noiseless: bool = False) -> Path:
        """The drive's ``drive.bag``."""
        return self.folder(kind, duration_s, seed, noiseless=noiseless) / "drive.bag"
