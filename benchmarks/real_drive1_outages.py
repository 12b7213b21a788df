"""Real-data check: drive1 with 30 s GPS outages at five places, in separate runs.

Usage: python benchmarks/real_drive1_outages.py [--real DIR] [--duration 30]
Each run is the full `gnss-ins smooth` (magnetometer calibrated from the team's circles, the
baseline run on the same data). Printed per run: the horizontal error at the withheld fixes
for the smoother (its predicted antenna) and the baseline (its IMU position), and the
smoother's x_c, mounting, lever arm and latency, which should be plausible and agree.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from gnss_ins.smoother.run import run_smooth

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
STARTS_S = (100.0, 200.0, 300.0, 400.0, 500.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--real", type=Path, default=REAL)
    ap.add_argument("--duration", type=float, default=30.0)
    args = ap.parse_args()
    team = args.real / "freecode23-2024-03-24"
    circles = [team / "circles" / "circle_imu.bag", team / "circles" / "circle_gps.bag"]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for start in STARTS_S:
            res = run_smooth(
                [team / "drive1" / "drive1.bag"],
                Path(tmp) / f"run{start:.0f}",
                calib_from=circles,
                outages=[(start, args.duration)],
            )
            s = res.summary
            w = s["comparison"]["withheld_fix_error_m"]
            rows.append((w["smoother"]["median"], w["baseline"]["median"], s))
            print(
                f"outage {start:.0f}+{args.duration:.0f} s: withheld-fix error median smoother "
                f"{w['smoother']['median']:.2f} m (max {w['smoother']['max']:.2f}), baseline "
                f"{w['baseline']['median']:.2f} m (max {w['baseline']['max']:.2f}); x_c "
                f"{s['x_c_m']:.3f} m, mounting yaw {s['imu_mounting_rpy_deg'][2]:.2f}°, pitch "
                f"{s['imu_mounting_rpy_deg'][1]:.2f}°, arm "
                f"{np.round(s['gnss_antenna_lever_arm_m'], 2).tolist()} m, latency "
                f"{s['gnss_latency_s']:.3f} s, converged {s['converged']}"
            )
    sm = np.median([r[0] for r in rows])
    bm = np.median([r[1] for r in rows])
    xc = [r[2]["x_c_m"] for r in rows]
    lat = [r[2]["gnss_latency_s"] for r in rows]
    print(
        f"median over runs: smoother {sm:.2f} m, baseline {bm:.2f} m (ratio {sm / bm:.2f}); "
        f"x_c spread {np.ptp(xc):.3f} m, latency spread {np.ptp(lat):.3f} s"
    )


if __name__ == "__main__":
    main()
