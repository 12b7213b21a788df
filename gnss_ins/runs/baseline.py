"""``gnss-ins baseline``: one library call that reads a drive, runs the baseline and writes
the run folder.

The run folder (shared with the smoother)::

    trajectory.csv      the usable estimate (gnss_ins.io.trajectory contract), ≥ 1 row per s
    dead_reckoning.csv  pure dead reckoning from the start, same columns
    summary.json        estimator, origin, x_c, calibration, declination, the 2-m time,
                        the ω·Ẋ agreement, the GPS outages, inputs, config, version, details
    config.toml         the resolved configuration
    calib.json          the magnetometer calibration that was used
    figures/*.png       every figure of the report (.svg or .pdf + .png with --figure-format)
    report.html         one self-contained page (figures embedded)
    baseline.tum        trajectory.csv for evo (baseline_base_link.tum: the car's frame), and
                        trajectory.kml for Google Earth
    gnss_fixes.csv      every fix with its time of validity and status (and gnss_fixes.tum)
                        (gnss_ins.io.export; ``gnss-ins export`` writes the other formats)

The folder is written aside and moved into place when complete (:mod:`gnss_ins.io.output`):
an existing non-empty folder is refused unless ``overwrite``, and then replaced only when it
is a previous run folder (it holds ``summary.json``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins import __version__
from gnss_ins.baseline.calibration import (
    CalibrationSource,
    check_one_source,
    resolve_calibration,
)
from gnss_ins.baseline.core import BaselineResult, compute_baseline
from gnss_ins.baseline.gps import Outage, parse_outage
from gnss_ins.config.baseline import BaselineConfig, load_baseline_config, with_time_order
from gnss_ins.config.common import Config, config_to_toml
from gnss_ins.heap import frozen_heap
from gnss_ins.io.export import write_default_exports
from gnss_ins.io.jsonfile import json_text, jsonable, write_summary
from gnss_ins.io.load import load_recording
from gnss_ins.io.output import RunFolder
from gnss_ins.io.trajectory import fix_table, write_fixes_csv, write_trajectory_csv
from gnss_ins.plausible import PLAUSIBLE, X_C_SIGMA_MAX_M, outside
from gnss_ins.progress import silent
from gnss_ins.recording import (
    CIRCLES,
    Recording,
    circles_warnings,
    reading_lines,
    reading_summary,
    reading_warnings,
)
from gnss_ins.report.settings import FigureSettings

FloatArray = NDArray[np.float64]

RUN_MARKER = "summary.json"  # a folder holding it is a previous run (--overwrite may replace)
FIGURES = (
    "calibration",
    "headings",
    "heading_errors",
    "filter_response",
    "velocity",
    "omega_xdot",
    "x_c",
    "dead_reckoning",
    "trajectory",
)


@dataclass(frozen=True)
class BaselineRun:
    """What ``gnss-ins baseline`` computed and wrote."""

    result: BaselineResult
    summary: dict[str, Any]
    out_dir: Path
    files: tuple[Path, ...]

    def text(self) -> str:
        """A short human summary for the command line."""
        s, d = self.summary, self.summary["details"]
        h = d["heading_vs_gps_course"]
        within = s["dead_reckoning_within"]
        agree = s["omega_xdot_agreement"]
        mc = s["mag_calibration"]

        def f(v: Any, fmt: str) -> str:
            return format(v, fmt) if isinstance(v, int | float) else "n/a"

        def pm(sigma: Any, fmt: str) -> str:  # " ± σ" where there is one
            ok = isinstance(sigma, int | float) and math.isfinite(sigma)
            return f" ± {sigma:{fmt}}" if ok else ""

        lines = [
            f"baseline of {', '.join(s['inputs']['drive'])} -> {self.out_dir}",
            f"  {f(d['duration_s'], '.0f')} s, GPS {f(d['distance_gps_m'], '.0f')} m; origin "
            f"{s['origin']['lat_deg']:.6f}, {s['origin']['lon_deg']:.6f}; declination "
            f"{s['declination_deg']:.2f}°; GPS latency {f(d['gps']['latency_s'], '.2f')} s",
            f"  magnetometer: {mc['method']} ({s['inputs']['calibration']['kind']}), residual "
            f"{f(mc['fit_residual_relative'], '.1%')}",
            "  heading vs GPS course while moving (RMS): raw mag "
            f"{f(h['raw_mag']['rms_deg'], '.1f')}°, "
            f"calibrated {f(h['calibrated_mag']['rms_deg'], '.1f')}°, gyro "
            f"{f(h['gyro']['rms_deg'], '.1f')}°, complementary "
            f"{f(h['complementary']['rms_deg'], '.1f')}°; IMU mounting yaw "
            f"{f(d['mount_yaw']['yaw_deg'], '.1f')}{pm(d['mount_yaw']['se_deg'], '.1f')}°",
            f"  ω·Ẋ vs ÿ_obs: correlation {f(agree['correlation'], '.3f')}, RMS difference "
            f"{f(agree['rms_difference_mps2'], '.3f')} m/s²; x_c = {f(s['x_c_m'], '.3f')} ± "
            f"{f(s['x_c_sigma_m'], '.3f')} m",
            f"  dead reckoning within {within['radius_m']:g} m of GPS for "
            f"{f(within['time_s'], '.1f')} s ({f(within['after_first_motion_s'], '.1f')} s "
            f"after the first motion); end error {f(d['dead_reckoning']['end_error_m'], '.0f')} m",
        ]
        lines[1:1] = reading_lines(s.get("reading", {})) + reading_lines(
            s.get("calibration_reading", {}), CIRCLES
        )
        for o in s["gps_outages"]:
            lines.append(
                f"  GPS outage {o['start_s']:g} s + {o['duration_s']:g} s: {o['fixes_withheld']} "
                f"fixes withheld, estimate error max {f(o.get('error_max_m'), '.1f')} m"
            )
        lines += [f"warning: {w}" for w in s.get("warnings", [])]
        lines.append(f"  report: {self.out_dir / 'report.html'}")
        return "\n".join(lines)


def baseline_warnings(res: BaselineResult) -> list[str]:
    """Plain-language warnings for estimates outside :data:`~gnss_ins.plausible.PLAUSIBLE`
    or poorly determined (the smoother's limits)."""
    out = []
    x, se = res.x_c.x_c_m, res.x_c.se_m
    if math.isfinite(x) and outside("x_c_m", x):
        out.append(f"x_c {x:.2f} m is outside the plausible {PLAUSIBLE['x_c_m']} m")
    if math.isfinite(se) and se > X_C_SIGMA_MAX_M:
        out.append(f"x_c is poorly determined (σ {se:.2f} m): the drive needs turns")
    if not math.isfinite(x):
        out.append("x_c could not be fitted: too few moving samples with turns")
    mount = float(res.numbers["mount_yaw"]["yaw_deg"])
    if math.isfinite(mount) and outside("mount_deg", mount):
        limit = PLAUSIBLE["mount_deg"][1]
        out.append(f"IMU mounting yaw {mount:.1f}° is beyond ±{limit:g}°")
    latency = res.numbers["gps"]["latency_s"]
    if latency is not None and math.isfinite(latency) and outside("gnss_latency_s", latency):
        out.append(
            f"GPS latency {latency:.2f} s is outside the plausible {PLAUSIBLE['gnss_latency_s']} s"
        )
    return out


def build_summary(
    res: BaselineResult,
    cal: CalibrationSource,
    cfg: BaselineConfig,
    drive: Sequence[Path],
    outages: Sequence[Outage],
    reading: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The content of ``summary.json``; ``reading``: the read's counts and warnings
    (:func:`gnss_ins.recording.reading_summary`)."""
    n = res.numbers
    reading = reading or {}
    circles = cal.calibration.details.get("reading", {}) if cal.kind == "circles" else {}
    dr = n["dead_reckoning"]
    summary: dict[str, Any] = jsonable(
        {
            "estimator": "baseline",
            "version": __version__,
            "origin": {
                "lat_deg": res.frame.lat_deg,
                "lon_deg": res.frame.lon_deg,
                "alt_m": res.frame.alt_m,
            },
            "first_message_ns": res.t0_ns,
            "x_c_m": res.x_c.x_c_m,
            "x_c_sigma_m": res.x_c.se_m,
            "gnss_latency_s": n["gps"]["latency_s"],
            "imu_mounting_yaw_deg": n["mount_yaw"]["yaw_deg"],
            "imu_mounting_yaw_sigma_deg": n["mount_yaw"]["se_deg"],
            "mag_calibration": cal.calibration.to_dict(),
            "declination_deg": res.declination_deg,
            "declination_source": res.declination_source,
            "dead_reckoning_within": {
                "radius_m": dr["within_m"],
                "time_s": dr["within_s"],
                "after_first_motion_s": dr["within_after_first_motion_s"],
            },
            "omega_xdot_agreement": res.agreement.to_dict(),
            "gps_outages": n["gps_outages"],
            "inputs": {
                "drive": [str(p) for p in drive],
                "calibration": {"kind": cal.kind, "description": cal.description},
                "gps_outages": [f"{o.start_s:g}:{o.duration_s:g}" for o in outages],
            },
            "warnings": reading_warnings(reading)
            + circles_warnings(circles)
            + baseline_warnings(res)
            + list(n["warnings"]),
            "reading": reading,
            **({"calibration_reading": circles} if circles else {}),
            "config": dataclasses.asdict(cfg),
            "details": n,
        }
    )
    return summary


def run_baseline(
    paths: Sequence[Path] | Recording,
    out_dir: Path,
    *,
    calib: Path | None = None,
    calib_from: Sequence[Path] = (),
    config: Path | BaselineConfig | None = None,
    gps_outages: Sequence[str | Outage] = (),
    msg_dirs: Sequence[Path] = (),
    topics: dict[str, str] | None = None,
    time_order: str | None = None,
    overwrite: bool = False,
    figures: FigureSettings | None = None,
    progress: Callable[[str], None] | None = None,
    calibration: CalibrationSource | None = None,
) -> BaselineRun:
    """``gnss-ins baseline``: the classic pipeline on a drive, written to a run folder.

    Args:
        paths: the drive's files (IMU and GPS may be apart), or a recording read already
            (then ``msg_dirs`` and ``topics`` only apply to ``calib_from``).
        out_dir: the run folder (new or empty, unless ``overwrite``).
        calib: a ``calib.json`` from ``gnss-ins calibrate``; or
        calib_from: circles files to calibrate from; neither: the drive calibrates itself.
        config: a baseline TOML file (``configs/baseline.toml`` documents every key), or
            the config itself.
        gps_outages: ``START_S:DURATION_S`` windows (seconds from the first message) whose
            fixes are withheld from the estimate.
        msg_dirs, topics, time_order: reading options, as for ``gnss-ins inspect``.
        overwrite: replace the outputs of a previous run in ``out_dir``.
        figures: how the figures are written (format, DPI).
        progress: called with a line at each stage (the command prints it on stderr).
        calibration: ``calib_from``'s fit made already by the caller (``smooth`` fits the
            same circles with the same settings): used instead of reading them again.
    """
    say = progress or silent
    base = config if isinstance(config, BaselineConfig) else load_baseline_config(config)
    cfg = with_time_order(base, time_order)
    outages = [o if isinstance(o, Outage) else parse_outage(o) for o in gps_outages]
    check_one_source(calib, calib_from)
    with RunFolder(out_dir, overwrite=overwrite, marker=RUN_MARKER) as folder:
        if isinstance(paths, Recording):
            drive, names = paths, [Path(s) for s in paths.report.sources]
        else:
            say(f"reading {', '.join(p.name for p in paths)}")
            drive = load_recording(
                paths,
                Config(cfg.read, cfg.stationary),
                msg_dirs,
                topics,
                require=("imu", "mag", "gps"),
            )
            names = list(paths)
        if calibration is not None:  # fitted by the caller to the same files (smooth's)
            cal = calibration
        else:
            say("calibrating the magnetometer" if calib is None else f"reading {calib}")
            cal = resolve_calibration(drive, cfg, calib, calib_from, msg_dirs, topics)
        say("heading, forward velocity, dead reckoning and x_c")
        res = compute_baseline(drive, cal.calibration, cfg, outages)
        summary = build_summary(res, cal, cfg, names, outages, reading_summary(drive.report))
        say("drawing the figures and the report")
        with folder.writing() as stage:
            written = write_run_folder(stage, res, cal, drive, cfg, summary, figures, say)
    files = tuple(out_dir / p.relative_to(folder.path) for p in written)
    return BaselineRun(res, summary, out_dir, files)


def write_run_folder(
    stage: Path,
    res: BaselineResult,
    cal: CalibrationSource,
    drive: Recording,
    cfg: BaselineConfig,
    summary: dict[str, Any],
    figures: FigureSettings | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[Path]:
    """Write every file of the run folder into ``stage``; returns their paths. ``progress``
    gets a line per figure and for the exports."""
    from gnss_ins.report.baseline import write_figures, write_html

    say = progress or silent
    (stage / "figures").mkdir(parents=True, exist_ok=True)
    files = [stage / "trajectory.csv", stage / "dead_reckoning.csv"]
    write_trajectory_csv(res.trajectory, files[0])
    write_trajectory_csv(res.dead_reckoning, files[1])
    files.append(write_summary(stage / "summary.json", summary))
    if drive.gnss is not None:
        fixes = fix_table(
            drive.gnss,
            summary["gnss_latency_s"],
            cfg.gps.min_fix_quality,
            [Outage(o["start_s"], o["duration_s"]) for o in summary["gps_outages"]],
            summary["first_message_ns"],
        )
        files.append(write_fixes_csv(fixes, stage / "gnss_fixes.csv"))
    for name, text in (
        ("config.toml", config_to_toml(cfg)),
        ("calib.json", json_text(cal.calibration.to_dict())),
    ):
        (stage / name).write_text(text, encoding="utf-8")
        files.append(stage / name)
    with frozen_heap():
        images = write_figures(res, cal, drive, stage / "figures", cfg, figures, say)
        files += sorted((stage / "figures").iterdir())  # a pdf's PNG copy too
        files.append(write_html(stage / "report.html", res, summary, images))
        say("writing the exports (TUM of the IMU and of base_link, KML)")
        files += write_default_exports(stage)
    return files
