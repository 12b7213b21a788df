"""Is the smoother's σ honest? RMS(error/σ) and calibration z-scores on simulated drives.

Usage: python benchmarks/smoother_consistency.py [--seeds 1 2 3 4 5 6 7 8] [--minutes 10]
    [--config configs/smoother-sim.toml] [--imu-errors]

Per seed (level ``city`` drive, no calibration file: hard and soft iron fitted in the graph):
RMS(e/σ) of east, north and heading over the states, and (estimate − truth)/σ of every
calibration unknown (:mod:`gnss_ins.smoother.consistency`); then the values pooled over the
seeds (the GNSS error wanders with a 60 s correlation time, so one 10-min drive holds only
a handful of independent position errors: a single drive's RMS(e/σ) scatters by ±40 %).
Without ``--imu-errors`` the IMU's scale-factor and axis errors are switched off: the
smoother has no states for them (with them, see the note the script prints).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gnss_ins.config.smoother import load_smoother_config
from gnss_ins.factors.residuals import CALIB
from gnss_ins.smoother.consistency import pooled, simulated_consistency

SIM_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "smoother-sim.toml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6, 7, 8])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--config", type=Path, default=SIM_CONFIG)
    ap.add_argument("--imu-errors", action="store_true", help="keep scale and axis errors")
    args = ap.parse_args()
    scfg = load_smoother_config(args.config)
    errors = "on" if args.imu_errors else "off"
    print(f"smoother config: {args.config}; IMU scale/axis errors {errors}")
    states: list[dict[str, float]] = []
    zs: list[dict[str, float]] = []
    for seed in args.seeds:
        s, z = simulated_consistency(seed, args.minutes, scfg, args.imu_errors)
        states.append(s)
        zs.append(z)
        print(
            f"  seed {seed}: RMS(e/σ) east {s['east_nees']:.2f} north {s['north_nees']:.2f} "
            f"heading {s['heading_nees']:.2f}; RMS error {s['east_rmse_m']:.2f} / "
            f"{s['north_rmse_m']:.2f} m, {s['heading_rmse_deg']:.3f}°; RMS σ "
            f"{s['east_sigma_rms_m']:.2f} / {s['north_sigma_rms_m']:.2f} m, "
            f"{s['heading_sigma_rms_deg']:.3f}°",
            flush=True,
        )
        print("    z: " + " ".join(f"{k} {v:+.1f}" for k, v in z.items()), flush=True)
    east = [s["east_nees"] for s in states]
    north = [s["north_nees"] for s in states]
    print(
        f"pooled over {len(states)} seeds: east {pooled(east):.2f}, north {pooled(north):.2f}, "
        f"horizontal {pooled(east + north):.2f}, heading "
        f"{pooled([s['heading_nees'] for s in states]):.2f} (consistent: 0.7-1.4)"
    )
    for name in CALIB:
        inside = sum(abs(z[name]) <= 3.0 for z in zs)
        worst = max(abs(z[name]) for z in zs)
        print(f"  {name}: within 3σ in {inside}/{len(zs)} seeds, worst |z| {worst:.1f}")


if __name__ == "__main__":
    main()
