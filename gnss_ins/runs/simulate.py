"""``gnss-ins simulate``: one library call that configures, simulates and writes a drive."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.io.output import check_folder_target
from gnss_ins.progress import silent
from gnss_ins.sim.simulate import simulate, write_simulation


def simulate_command(
    out_dir: Path,
    *,
    scenario: str | None = None,
    config: Path | None = None,
    duration_s: float | None = None,
    seed: int | None = None,
    fmt: str = "ros1",
    noiseless: bool = False,
    overwrite: bool = False,
    progress: Callable[[str], None] | None = None,
) -> str:
    """Simulate and write a drive; returns a short human summary of what was written."""
    say = progress or silent
    check_folder_target(out_dir, overwrite=overwrite, marker="truth.json")  # before the work
    cfg = resolve_sim_config(scenario, config, duration_s, seed)
    # The scenario's name (hills is city blocks on graded roads), or the config file's.
    name = config.stem if config is not None else scenario or "circles"
    say(f"simulating {cfg.scenario.duration_s:g} s of {name}")
    result = simulate(cfg, noiseless=noiseless)
    say(f"writing {out_dir}")
    paths = write_simulation(result, out_dir, fmt, overwrite=overwrite)
    rec, truth = result.recording, result.truth
    if rec.imu is None or rec.gnss is None:  # pragma: no cover (the simulator makes both)
        raise RuntimeError("simulator produced no IMU or GNSS series")
    dist = float(np.sum(np.linalg.norm(np.diff(truth.enu_m[:, :2], axis=0), axis=1)))
    g = result.params["gnss"]
    return "\n".join(
        [
            f"simulated {name} drive: {cfg.scenario.duration_s:.0f} s, {dist:.0f} m, "
            f"seed {cfg.scenario.seed}{' (noiseless)' if noiseless else ''}",
            f"  IMU {len(rec.imu)} samples at {cfg.imu.rate_hz:g} Hz; GNSS {len(rec.gnss)} fixes "
            f"({g['fixes_total'] - g['fixes_written']} withheld by outages, "
            f"{len(g['outliers'])} outliers), horizontal error RMS "
            f"{g['horizontal_error_rms_m']:.2f} m without outliers and first fixes",
            f"  x_c {cfg.vehicle.x_c_m} m, declination {result.params['declination_deg']:.2f}°",
            *(
                [f"  {len(glitches)} in-range IMU glitches injected (truth.json imu_glitches)"]
                if (glitches := result.params.get("imu_glitches"))
                else []
            ),
            f"  wrote {', '.join(p.name for p in paths.values())} in {out_dir}",
        ]
    )
