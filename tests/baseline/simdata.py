"""Simulated drives for the calibration and baseline tests, written as bags and read back.

The realistic path: the simulator writes the bag in the VN-100's frame (FRD) and unit
(gauss), and :func:`gnss_ins.io.load.load_recording` converts them as for a real drive.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from gnss_ins.config.sim import SimConfig, resolve_sim_config
from gnss_ins.sim.simulate import simulate, write_simulation


def sim_config(
    scenario: str, duration_s: float, seed: int = 1, **scenario_changes: Any
) -> SimConfig:
    """A built-in scenario with its length, seed and any scenario fields changed."""
    cfg = resolve_sim_config(scenario, duration_s=duration_s, seed=seed)
    if scenario_changes:
        cfg = dataclasses.replace(
            cfg, scenario=dataclasses.replace(cfg.scenario, **scenario_changes)
        )
    return cfg


def write_sim(folder: Path, cfg: SimConfig) -> tuple[Path, dict[str, Any]]:
    """Simulate ``cfg`` into ``folder``: (the bag, truth.json)."""
    paths = write_simulation(simulate(cfg), folder)
    truth = json.loads(paths["truth_json"].read_text(encoding="utf-8"))
    return paths["bag"], truth
