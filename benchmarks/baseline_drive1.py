"""The numbers quoted for the baseline (issue 5): calibrate on the freecode23 circles, run the
baseline on drive1, print the measurements.

    .venv/bin/python benchmarks/baseline_drive1.py [--data ../shared/data/real] [--out DIR]
                                                    [--gps-outage 300:60]

Everything goes through the library calls behind ``gnss-ins calibrate`` and
``gnss-ins baseline`` with the default configuration (configs/baseline.toml).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from gnss_ins.calib.ellipse import fit_ellipse
from gnss_ins.io.load import load_recording
from gnss_ins.runs.baseline import run_baseline
from gnss_ins.runs.calibrate import run_calibrate

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--out", type=Path, help="folder for the outputs (default: a temp folder)")
    ap.add_argument("--gps-outage", action="append", default=[], metavar="START_S:DURATION_S")
    args = ap.parse_args()
    base = args.data / "freecode23-2024-03-24"
    out = args.out or Path(tempfile.mkdtemp(prefix="baseline-drive1-"))
    out.mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()
    circles = [base / "circles" / "circle_imu.bag", base / "circles" / "circle_gps.bag"]
    calib = run_calibrate(circles, out / "calib.json", plots_dir=out, overwrite=True)
    t1 = time.perf_counter()
    drive = base / "drive1" / "drive1.bag"
    run = run_baseline(
        [drive], out / "run", calib=out / "calib.json", gps_outages=args.gps_outage, overwrite=True
    )
    t2 = time.perf_counter()

    c = calib.calibration
    fit = c.details["fit"]
    mag = load_recording([drive], require=("mag",)).mag
    assert mag is not None
    drive_ratio = (
        fit_ellipse(mag.field_t[:, :2]).axis_ratio,
        fit_ellipse(c.correct(mag.field_t)[:, :2]).axis_ratio,
    )
    s, d = run.summary, run.summary["details"]
    h = d["heading_vs_gps_course"]
    dr = d["dead_reckoning"]
    w = s["dead_reckoning_within"]
    a = s["omega_xdot_agreement"]
    print(f"outputs in {out} (calibrate {t1 - t0:.1f} s, baseline {t2 - t1:.1f} s)")
    print("calibration (circles, ellipse fit):")
    print(f"  hard iron {np.round(c.hard_iron_t[:2] * 1e6, 2).tolist()} µT")
    print(f"  soft iron {np.round(c.soft_iron[:2, :2], 4).tolist()}")
    print(
        f"  residual {c.residual_rms_t * 1e6:.2f} µT RMS = {c.residual_rms_t / c.radius_t:.2%} of "
        f"{c.radius_t * 1e6:.2f} µT; raw axis ratio {fit['axis_ratio']:.3f}, major axis at "
        f"{fit['rotation_deg']:.1f}°, corrected {fit['corrected_axis_ratio']:.4f}"
    )
    print(
        f"  on drive1's own field: axis ratio {drive_ratio[0]:.3f} raw -> "
        f"{drive_ratio[1]:.3f} calibrated"
    )
    he = c.details["heading_error_removed"]
    print(f"  heading error removed {he['rms_deg']:.1f}° RMS ({he['max_deg']:.1f}° max)")
    mm = c.details["comparison"]["min-max"]
    print(
        f"  min-max method: ratio {mm['axis_ratio']:.3f}, residual "
        f"{mm['residual_rms_t'] * 1e6:.2f} µT, heading differs by "
        f"{mm['heading_difference_to_chosen']['rms_deg']:.2f}° RMS"
    )
    print("heading − GPS course while moving, car axis (RMS / mean / std, degrees):")
    for name, v in h.items():
        print(
            f"  {name:24s} {v['rms_deg']:6.2f} / {v['mean_deg']:6.2f} / {v['std_deg']:6.2f}"
            f"  (n = {v['n']})"
        )
    print(f"  mounting yaw {d['mount_yaw']['yaw_deg']:.2f} ± {d['mount_yaw']['se_deg']:.2f}°")
    print(
        f"  GPS latency {d['gps']['latency_s']:.2f} s "
        f"(correlation {d['gps']['latency_correlation']:.2f})"
    )
    print(
        f"ω·Ẋ vs ÿ_obs: correlation {a['correlation']:.3f}, RMS difference "
        f"{a['rms_difference_mps2']:.3f} m/s², slope {a['slope']:.3f}"
    )
    print(
        f"x_c = {s['x_c_m']:.3f} ± {s['x_c_sigma_m']:.3f} m (independent-samples SE "
        f"{d['x_c']['se_independent_samples_m']:.3f})"
    )
    print(
        f"dead reckoning: within {w['radius_m']:g} m for {w['time_s']:.1f} s "
        f"({w['after_first_motion_s']:.1f} s after the first motion at "
        f"{dr['first_motion_s']:.1f} s); "
        f"end error {dr['end_error_m']:.1f} m, max {dr['max_error_m']:.1f} m; GPS/DR distance "
        f"{dr['distance_ratio_gps_over_dr']:.3f}; speed − GPS "
        f"{d['velocity']['corrected_vs_gps_rms_mps']:.2f} m/s RMS"
    )
    for o in s["gps_outages"]:
        print(
            f"GPS outage {o['start_s']:g} s + {o['duration_s']:g} s: {o['fixes_withheld']} fixes "
            f"withheld; estimate error max {o.get('error_max_m', float('nan')):.1f} m, at the end "
            f"{o.get('error_end_m', float('nan')):.1f} m"
        )


if __name__ == "__main__":
    main()
