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
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins import __version__
from gnss_ins.config import Config, config_to_toml
from gnss_ins.errors import GnssInsError, InputError, OutputError
from gnss_ins.eval.metrics import (
    check_overlap,
    same_drive_warnings,
    trajectory_at,
    trajectory_errors,
)
from gnss_ins.eval.run import load_truth
from gnss_ins.fixes import Outage
from gnss_ins.geomag import earth_field
from gnss_ins.graph.build import MagModel, Problem, build_problem
from gnss_ins.graph.factors import (
    ACCEL_SCALE,
    ARM,
    CALIB,
    CALIB_LAYOUT,
    CALIB_UNKNOWN,
    HARD,
    MOUNT_PITCH,
    MOUNT_YAW,
    SLIP,
    SOFT,
    XC,
    calib_summary,
    sigma_key,
    soft_iron_correction,
)
from gnss_ins.heap import frozen_heap
from gnss_ins.io.export import write_default_exports
from gnss_ins.io.jsonfile import write_json, write_summary
from gnss_ins.io.load import load_recording
from gnss_ins.io.output import RunFolder
from gnss_ins.io.trajectory import (
    fix_table,
    read_trajectory_csv,
    write_fixes_csv,
    write_trajectory_csv,
)
from gnss_ins.outage import empty_window_warnings, outage
from gnss_ins.plausible import PLAUSIBLE, X_C_SIGMA_MAX_M, outside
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
from gnss_ins.smoother.config import (
    TRAJECTORY_RATE_HZ,
    SmoothConfig,
    SmootherConfig,
    load_smooth_config,
)
from gnss_ins.smoother.noise_auto import auto_noise, noise_summary, noise_text, noise_warnings
from gnss_ins.smoother.predict import trajectory_withheld_score, withheld_score
from gnss_ins.smoother.prior_check import prior_warnings
from gnss_ins.smoother.solve import Solution, solve
from gnss_ins.smoother.trajectory import (
    check_rate,
    grid_trajectory,
    state_sigmas,
    trajectory_of,
)

if TYPE_CHECKING:
    from gnss_ins.baseline.config import BaselineConfig
    from gnss_ins.calib.magcal import MagCalibration

FloatArray = NDArray[np.float64]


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


def solution_trajectory(pb: Problem, sol: Solution) -> Trajectory:
    """The optimised states as a trajectory of the IMU (heading of the IMU's x axis)."""
    return trajectory_of(pb, pb.stamps_ns, sol.R, sol.p, sol.v)


