"""``gnss-ins smooth``: read, build, solve, and write the run folder.

The run folder (shared with the baseline): ``trajectory.csv`` at ``--rate`` (the contract's
columns, then ``sigma_east_m, sigma_north_m, sigma_up_m, sigma_heading_deg``; between the
states from the IMU, :mod:`gnss_ins.smoother.trajectory`), ``states.csv`` (the same columns
at the states), ``smoother.tum``, ``smoother_base_link.tum``, ``gnss_fixes.csv`` / ``.tum`` and
``trajectory.kml`` (:mod:`gnss_ins.io.export`),
``summary.json``, ``config.toml`` (resolved), and with ``--truth`` an ``eval.json`` (of
``trajectory.csv``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gnss_ins.baseline.calibration import CalibrationSource, circles_source
from gnss_ins.config.common import Config, config_to_toml
from gnss_ins.config.smoother import (
    TRAJECTORY_RATE_HZ,
    SmoothConfig,
    SmootherConfig,
    load_smooth_config,
)
from gnss_ins.errors import GnssInsError, InputError, OutputError
from gnss_ins.eval.metrics import (
    check_overlap,
    same_drive_warnings,
    trajectory_at,
    trajectory_errors,
)
from gnss_ins.factors.problem import MagModel, Problem
from gnss_ins.factors.residuals import (
    CALIB_UNKNOWN,
    sigma_key,
)
from gnss_ins.fixes import Outage
from gnss_ins.heap import frozen_heap
from gnss_ins.io.export import write_default_exports
from gnss_ins.io.jsonfile import write_json, write_summary
from gnss_ins.io.load import load_recording
from gnss_ins.io.output import RunFolder
from gnss_ins.io.trajectory import (
    fix_table,
    load_truth,
    read_trajectory_csv,
    write_fixes_csv,
    write_trajectory_csv,
)
from gnss_ins.outage import outage
from gnss_ins.recording import (
    CIRCLES,
    Recording,
    circles_warnings,
    reading_lines,
    reading_summary,
    reading_warnings,
)
from gnss_ins.report.settings import FigureSettings
from gnss_ins.series import Trajectory
from gnss_ins.smoother.noise_auto import noise_text
from gnss_ins.smoother.predict import trajectory_withheld_score, withheld_score
from gnss_ins.smoother.solve import Solution
from gnss_ins.smoother.trajectory import (
    check_rate,
    grid_trajectory,
    state_sigmas,
)

if TYPE_CHECKING:
    from gnss_ins.config.baseline import BaselineConfig
from gnss_ins.smoother.drive import mag_model_from, smooth_recording, smooth_summary


@dataclass
class SmoothResult:
    problem: Problem
    solution: Solution
    trajectory: Trajectory
    summary: dict[str, Any]
    out_dir: Path | None

    def text(self) -> str:
        """What ``gnss-ins smooth`` prints: the headline results, the warnings, the report."""
        return smooth_text(self.summary, self.out_dir)


def smooth_text(s: dict[str, Any], out_dir: Path | None) -> str:
    """The console's summary of a smoother run (from its ``summary.json`` content)."""

    def pm(name: str) -> str:
        return _pm_of(s, name)

    lines = [
        f"smoothed {', '.join(s['inputs']['drive'])}: {s['states']} states, "
        f"{s['iterations']} iterations, {_stop_text(s)}",
    ]
    lines += reading_lines(s.get("reading", {}))
    lines += reading_lines(s.get("calibration_reading", {}), CIRCLES)
    arm = s["gnss_antenna_lever_arm_m"]
    arm_sd = s.get("gnss_antenna_lever_arm_sigma_m") or [None] * 3
    rpy, rpy_sd = s["imu_mounting_rpy_deg"], s.get("imu_mounting_sigma_deg") or [None] * 3
    lines.append(
        f"  x_c {pm('x_c_m')}; GNSS latency {pm('latency_s')}; "
        f"IMU mounting yaw {_pm(rpy[2], rpy_sd[2], 2, '°')}, pitch {_pm(rpy[1], rpy_sd[1], 2, '°')}"
    )
    if "rear_slip_s" in s:
        lines.append(f"  rear-axle slip {pm('rear_slip_s')} × the lateral acceleration")
    if s.get("pitch_centre_sigma_m") is not None:
        lines.append(f"  pitch centre {pm('pitch_centre_m')} ahead of the rear axle")
    lines.append(
        "  antenna lever arm (forward, left, up) "
        + ", ".join(_pm(a, sd, 2, "") for a, sd in zip(arm, arm_sd, strict=True))
        + " m"
    )
    scale = s.get("accel_scale")
    if scale:
        scale_sd = s.get("accel_scale_sigma") or [None] * 3
        bias = s.get("imu_bias", {}).get("accel_mps2_mean", [])
        lines.append(
            "  accelerometer scale error (x, y, z) "
            + ", ".join(
                _pm(100 * a, None if sd is None else 100 * sd, 2, "")
                for a, sd in zip(scale, scale_sd, strict=True)
            )
            + " %"
            + (f"; mean bias {', '.join(f'{b:.3f}' for b in bias)} m/s²" if bias else "")
        )
    comp = s.get("comparison", {})
    w = comp.get("withheld_fix_error_m")
    if w and w.get("n"):
        lines.append(
            f"  withheld fixes ({w['n']}), median / max: smoother "
            f"{w['smoother']['median']:.2f} / {w['smoother']['max']:.2f} m, baseline "
            f"{w['baseline']['median']:.2f} / {w['baseline']['max']:.2f} m"
        )
    elif comp.get("horizontal_difference_m"):
        lines.append(_baseline_line(s, comp))
    if s.get("withheld_fix_error_m", {}).get("n") and not (w and w.get("n")):
        w = s["withheld_fix_error_m"]
        lines.append(
            f"  withheld fixes ({w['n']}), median / max: smoother {w['median']:.2f} / "
            f"{w['max']:.2f} m"
        )
    ev = s.get("eval")
    if ev:
        text = f"  against the truth: horizontal RMSE smoother {ev['horizontal']['rmse_m']:.2f} m"
        tb = comp.get("truth", {}).get("baseline")
        if tb:
            text += f", baseline {tb['horizontal']['rmse_m']:.2f} m"
        text += f"; heading RMSE smoother {ev['heading_rmse_deg']:.2f}°"
        if tb:
            text += f", baseline {tb['heading_rmse_deg']:.2f}°"
        lines.append(text)
    noise = noise_text(s.get("noise", {}))
    if noise:
        lines.append(noise)
    if s.get("baseline_error"):
        lines.append(f"  baseline not run: {s['baseline_error']}")
    lines += [f"warning: {w}" for w in s.get("warnings", [])]
    if out_dir is not None:
        lines.append(f"report: {out_dir / 'report.html'}")
    return "\n".join(lines)


