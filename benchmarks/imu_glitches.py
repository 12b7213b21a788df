"""In-range IMU glitches (issue 19, item 2): what they cost the smoother, and what the
reader's glitch rule (``gnss_ins/glitches.py``) gives back.

Usage: python benchmarks/imu_glitches.py [--seed 1] [--minutes 10] [--glitches 8]
    [--config configs/smoother.toml] [--noise-auto]

A simulated city drive written to a bag and read back (the reader is where the rule
acts), smoothed with the given config (the shipped defaults unless told), three ways:
clean (no glitches); ``--glitches`` single samples of 140 m/s² on a random accelerometer
axis kept (``read.imu_glitches = "keep"``: the detector off); the same dropped (the
default). Per run: relative 10 s error, horizontal RMSE, heading RMSE, x_c error, and
the reader's glitch count.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

from gnss_ins.config.common import Config, ReadConfig
from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.config.smoother import SmootherConfig, load_smoother_config
from gnss_ins.eval.metrics import trajectory_errors
from gnss_ins.factors.residuals import XC
from gnss_ins.io.load import load_recording
from gnss_ins.sim.simulate import SimResult, simulate, write_simulation
from gnss_ins.smoother.drive import smooth_recording


def run(result: SimResult, bag: Path, scfg: SmootherConfig, glitches: str) -> dict[str, float]:
    """Read ``bag`` with ``read.imu_glitches = glitches``, smooth, compare with the truth."""
    rec = load_recording([bag], Config(read=ReadConfig(imu_glitches=glitches)))
    imu = rec.report.stream("imu")
    counted = 0 if imu is None else sum(v for k, v in imu.counts.items() if "glitch" in k)
    _, sol, traj, _ = smooth_recording(rec, scfg)
    ev = trajectory_errors(traj, result.truth)
    return {
        "rel10": ev["relative_10s_rms_m"],
        "rmse": ev["horizontal"]["rmse_m"],
        "heading": ev["heading_rmse_deg"],
        "x_c_err": float(sol.calib[XC]) - result.params["x_c_m"],
        "counted": counted,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--glitches", type=int, default=8)
    ap.add_argument("--config", type=Path, default=None, help="smoother TOML (shipped defaults)")
    ap.add_argument("--noise-auto", action="store_true", help="as smooth --noise auto")
    args = ap.parse_args()
    scfg = load_smoother_config(args.config) if args.config else SmootherConfig()
    if args.noise_auto:
        scfg = dataclasses.replace(scfg, noise=dataclasses.replace(scfg.noise, mode="auto"))
    base = resolve_sim_config("city", duration_s=args.minutes * 60.0, seed=args.seed)
    glitched = dataclasses.replace(
        base, imu=dataclasses.replace(base.imu, glitch_count=args.glitches)
    )
    print(
        f"city, {args.minutes:g} min, seed {args.seed}, {args.glitches} glitches of "
        f"{glitched.imu.glitch_accel_mps2:g} m/s²; smoother config {args.config or 'defaults'}"
        f"{', noise auto' if args.noise_auto else ''}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for name, cfg, mode in (
            ("clean", base, "drop"),
            ("glitched, kept", glitched, "keep"),
            ("glitched, dropped", glitched, "drop"),
        ):
            result = simulate(cfg)
            bag = write_simulation(result, Path(tmp) / name.replace(", ", "_"))["bag"]
            rows.append((name, run(result, bag, scfg, mode)))
            m = rows[-1][1]
            print(
                f"  {name:18s} rel 10 s {m['rel10']:.3f} m, RMSE {m['rmse']:.3f} m, heading "
                f"{m['heading']:.3f}°, x_c error {100 * m['x_c_err']:+.1f} cm, glitches "
                f"counted {m['counted']:.0f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
