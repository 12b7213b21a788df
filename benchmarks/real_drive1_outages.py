"""Real-data check: drive1 with 30 s GPS outages at five places, in separate runs.

Usage: python benchmarks/real_drive1_outages.py [--real DIR] [--calib calib.json]
For each run: the horizontal error at the withheld fixes (antenna position predicted by
the smoother vs the withheld fix: median and max), and x_c, mounting, lever arm and
latency, which should be physically plausible and agree between runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gnss_ins.graph.build import MagModel
from gnss_ins.io.load import load_recording
from gnss_ins.smoother.config import SmootherConfig
from gnss_ins.smoother.run import smooth_recording

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
STARTS_S = (100.0, 200.0, 300.0, 400.0, 500.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--real", type=Path, default=REAL)
    ap.add_argument("--calib", type=Path)
    ap.add_argument("--duration", type=float, default=30.0)
    args = ap.parse_args()
    rec = load_recording([args.real / "freecode23-2024-03-24" / "drive1" / "drive1.bag"])
    mag = None
    if args.calib:
        from gnss_ins.calib.magcal import load_calibration

        mc = load_calibration(args.calib)
        mag = MagModel(mc.soft_iron, mc.hard_iron_t, str(args.calib))
    rows = []
    for start in STARTS_S:
        pb, sol, _, _ = smooth_recording(
            rec, SmootherConfig(), outages_s=[(start, args.duration)], mag_model=mag
        )
        w = np.flatnonzero(pb.fix_withheld)
        c = sol.calib
        ant = sol.p[w] + np.einsum("nij,j->ni", sol.R[w], c[0:3]) - c[3] * sol.v[w]
        err = np.hypot(*(ant[:, :2] - pb.z_enu[w, :2]).T)
        rows.append((start, float(np.median(err)), float(err.max()), c.copy()))
        print(
            f"outage {start:.0f}+{args.duration:.0f} s: withheld-fix error "
            f"median {np.median(err):.2f} m, "
            f"max {err.max():.2f} m; x_c {c[4]:.3f} m, mounting yaw {np.degrees(c[5]):.2f}°, "
            f"pitch {np.degrees(c[6]):.2f}°, arm {np.round(c[0:3], 2).tolist()} m, "
            f"latency {c[3]:.3f} s, converged {sol.converged}"
        )
    med = np.median([r[1] for r in rows])
    cal = np.array([r[3] for r in rows])
    print(
        f"median of the per-run medians: {med:.2f} m; x_c spread {np.ptp(cal[:, 4]):.3f} m, "
        f"latency spread {np.ptp(cal[:, 3]):.3f} s, "
        f"mounting-yaw spread {np.degrees(np.ptp(cal[:, 5])):.2f}°"
    )


if __name__ == "__main__":
    main()