def _baseline_on_grid(cfg: BaselineConfig, rate_hz: float) -> BaselineConfig:
    """The baseline's config with trajectory.csv at ``smooth --rate`` (one grid for both
    estimators; below the baseline's 1 row/s minimum its own rate stays)."""
    if rate_hz < 1.0:
        return cfg
    return dataclasses.replace(cfg, output=dataclasses.replace(cfg.output, rate_hz=rate_hz))


def _stop_text(s: dict[str, Any]) -> str:
    """Why the solve stopped, said once: the stop reason when it starts with the state
    ("converged: relative cost decrease ..."), else the state and the reason."""
    stop = s.get("stop_reason") or ""
    state = "converged" if s["converged"] else "NOT converged"
    if stop.startswith(state):
        return str(stop)
    return state + (f" ({stop})" if stop else "")


def _baseline_line(s: dict[str, Any], comp: dict[str, Any]) -> str:
    """The baseline's numbers beside the smoother's when no fix was withheld: how far the
    two estimates are apart, and the baseline's own x_c and mounting yaw."""
    hd, dh = comp["horizontal_difference_m"], comp["heading_difference_deg"]
    b = s.get("baseline", {})
    text = (
        f"  baseline: {hd['rms']:.2f} m RMS (max {hd['max']:.2f} m) and {dh['rms']:.2f}° RMS "
        "from the smoother"
    )
    if b:
        text += f"; its x_c {_pm_of(b, 'x_c_m')}, IMU mounting yaw {_pm_of(b, 'mount_yaw_rad')}"
    return text