def smooth_recording(
    rec: Recording,
    cfg: SmootherConfig,
    *,
    outages_s: list[tuple[float, float]] | None = None,
    mag_model: MagModel | None = None,
    declination_deg: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[Problem, Solution, Trajectory, dict[str, float]]:
    """Smooth one read recording; returns the problem, solution, trajectory and timings."""
    say = progress or (lambda _l: None)
    t = time.perf_counter()
    if declination_deg is None:
        g = rec.gnss
        if g is None or len(g) == 0:
            declination_deg = 0.0
        else:
            when = datetime.fromtimestamp(int(g.stamp_ns[0]) / 1e9, tz=UTC)
            alt = float(np.nan_to_num(g.alt_m[0]))
            declination_deg = earth_field(
                float(g.lat_deg[0]), float(g.lon_deg[0]), alt, when
            ).declination_deg

    def build(c: SmootherConfig, mm: MagModel | None) -> Problem:
        return build_problem(
            rec, c, outages_s=outages_s, mag_model=mm, declination_deg=declination_deg
        )

    auto, extra = None, {}
    if cfg.noise.mode == "auto":  # the problem built (preintegrated) once, in the rounds
        cfg, pb, auto = auto_noise(build, cfg, mag_model, say)
        extra = {"noise_auto_s": time.perf_counter() - t}
        t_pre = 0.0
    else:
        pb = build(cfg, mag_model)
        t_pre = time.perf_counter() - t
    say(f"preintegrated {len(pb.pims)} intervals between {len(pb.t_s)} states")
    start = (None, None) if auto is None else (auto.last_point, auto.last_fixes)
    sol = solve(pb, cfg, progress=say, start=start[0], start_fixes=start[1])
    sol.noise = auto
    timings = {"preintegration_s": t_pre, **sol.timings_s, **extra}
    traj = solution_trajectory(pb, sol)
    return pb, sol, traj, timings


def _summary(
    pb: Problem,
    sol: Solution,
    cfg: SmootherConfig,
    inputs: Sequence[str],
    outages: list[tuple[float, float]],
    timings: dict[str, float],
    read_cfg: Config,
) -> dict[str, Any]:
    c = sol.calib
    sc = sol.sigma_calib if sol.sigma_calib is not None else np.full(len(CALIB), np.nan)
    down = np.flatnonzero(sol.fix_used & (sol.gnss_weight < 0.5))
    stamps = pb.stamps_ns
    werr = withheld_score(pb, sol)
    obs = observability(pb, sol, cfg)
    held = () if cfg.nhc.estimate_pitch_centre else ("pitch_centre_m",)
    return {
        "estimator": "smoother",
        "version": __version__,
        "origin": {
            "lat_deg": pb.frame.lat_deg,
            "lon_deg": pb.frame.lon_deg,
            "alt_m": pb.frame.alt_m,
        },
        "first_message_ns": pb.first_message_ns,
        # x_c; the rear axle's lateral velocity outward of a turn per lateral acceleration;
        # the point the body pitches about, ahead of the rear axle (held: no σ)
        **calib_summary(c, sc, ("x_c_m", "rear_slip_s", "pitch_centre_m"), held),
        "gnss_antenna_lever_arm_m": c[ARM].tolist(),
        "gnss_antenna_lever_arm_sigma_m": sc[ARM].tolist(),
        **calib_summary(c, sc, ("mount_yaw_rad",)),
        "imu_mounting_rpy_deg": [
            0.0,
            float(np.degrees(c[MOUNT_PITCH])),
            float(np.degrees(c[MOUNT_YAW])),
        ],
        "imu_mounting_convention": MOUNTING_CONVENTION,
        "imu_mounting_sigma_deg": [
            float("nan"),
            float(np.degrees(sc[MOUNT_PITCH])),
            float(np.degrees(sc[MOUNT_YAW])),
        ],
        **calib_summary(c, sc, ("latency_s",)),
        "mag_calibration": {
            "source": pb.mag_model.source,
            "heading_sigma_deg": pb.mag_model.sigma_deg
            if pb.mag_model.sigma_deg is not None
            else cfg.mag.sigma_deg,
            "soft_iron_estimated": (
                pb.mag_model.soft_iron @ np.linalg.inv(soft_iron_correction(c))
            ).tolist(),
            "soft_iron_correction": [float(v) for v in c[SOFT]],
            "hard_iron_t": (pb.mag_model.hard_iron_t + np.append(c[HARD], 0.0)).tolist(),
            "soft_iron": pb.mag_model.soft_iron.tolist(),
            "hard_iron_correction_t": [float(v) for v in c[HARD]],
            # σ of the hard iron used (calibration + correction): the correction's marginal
            # (the calibration is its prior's mean); z is not estimated
            "hard_iron_sigma_t": [*(float(v) for v in sc[HARD]), None],
        },
        # f = (1 + s) ⊙ f_measured − b_a per IMU axis (x, y, z)
        "accel_scale": [float(v) for v in c[ACCEL_SCALE]],
        "accel_scale_sigma": [float(v) for v in sc[ACCEL_SCALE]],
        "imu_bias": {
            "accel_mps2_mean": sol.bias[:, 0:3].mean(axis=0).tolist(),
            "gyro_radps_mean": sol.bias[:, 3:6].mean(axis=0).tolist(),
        },
        "declination_deg": float(np.degrees(pb.declination_rad)),
        "converged": sol.converged,
        "stop_reason": sol.stop_reason,
        "iterations": sol.iterations,
        "initial_cost": sol.initial_cost,
        "final_cost": sol.final_cost,
        "states": len(pb.t_s),
        "fixes_used": int(sol.fix_used.sum()),
        "gps_fixes_unusable": pb.fixes_unusable,
        "gps_fixes_outside_imu": pb.fixes_outside_imu,
        "gps_fixes_rejected": [int(stamps[i]) for i in np.flatnonzero(sol.fix_rejected)],
        # left out by a gross-error test, then consistent again and used
        "gps_fixes_readmitted": sol.fixes_readmitted,
        "gps_fixes_downweighted": [
            {"stamp_ns": int(stamps[i]), "weight": float(sol.gnss_weight[i])} for i in down
        ],
        "gps_outages": [{"start_s": s, "duration_s": d} for s, d in outages],
        "withheld_fix_error_m": werr.to_dict(),
        "imu_gaps": [{"at_s": a, "length_s": b} for a, b in pb.imu_gaps],
        "notes": pb.notes,
        "calibration_observability": {k: (None if v is None else float(v)) for k, v in obs.items()},
        "calibration_observability_note": "posterior σ / prior σ of each estimated "
        "calibration unknown (from the marginal); above 0.5 the drive adds little to the prior",
        "calibration_correlations": calibration_correlations(sol),
        # unknowns whose σ the data and priors do not determine (σ null), named
        "undetermined": sol.undetermined,
        "warnings": list(pb.warnings)
        + solver_warnings(sol)
        + calibration_warnings(c, sc)
        + observability_warnings(pb, sol, obs)
        + _outage_warnings(pb, outages)
        + _rejected_warnings(pb, sol)
        + noise_warnings(sol.noise)
        + prior_warnings(pb, sol, cfg, _estimated(pb, cfg)),
        "noise": noise_summary(cfg, sol.noise),
        "timings_s": timings,
        "iteration_history": sol.history,
        "inputs": {
            "drive": list(inputs),
            "calibration": {"kind": pb.mag_model.source},
            "gps_outages": [f"{s:g}:{d:g}" for s, d in outages],
        },
        "config": dataclasses.asdict(cfg),
        "read_config": dataclasses.asdict(read_cfg),
    }


MAX_REJECTED_FRACTION = 0.05  # more fixes left out as gross errors: a warning


def _rejected_warnings(pb: Problem, sol: Solution) -> list[str]:
    rejected = sol.fix_rejected if sol.fix_rejected.size else np.zeros_like(pb.fix_used)
    n, k = int(pb.fix_used.sum()), int(rejected.sum())  # the problem's fixes, those dropped
    if n and k / n > MAX_REJECTED_FRACTION:
        return [
            f"{k} of {n} fixes ({k / n:.0%}) were left out as gross errors (beyond "
            "gnss.reject_sigma and gnss.reject_min_m): check the GPS and the IMU noise settings"
        ]
    return []


def _outage_warnings(pb: Problem, outages: list[tuple[float, float]]) -> list[str]:
    t = pb.t_s[pb.fix_withheld] + (pb.t0_ns - pb.first_message_ns) / 1e9
    windows = [Outage(a, b) for a, b in outages]
    return empty_window_warnings(windows, [int(o.covers(t).sum()) for o in windows])


MOUNTING_CONVENTION = (
    "imu_mounting_rpy_deg = [roll, pitch, yaw] of the IMU in the car (gnss_ins/conventions.py): "
    "yaw > 0 turns the IMU's x axis clockwise (to the right, seen from above) of the car's "
    "forward axis, yaw < 0 counter-clockwise; pitch > 0 points IMU x nose-up of it; roll "
    "does not change a car's motion and is not estimated (0, σ NaN)"
)


def solver_warnings(sol: Solution) -> list[str]:
    """A warning when the solve stopped without converging (its stop reason says why), and
    one naming the unknowns whose σ is undetermined."""
    out = []
    if not sol.converged:
        out.append(
            f"the solve did not converge ({sol.stop_reason}) after {sol.iterations} "
            "iterations: the estimates may be off; check the drive's notes, or raise "
            "solver.max_iterations"
        )
    if sol.undetermined:
        out.append(
            "σ not determined (nothing in the drive or the priors pins these down; their "
            "estimates are the priors' or arbitrary): " + "; ".join(sol.undetermined)
        )
    return out


INWARD_SLIP_SIGMAS = 2.0  # a slip coefficient below −this × its σ: a warning


def calibration_warnings(c: NDArray[np.float64], sigma: NDArray[np.float64]) -> list[str]:
    """Plain-language warnings for estimates outside :data:`PLAUSIBLE` or poorly observed.

    A drive without turns of varying rate (circles at a constant speed, a straight road)
    leaves x_c, the lever arm and the latency nearly interchangeable: the solve still
    converges, but these numbers then mean little.
    """
    out = []
    for name in ("x_c_m", "latency_s"):  # PLAUSIBLE by summary key, in the shown unit
        u = CALIB_UNKNOWN[name]
        value = float(c[CALIB.index(name)] * u.scale)
        if outside(u.summary, value):
            out.append(
                f"{u.label} {value:.2f} {u.shown} is outside the plausible "
                f"{PLAUSIBLE[u.summary]} {u.shown}"
            )
    arm = float(np.linalg.norm(c[ARM]))
    if outside("antenna_distance_m", arm):
        limit = PLAUSIBLE["antenna_distance_m"][1]
        out.append(
            f"the antenna is {arm:.1f} m from the IMU (more than {limit:g} m is implausible)"
        )
    for k in (MOUNT_YAW, MOUNT_PITCH):
        u = CALIB_LAYOUT[k]
        if outside("mount_deg", float(c[k] * u.scale)):
            limit = PLAUSIBLE["mount_deg"][1]
            out.append(f"{u.label} {c[k] * u.scale:.1f}{u.shown} is beyond ±{limit:g}{u.shown}")
    if np.isfinite(sigma[XC]) and sigma[XC] > X_C_SIGMA_MAX_M:
        out.append(f"x_c is poorly observed (σ {sigma[XC]:.2f} m): the drive needs turns")
    if np.isfinite(sigma[SLIP]) and c[SLIP] < -INWARD_SLIP_SIGMAS * sigma[SLIP]:
        u = CALIB_LAYOUT[SLIP]
        out.append(
            f"the {u.label} is estimated inward of the turns ({c[SLIP] * u.scale:.1f} ± "
            f"{sigma[SLIP] * u.scale:.1f} {u.shown}), which tyres do not do: something else "
            "makes the IMU's lateral velocity in turns grow with speed (vibration in the gyro, "
            "a body that rolls), and x_c moves with it; compare x_c with "
            "nhc.rear_slip_prior_sigma_s small"
        )
    if out:
        out.append(
            "x_c, lever arm and latency are separated by turns and speed changes: "
            "treat them with care on this drive"
        )
    return out


# How each calibration unknown is shown: (label, unit, factor from SI to the unit).
OBSERVABILITY_LIMIT = 0.5  # posterior σ above this fraction of the prior σ: a warning
# What to do when an unknown is not determined by the drive.
OBSERVABILITY_HINTS = {
    "arm_z_m": "on level roads only the antenna's height plus the IMU's is seen; measure the "
    "antenna's height above the IMU and set gnss.arm_prior_m[2] with a small "
    "gnss.arm_prior_sigma_m",
    "latency_s": "latency shows in speed changes; set gnss.latency_prior_s if you know it",
    "x_c_m": "x_c shows in turns of changing rate",
    "rear_slip_s": "the rear-axle slip shows against x_c only in turns taken at different "
    "speeds (x_c·ω against k·speed·ω); at one speed they are one unknown",
    "pitch_centre_m": "the pitch centre shows where the body pitches (braking, bumps)",
}
NAMED_CORRELATIONS = (
    ("arm_x_m", "latency_s"),
    ("soft_iron_dxx", "soft_iron_dyy"),
    ("x_c_m", "mount_yaw_rad"),
    ("x_c_m", "rear_slip_s"),
)


def _estimated(pb: Problem, cfg: SmootherConfig) -> list[int]:
    """Indices of the calibration unknowns this run estimates: those whose config switches
    (:attr:`CalibUnknown.switches`) are all on, the magnetometer's only with its samples."""
    mag_samples = bool(np.isfinite(pb.mag_t).all(axis=1).any())
    out = []
    for k, u in enumerate(CALIB_LAYOUT):
        if not all(_switch(cfg, key) for key in u.switches):
            continue
        if "mag.enabled" in u.switches and not mag_samples:
            continue
        out.append(k)
    return out


def _switch(cfg: SmootherConfig, dotted: str) -> bool:
    """The boolean at a dotted key (``"nhc.enabled"``) of a smoother config."""
    section, leaf = dotted.split(".")
    value = getattr(getattr(cfg, section), leaf)
    if not isinstance(value, bool):
        raise TypeError(f"{dotted} is not a switch of the smoother's config")
    return value


def observability(pb: Problem, sol: Solution, cfg: SmootherConfig) -> dict[str, float | None]:
    """Posterior σ / prior σ of every estimated calibration unknown (None: no marginals)."""
    out: dict[str, float | None] = {}
    for k in _estimated(pb, cfg):
        ratio = None
        if sol.sigma_calib is not None:
            ratio = float(sol.sigma_calib[k] / pb.calib_prior_sigma[k])
        out[CALIB[k]] = ratio
    return out


# Unknowns whose prior is the sensor's own specification (a VN-100's scale errors): that
# the drive adds little to it is expected, not something to act on; the ratio stays in
# summary.json's calibration_observability and the report's table, without a warning.
PRIOR_IS_THE_SPECIFICATION = frozenset({"accel_scale_x", "accel_scale_y", "accel_scale_z"})


def observability_warnings(pb: Problem, sol: Solution, obs: dict[str, float | None]) -> list[str]:
    """A warning for every unknown whose posterior σ exceeds half its prior σ (but those of
    :data:`PRIOR_IS_THE_SPECIFICATION`)."""
    out = []
    for name, ratio in obs.items():
        if ratio is None or ratio <= OBSERVABILITY_LIMIT or sol.sigma_calib is None:
            continue
        if name in PRIOR_IS_THE_SPECIFICATION:
            continue
        k, entry = CALIB.index(name), CALIB_UNKNOWN[name]
        f, unit = entry.scale, entry.shown
        u = f" {unit}" if unit and unit != "°" else unit
        text = (
            f"{entry.label} {sol.calib[k] * f:.3g}{u} is barely determined by this drive: its σ "
            f"{sol.sigma_calib[k] * f:.2g}{u} is {ratio:.0%} of the prior's "
            f"{pb.calib_prior_sigma[k] * f:.2g}{u}, so it mostly repeats the prior "
            f"({pb.calib_prior[k] * f:.3g}{u})"
        )
        if name in OBSERVABILITY_HINTS:
            text += f"; {OBSERVABILITY_HINTS[name]}"
        out.append(text)
    return out


def calibration_correlations(sol: Solution) -> list[dict[str, Any]]:
    """Correlations of the calibration's marginal: the named pairs, any other above 0.8 in
    magnitude, and the antenna arm's z with the IMU's height (``p_z``)."""
    cov = sol.calib_covariance
    if cov is None:
        return []
    sd = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    corr = cov / np.outer(sd, sd)
    pairs = [(CALIB.index(a), CALIB.index(b)) for a, b in NAMED_CORRELATIONS]
    n = len(CALIB)
    pairs += [
        (i, j)
        for i in range(n)
        for j in range(i + 1, n)
        if abs(corr[i, j]) > 0.8 and (i, j) not in pairs
    ]
    out: list[dict[str, Any]] = [
        {"a": CALIB[i], "b": CALIB[j], "r": float(corr[i, j])} for i, j in pairs
    ]
    if sol.arm_z_p_z_correlation is not None:
        out.insert(0, {"a": "arm_z_m", "b": "p_z_m", "r": sol.arm_z_p_z_correlation})
    return out


def mag_model_from(mc: MagCalibration, cfg: SmootherConfig, source: str) -> MagModel:
    """The heading factor's model from a calibration, σ from its fit residual."""
    sigma = mag_sigma_deg(cfg, mc.residual_rms_t / mc.radius_t)
    return MagModel(mc.soft_iron, mc.hard_iron_t, source, sigma)


def mag_sigma_deg(cfg: SmootherConfig, residual_relative: float) -> float | None:
    """Heading σ from a calibration's relative fit residual (radians of heading per unit)."""
    if not cfg.mag.sigma_from_calibration:
        return None
    return max(
        cfg.mag.sigma_deg_floor,
        cfg.mag.sigma_calibration_factor * float(np.degrees(residual_relative)),
    )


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
        mag_model, calib_data = _magnetometer(full, rcfg, calib, calib_from, msg_dirs, topics, say)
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
            summary = _summary(pb, sol, cfg, names, list(outages), timings, rcfg)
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
                calib,
                calib_from,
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
) -> tuple[MagModel | None, dict[str, Any] | None]:
    """The magnetometer model from calib.json or from circles read here (then also the
    calibration to write beside the run); None: the graph fits it."""
    cfg = full.smoother
    if calib is not None:
        from gnss_ins.calib.magcal import load_calibration

        mc = load_calibration(calib)
        return mag_model_from(mc, cfg, f"{calib} ({mc.method})"), None
    if not calib_from:
        return None, None
    from gnss_ins.calib.run import calibrate_circles

    circles = load_recording(list(calib_from), rcfg, msg_dirs, topics, require=("imu",))
    mc = calibrate_circles(circles, full.calib, rcfg.stationary, [str(c) for c in calib_from])
    model = mag_model_from(
        mc, cfg, f"calibrated from {', '.join(map(str, calib_from))} ({mc.method})"
    )
    say(
        f"magnetometer calibrated from the circles: {mc.method}, "
        f"residual {mc.residual_rms_t * 1e6:.2f} µT"
    )
    return model, mc.to_dict()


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
    calib: Path | None,
    calib_from: Sequence[Path],
    outages: list[tuple[float, float]],
    msg_dirs: Sequence[Path],
    topics: dict[str, str] | None,
    figures: FigureSettings | None,
    rate_hz: float,
    say: Callable[[str], None],
) -> tuple[Trajectory, dict[str, Any], float] | str:
    """The baseline on the same recording into ``stage/baseline``: its trajectory, summary
    and time, or why it could not run (a failure to write is raised)."""
    from gnss_ins.baseline.run import run_baseline

    say("running the complementary baseline on the same data")
    t = time.perf_counter()
    try:
        brun = run_baseline(
            rec,
            stage / "baseline",
            calib=calib,  # or the same circles (a path in the staging folder
            calib_from=calib_from,  # would be recorded in its summary)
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
    from gnss_ins.smoother.report import write_smoother_report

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
