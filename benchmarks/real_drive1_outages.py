"""Real-data check: drive1 with GPS outages at several places, as one outage study.

Usage: python benchmarks/real_drive1_outages.py [--real DIR] [--durations 10,20,30,60,90]
    [--windows 5] [--workers N] [-o STUDY] [--from STUDY] [--readme README.md]
    [--noise config|auto] [--accel-scale-prior-sigma S]

The same runs as ``gnss-ins study outage drive1.bag --durations 30 --windows 5
--calib-from circles...`` (the windows spread over the moving parts of the drive): each run
smooths the drive with one outage and runs the baseline on the same data; both are scored
by the one withheld-fix metric (:mod:`gnss_ins.eval.withheld`: distance to the estimate's
antenna, each run aligned in time on the fixes it saw). Printed per run: both errors, the
fitted time offsets, and the smoother's x_c and latency, which should agree across runs;
then the table of the README's "How long can the IMU bridge an outage on drive1?"
(:func:`outage_table`, from :func:`gnss_ins.report.study.duration_table`, the study
report's table). ``--readme README.md`` writes it there, between the
``<!-- outage-table -->`` markers; ``--from STUDY`` reads a study folder this script (or
``gnss-ins study outage``) wrote instead of running the study again. ``--noise`` and
``--accel-scale-prior-sigma`` change the smoother's config (one σ for the three axes; 1e-8
holds the accelerometer's scale at zero: the model before it was an unknown). Measured at
30 s (places 70, 168, 301, 486, 599 s): defaults 0.92 m held → 0.91 m estimated,
``--noise auto`` 0.65 → 0.69 m; x_c 0.927-0.930 → 0.922-0.925 m and 1.193-1.218 →
1.199-1.223 m. ``--noise`` defaults to the shipped mode (auto).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import re
import tempfile
from collections.abc import Sequence
from pathlib import Path

from gnss_ins.calib.drive import calibrate_recording
from gnss_ins.config.calib import CalibConfig
from gnss_ins.config.common import Config
from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.io.load import load_recording
from gnss_ins.progress import Progress
from gnss_ins.report.study import DurationRow, duration_table
from gnss_ins.study.engine import LocalEngine
from gnss_ins.study.run import StudyOptions, plan_outage, run_study
from gnss_ins.study.spec import parse_durations

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
MARKERS = ("<!-- outage-table -->", "<!-- /outage-table -->")


def _m(v: float) -> str:
    return f"{v:.2f}" if v < 10 else f"{v:.1f}" if v < 100 else f"{v:.0f}"


def outage_table(rows: Sequence[dict[str, str]]) -> str:
    """The README's table (markdown) from the rows of a study's results.csv."""
    table = duration_table(rows)
    by = {(r.estimator, r.duration_s): r for r in table}
    lines = [
        "| outage | smoother median (range over places) | worst fix | error/σ | "
        "baseline median (range) | worst fix | ratio |",
        "|---|---|---|---|---|---|---|",
    ]
    for d in sorted({r.duration_s for r in table}):
        sm: DurationRow | None = by.get(("smoother", d))
        bl: DurationRow | None = by.get(("baseline", d))
        if sm is None or bl is None:
            continue
        lines.append(
            f"| {d:g} s | {_m(sm.median_m)} m ({_m(sm.low_m)}–{_m(sm.high_m)}) | "
            f"{_m(sm.worst_m)} m | {sm.error_over_sigma:.2f} | {_m(bl.median_m)} m "
            f"({_m(bl.low_m)}–{_m(bl.high_m)}) | {_m(bl.worst_m)} m | "
            f"{sm.median_m / bl.median_m:.2f} |"
        )
    n = {r.runs for r in table}
    lines.append("")
    lines.append(
        f"({'/'.join(map(str, sorted(n)))} places per duration; regenerate with "
        "`python benchmarks/real_drive1_outages.py --readme README.md`.)"
    )
    return "\n".join(lines) + "\n"


def write_readme_table(readme: Path, text: str) -> None:
    """Replace what stands between the :data:`MARKERS` in ``readme`` with ``text``."""
    page = readme.read_text(encoding="utf-8")
    pattern = re.compile(re.escape(MARKERS[0]) + ".*?" + re.escape(MARKERS[1]), re.DOTALL)
    if not pattern.search(page):
        raise SystemExit(f"{readme}: has no {MARKERS[0]} ... {MARKERS[1]} block")
    new = f"{MARKERS[0]}\n{text}{MARKERS[1]}"
    readme.write_text(pattern.sub(lambda _m: new, page, count=1), encoding="utf-8")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--real", type=Path, default=REAL)
    ap.add_argument("--durations", default="10,20,30,60,90")
    ap.add_argument("--windows", type=int, default=5)
    ap.add_argument("--workers", type=int)
    ap.add_argument("-o", "--output", type=Path, help="keep the study folder here")
    ap.add_argument("--from", dest="source", type=Path, help="read this study folder instead")
    ap.add_argument("--readme", type=Path, help="write the table into this README")
    ap.add_argument("--noise", choices=("config", "auto"), default=SmootherConfig().noise.mode)
    ap.add_argument("--accel-scale-prior-sigma", type=float, help="imu.accel_scale_prior_sigma")
    args = ap.parse_args()
    if args.source is not None:
        with (args.source / "results.csv").open(newline="") as f:
            rows = list(csv.DictReader(f))
    else:
        rows = _run(args)
    _print_runs(rows)
    table = outage_table(rows)
    print(table)
    if args.readme is not None:
        write_readme_table(args.readme, table)
        print(f"wrote the table into {args.readme}")


def _run(args: argparse.Namespace) -> list[dict[str, str]]:
    team = args.real / "freecode23-2024-03-24"
    circles = [team / "circles" / "circle_imu.bag", team / "circles" / "circle_gps.bag"]
    rec = load_recording(circles, require=("imu",))
    cal = calibrate_recording(rec, CalibConfig(), Config().stationary, [str(c) for c in circles])
    smoother = SmootherConfig()
    smoother = dataclasses.replace(
        smoother,
        noise=dataclasses.replace(smoother.noise, mode=args.noise),
        imu=dataclasses.replace(
            smoother.imu,
            accel_scale_prior_sigma=(args.accel_scale_prior_sigma,) * 3
            if args.accel_scale_prior_sigma
            else smoother.imu.accel_scale_prior_sigma,
        ),
    )
    opts = StudyOptions(smoother=smoother, calibration=cal, calibration_source="the team's circles")
    plan = plan_outage(
        [[team / "drive1" / "drive1.bag"]], parse_durations(args.durations), args.windows, opts
    )
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.output or Path(tmp) / "study"
        run_study(plan, folder, LocalEngine(args.workers), opts=opts, progress=Progress())
        with (folder / "results.csv").open(newline="") as f:
            return list(csv.DictReader(f))


def _print_runs(rows: Sequence[dict[str, str]]) -> None:
    runs: dict[str, dict[str, dict[str, str]]] = {}
    for r in rows:
        runs.setdefault(r["run"], {})[r["estimator"]] = r
    ratios, xc, lat = [], [], []
    for pair in runs.values():
        s, b = pair["smoother"], pair["baseline"]
        if s["status"] != "ok" or b["status"] != "ok":
            print(f"run {s['run']} failed: {s['error'] or b['error']}")
            continue
        sm, bm = float(s["withheld_median_m"]), float(b["withheld_median_m"])
        ratios.append(sm / bm)
        xc.append(float(s["x_c_m"]))
        lat.append(float(s["gnss_latency_s"]))
        print(
            f"outage {float(s['start_s']):.0f}+{float(s['duration_s']):.0f} s: withheld-fix "
            f"error median smoother {sm:.2f} m (max {float(s['withheld_max_m']):.2f}, offset "
            f"{float(s['time_offset_s']):+.3f} s), baseline {bm:.2f} m (max "
            f"{float(b['withheld_max_m']):.2f}, offset {float(b['time_offset_s']):+.3f} s); "
            f"x_c {xc[-1]:.3f} m, latency {lat[-1]:.3f} s"
        )
    if ratios:
        print(
            f"ratio per run {min(ratios):.2f}-{max(ratios):.2f}; x_c {min(xc):.3f}-"
            f"{max(xc):.3f} m, latency {min(lat):.3f}-{max(lat):.3f} s"
        )


if __name__ == "__main__":
    main()