def _pm_of(s: dict[str, Any], name: str) -> str:
    """:func:`_pm` of a calibration unknown (by its CALIB name) in a summary: its value and σ
    under the unknown's summary keys, in its shown unit and decimals."""
    u = CALIB_UNKNOWN[name]
    value, sigma = (u.shown_from_summary(s.get(k)) for k in (u.summary, sigma_key(u.summary)))
    return _pm(value, sigma, u.decimals, u.shown)


def _pm(value: Any, sigma: Any, decimals: int, unit: str) -> str:
    """``value ± sigma unit`` rounded; ``n/a`` where missing."""

    def f(v: Any) -> str:
        ok = isinstance(v, int | float) and np.isfinite(v)
        return f"{v:.{decimals}f}" if ok else "n/a"

    sep = "" if unit in ("", "°") else " "
    if not isinstance(sigma, int | float) or not np.isfinite(sigma):
        return f"{f(value)}{sep}{unit}"
    return f"{f(value)} ± {f(sigma)}{sep}{unit}"


def run_smooth(
    inputs: Sequence[Path] | Recording,
    out_dir: Path,
    *,
    config: Path | SmoothConfig | None = None,
    msg_dirs: Sequence[Path] = (),
    topics: dict[str, str] | None = None,
    calib: Path | None = None,
    calib_from: Sequence[Path] = (),
    outages: Sequence[tuple[float, float]] = (),
    truth: Path | None = None,
    baseline: bool = True,
    overwrite: bool = False,
    figures: FigureSettings | None = None,
    rate_hz: float = TRAJECTORY_RATE_HZ,
    time_order: str | None = None,
    noise: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> SmoothResult:
    """The ``smooth`` command: read the drive, smooth it, write the run folder.

    ``inputs`` are the drive's files, or a recording read already (a study reads each drive
    once per worker); ``read_cfg``, ``msg_dirs`` and ``topics`` then only apply to
    ``calib_from``. With ``baseline`` (the default) the complementary baseline runs on the
    same recording into ``OUT/baseline/`` and ``comparison.json`` / ``report.html`` compare
    the two. ``rate_hz``: rows per second of ``trajectory.csv`` (``states.csv`` keeps the
    states).
    """
    t_start = time.perf_counter()
    check_rate(rate_hz)
    full = _smooth_config(config, time_order, noise)
    cfg = full.smoother
    rcfg = Config(full.read, full.stationary)
    outages = [(o.start_s, o.duration_s) for o in (outage(a, b) for a, b in outages)]
    say = progress or (lambda _l: None)
    with RunFolder(out_dir, overwrite=overwrite, marker="summary.json") as folder:
        stage = folder.path
        t = time.perf_counter()
        rec, names = _read_drive(inputs, rcfg, msg_dirs, topics)
        t_read = time.perf_counter() - t
        n_imu = len(rec.imu) if rec.imu else 0
        say(f"read {n_imu} IMU samples and {len(rec.gnss) if rec.gnss else 0} fixes")
        mag_model, cal_source = _magnetometer(full, rcfg, calib, calib_from, msg_dirs, topics, say)
        calib_data = None if cal_source is None else cal_source.calibration.to_dict()
        t_calib = time.perf_counter() - t - t_read
        pb, sol, traj, timings = smooth_recording(
            rec, cfg, outages_s=list(outages), mag_model=mag_model, progress=say
        )
        timings = {
            "reading_s": t_read,
            **({"calibration_s": t_calib} if calib_from else {}),
            **timings,
        }
        if rec.imu is None:  # build_problem has refused it already
            raise InputError("the smoother needs an IMU stream")
        t = time.perf_counter()
        say(f"the trajectory at {rate_hz:g} Hz on the output grid")
        dense = grid_trajectory(pb, sol, rec.imu, rate_hz)
        timings["trajectory_s"] = time.perf_counter() - t
        truth_traj, ev = _against_truth(truth, dense.trajectory, pb, outages, timings)
        with folder.writing():
            t = time.perf_counter()
            say(f"writing trajectory.csv ({len(dense.trajectory)} rows) and states.csv")
            if calib_data is not None:
                write_json(stage / "calib.json", calib_data)
            write_trajectory_csv(dense.trajectory, stage / "trajectory.csv", dense.sigma)
            write_trajectory_csv(traj, stage / "states.csv", state_sigmas(sol))
            (stage / "config.toml").write_text(config_to_toml(full), encoding="utf-8")
            timings["writing_s"] = time.perf_counter() - t
            t = time.perf_counter()
            summary = smooth_summary(pb, sol, cfg, names, list(outages), timings, rcfg)
            _add_reading(summary, rec, pb, cfg, outages, calib_data, stage)
            timings["summary_s"] = time.perf_counter() - t
            if ev is not None:
                write_json(stage / "eval.json", ev)
                summary["eval"] = ev
                summary["warnings"] += ev["warnings"]
        base_traj, base_summary = None, None
        if baseline:
            base = _baseline_beside(
                rec,
                stage,
                full,
                (calib, calib_from, cal_source),
                outages,
                msg_dirs,
                topics,
                figures,
                rate_hz,
                say,
            )
            if isinstance(base, str):  # the smoother's result stands without its comparison
                summary["baseline_error"] = base
            else:
                base_traj, base_summary, baseline_s = base
                summary["timings_s"]["baseline_s"] = baseline_s
                comparison = compare_runs(pb, sol, traj, base_traj, truth_traj, list(outages))
                _add_comparison(summary, comparison, base_summary)
                with folder.writing():
                    write_json(stage / "comparison.json", comparison)
        with folder.writing(), frozen_heap():
            _report_and_exports(
                stage,
                pb,
                sol,
                traj,
                base_traj,
                truth_traj,
                summary,
                outages,
                figures,
                base_summary,
                say,
            )
            timings["total_s"] = time.perf_counter() - t_start
            write_summary(stage / "summary.json", summary)  # with every stage's time
    return SmoothResult(pb, sol, traj, summary, out_dir)


def _read_drive(
    inputs: Sequence[Path] | Recording,
    rcfg: Config,
    msg_dirs: Sequence[Path],
    topics: dict[str, str] | None,
) -> tuple[Recording, list[str]]:
    """The drive (read here, or as given) and the names of its sources."""
    if isinstance(inputs, Recording):
        return inputs, list(inputs.report.sources)
    return load_recording(list(inputs), rcfg, msg_dirs, topics), [str(p) for p in inputs]


def _smooth_config(
    config: Path | SmoothConfig | None, time_order: str | None, noise: str | None
) -> SmoothConfig:
    """The configuration with the command line's ``--time-order`` and ``--noise`` on it."""
    full = config if isinstance(config, SmoothConfig) else load_smooth_config(config)
    if time_order:
        full = dataclasses.replace(full, read=dataclasses.replace(full.read, time_order=time_order))
    if noise:
        full = dataclasses.replace(full, noise=dataclasses.replace(full.noise, mode=noise))
    return full


def _magnetometer(
    full: SmoothConfig,
    rcfg: Config,
    calib: Path | None,
    calib_from: Sequence[Path],
    msg_dirs: Sequence[Path],
    topics: dict[str, str] | None,
    say: Callable[[str], None],
) -> tuple[MagModel | None, CalibrationSource | None]:
    """The magnetometer model from calib.json or from circles read here (then also their fit,
    written beside the run as calib.json and taken by the baseline beside, so it does not
    read and fit them again); None: the graph fits it."""
    cfg = full.smoother
    if calib is not None:
        from gnss_ins.calib.magcal import load_calibration

        mc = load_calibration(calib)
        return mag_model_from(mc, cfg, f"{calib} ({mc.method})"), None
    if not calib_from:
        return None, None
    from gnss_ins.calib.drive import calibrate_circles

    circles = load_recording(list(calib_from), rcfg, msg_dirs, topics, require=("imu",))
    mc = calibrate_circles(circles, full.calib, rcfg.stationary, [str(c) for c in calib_from])
    model = mag_model_from(
        mc, cfg, f"calibrated from {', '.join(map(str, calib_from))} ({mc.method})"
    )
    say(
        f"magnetometer calibrated from the circles: {mc.method}, "
        f"residual {mc.residual_rms_t * 1e6:.2f} µT"
    )
    return model, circles_source(mc, calib_from, circles)


def _against_truth(
    truth: Path | None,
    dense: Trajectory,
    pb: Problem,
    outages: list[tuple[float, float]],
    timings: dict[str, float],
) -> tuple[Trajectory | None, dict[str, Any] | None]:
    """The truth (``--truth``) and the errors against it, with the same-drive warnings."""
    if truth is None:
        return None, None
    t = time.perf_counter()
    truth_traj, _ = load_truth(truth)
    overlap = check_overlap(dense, truth_traj, "the smoothed run", str(truth))
    ev = trajectory_errors(dense, truth_traj, list(outages), pb.first_message_ns)
    ev["warnings"] = same_drive_warnings(ev, overlap)
    timings["truth_s"] = time.perf_counter() - t
    return truth_traj, ev


def _add_reading(
    summary: dict[str, Any],
    rec: Recording,
    pb: Problem,
    cfg: SmootherConfig,
    outages: list[tuple[float, float]],
    calib_data: dict[str, Any] | None,
    stage: Path,
) -> None:
    """gnss_fixes.csv, and what the reader counted (the drive's, the circles') with its
    warnings first."""
    if rec.gnss is not None:
        fixes = fix_table(
            rec.gnss,
            summary["gnss_latency_s"],
            cfg.gnss.min_fix_quality,
            [Outage(a, b) for a, b in outages],
            pb.first_message_ns,
            summary["gps_fixes_rejected"],
        )
        write_fixes_csv(fixes, stage / "gnss_fixes.csv")
    summary["reading"] = reading_summary(rec.report)
    summary["warnings"] = reading_warnings(summary["reading"]) + summary["warnings"]
    if calib_data is not None:  # calibrated here from the circles: their read too
        summary["calibration_reading"] = calib_data["reading"]
        summary["warnings"] = circles_warnings(calib_data["reading"]) + summary["warnings"]


def _baseline_beside(
    rec: Recording,
    stage: Path,
    full: SmoothConfig,
    magnetometer: tuple[Path | None, Sequence[Path], CalibrationSource | None],
    outages: list[tuple[float, float]],
    msg_dirs: Sequence[Path],
    topics: dict[str, str] | None,
    figures: FigureSettings | None,
    rate_hz: float,
    say: Callable[[str], None],
) -> tuple[Trajectory, dict[str, Any], float] | str:
    """The baseline on the same recording into ``stage/baseline``: its trajectory, summary
    and time, or why it could not run (a failure to write is raised). ``magnetometer``:
    ``--calib``, ``--calib-from`` and the circles' fit made already (or None)."""
    from gnss_ins.runs.baseline import run_baseline

    calib, calib_from, fitted = magnetometer
    say("running the complementary baseline on the same data")
    t = time.perf_counter()
    try:
        brun = run_baseline(
            rec,
            stage / "baseline",
            calib=calib,  # or the same circles (a path in the staging folder
            calib_from=calib_from,  # would be recorded in its summary)
            calibration=fitted,
            config=_baseline_on_grid(full.baseline, rate_hz),
            gps_outages=[Outage(a, b) for a, b in outages],
            msg_dirs=msg_dirs,
            topics=topics,
            figures=figures,
            progress=lambda line: say(f"baseline: {line}"),
        )
    except OutputError:
        raise
    except GnssInsError as err:
        say(f"baseline not run: {err}")
        return str(err)
    bo = brun.summary["origin"]
    base_traj, _ = read_trajectory_csv(
        stage / "baseline" / "trajectory.csv", (bo["lat_deg"], bo["lon_deg"], bo["alt_m"])
    )
    return base_traj, brun.summary, time.perf_counter() - t


def _report_and_exports(
    stage: Path,
    pb: Problem,
    sol: Solution,
    traj: Trajectory,
    base_traj: Trajectory | None,
    truth_traj: Trajectory | None,
    summary: dict[str, Any],
    outages: list[tuple[float, float]],
    figures: FigureSettings | None,
    base_summary: dict[str, Any] | None,
    say: Callable[[str], None],
) -> None:
    """The figures and report.html, then summary.json and the default exports (which read
    it), each stage's time into the summary's timings."""
    from gnss_ins.report.smoother import write_smoother_report

    timings = summary["timings_s"]
    say("drawing the figures and the report")
    t = time.perf_counter()
    write_smoother_report(
        stage,
        pb,
        sol,
        traj,
        base_traj,
        truth_traj,
        summary,
        list(outages),
        figures,
        base_summary,
        progress=say,
    )
    timings["report_s"] = time.perf_counter() - t
    t = time.perf_counter()
    say("writing the exports (TUM of the IMU and of base_link, KML)")
    write_summary(stage / "summary.json", summary)  # the exports read it
    write_default_exports(stage)
    timings["exports_s"] = time.perf_counter() - t


def _add_comparison(
    summary: dict[str, Any], comparison: dict[str, Any], base_summary: dict[str, Any]
) -> None:
    """The comparison with the baseline, and the baseline's numbers the console prints
    beside the smoother's."""
    summary["comparison"] = comparison
    keys = ("x_c_m", "x_c_sigma_m", "imu_mounting_yaw_deg", "imu_mounting_yaw_sigma_deg")
    summary["baseline"] = {k: base_summary.get(k) for k in keys}


def compare_runs(
    pb: Problem,
    sol: Solution,
    traj: Trajectory,
    base: Trajectory,
    truth: Trajectory | None,
    outages: list[tuple[float, float]],
) -> dict[str, Any]:
    """Smoother vs baseline (``comparison.json``): their differences, their errors at the
    withheld fixes, and with a truth both errors."""
    frame = pb.frame
    stamps = traj.stamp_ns
    inside = (stamps >= base.stamp_ns[0]) & (stamps <= base.stamp_ns[-1])
    bp, bh = trajectory_at(base, stamps[inside], frame)
    d = np.hypot(*(sol.p[inside, :2] - bp[:, :2]).T)
    dh = (traj.heading_deg[inside] - bh + 180.0) % 360.0 - 180.0
    out: dict[str, Any] = {
        "horizontal_difference_m": {"rms": float(np.sqrt(np.mean(d**2))), "max": float(d.max())},
        "heading_difference_deg": {
            "rms": float(np.sqrt(np.mean(dh**2))),
            "max": float(np.abs(dh).max()),
        },
    }
    if pb.fix_withheld.any():
        e_s = withheld_score(pb, sol)
        e_b = trajectory_withheld_score(pb, base)
        out["withheld_fix_error_m"] = {
            "smoother": e_s.to_dict(),
            "baseline": e_b.to_dict(),
            "n": e_s.n,
            "note": "horizontal distance to each withheld fix from the estimate's antenna "
            "(the smoother's predicted antenna; the baseline's IMU position: it has no lever "
            "arm), each run aligned in time on the fixes it saw (gnss_ins.eval.withheld)",
        }
    if truth is not None:
        t0 = pb.first_message_ns
        out["truth"] = {
            "smoother": trajectory_errors(traj, truth, outages, t0),
            "baseline": trajectory_errors(base, truth, outages, t0),
        }
    return out
