"""No solve lost: the awkward drives of the solver-core issue, each with the default noise
and with `--noise auto`; every one must return a solution, and any σ that cannot be
determined is named.

Usage: python benchmarks/solver_robustness.py [--seed 5] [--only NAME]
Prints one line per drive and mode: stop reason, iterations, seconds, the largest
horizontal position σ and the unknowns named undetermined (or the error, if one is lost).
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.errors import GnssInsError
from gnss_ins.io.load import load_recording
from gnss_ins.sim.simulate import simulate, write_simulation
from gnss_ins.smoother.drive import smooth_recording

DRIVES = {  # name: (duration s, noiseless, GNSS rate Hz, outage (start, length) or None)
    "60 s": (60.0, False, 1.0, None),
    "120 s": (120.0, False, 1.0, None),
    "180 s": (180.0, False, 1.0, None),
    "noiseless 300 s": (300.0, True, 1.0, None),
    "GNSS first 30 s of 300 s": (300.0, False, 1.0, (30.0, 300.0)),
    "20 Hz receiver 300 s": (300.0, False, 20.0, None),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--only", action="append", default=[])
    args = ap.parse_args()
    lost = 0
    with tempfile.TemporaryDirectory() as tmp:
        for name, (duration, noiseless, rate, outage) in DRIVES.items():
            if args.only and name not in args.only:
                continue
            cfg = resolve_sim_config("city", duration_s=duration, seed=args.seed)
            cfg = dataclasses.replace(cfg, gnss=dataclasses.replace(cfg.gnss, rate_hz=rate))
            root = Path(tmp) / name.replace(" ", "_")
            write_simulation(simulate(cfg, noiseless=noiseless), root)
            rec = load_recording([root / "drive.bag"])
            for mode in ("config", "auto"):
                base = SmootherConfig()
                smoother = dataclasses.replace(
                    base, noise=dataclasses.replace(base.noise, mode=mode)
                )
                t = time.perf_counter()
                try:
                    _, sol, _, _ = smooth_recording(
                        rec, smoother, outages_s=[outage] if outage else None
                    )  # the declination from the WMM at the first fix, as `smooth` does
                except GnssInsError as err:
                    lost += 1
                    print(f"{name:26s} {mode:6s} LOST: {err}")
                    continue
                sp = sol.sigma_p
                worst = float(np.nanmax(np.hypot(sp[:, 0], sp[:, 1]))) if sp is not None else 0
                print(
                    f"{name:26s} {mode:6s} {sol.stop_reason.split(':')[0]:15s} "
                    f"{sol.iterations:3d} it {time.perf_counter() - t:6.2f} s  "
                    f"worst σ_h {worst:7.2f} m  undetermined: {sol.undetermined or 'none'}"
                )
    print(f"{lost} solves lost")


if __name__ == "__main__":
    main()
