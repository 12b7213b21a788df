"""`--noise auto` by GNSS rate: do the noise scales settle as the states get denser?

Usage: python benchmarks/noise_auto_rates.py [--rate 1 --rate 5 ...] [--no-vibration]
       [--seed 5] [--duration 300]

Simulates a city drive per GNSS rate (states at every fix; faster fixes than
``gnss.max_rate_hz`` are thinned), smooths it with the default config (``--noise auto``,
no magnetometer calibration given: the graph fits it, as ``solver_robustness.py`` does) and
prints the rounds taken and each group's final scale. On a consistent model the scales do
not depend on the rate. ``--no-vibration`` switches the simulated engine/road vibration off.

The declination is the WMM's at the first fix, as ``gnss-ins smooth`` takes it. Left at 0
(the simulated city's is −14°) the magnetometer's heading is 14° off everywhere; its rows,
one per state, weigh that error five or six times over at 5-6 Hz, and the scales ran away
(5 Hz: IMU ×0.55, magnetometer at its ×10 clip) — what this script first measured.
Measured (seed 5, 300 s): nhc ×0.10-0.106, mag ×0.18-0.28, gnss ×0.57-0.62 at 1, 2, 5, 6
and 20 Hz; the IMU ×0.1 (the clip) at 1-2 Hz, ×0.18-0.23 from 5 Hz, vibration or not.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.io.load import load_recording
from gnss_ins.sim.simulate import simulate, write_simulation
from gnss_ins.smoother.drive import smooth_recording
from gnss_ins.smoother.noise_auto import noise_summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rate", type=float, action="append", default=[])
    ap.add_argument("--no-vibration", action="store_true")
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--duration", type=float, default=300.0)
    args = ap.parse_args()
    for rate in args.rate or [1.0, 2.0, 5.0, 6.0, 20.0]:
        cfg = resolve_sim_config("city", duration_s=args.duration, seed=args.seed)
        cfg = dataclasses.replace(cfg, gnss=dataclasses.replace(cfg.gnss, rate_hz=rate))
        if args.no_vibration:
            quiet = {
                f"vibration_{k}": 0.0
                for k in (
                    "idle_accel_mps2",
                    "moving_accel_mps2",
                    "idle_gyro_radps",
                    "moving_gyro_radps",
                )
            }
            cfg = dataclasses.replace(cfg, vehicle=dataclasses.replace(cfg.vehicle, **quiet))  # type: ignore[arg-type]
        with tempfile.TemporaryDirectory() as tmp:
            write_simulation(simulate(cfg), Path(tmp))
            rec = load_recording([Path(tmp) / "drive.bag"])
        _, sol, _, _ = smooth_recording(rec, SmootherConfig())  # WMM declination, as `smooth`
        ns = noise_summary(SmootherConfig(), sol.noise)
        found = ns["scales"]
        assert isinstance(found, dict)
        scales = ", ".join(f"{g} ×{v:.3g}" for g, v in found.items())
        print(f"GNSS {rate:5.1f} Hz, {len(sol.R)} states: {ns['rounds']} rounds; {scales}")


if __name__ == "__main__":
    main()
