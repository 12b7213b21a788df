"""One drive smoothed: build, solve, and the numbers and warnings of its summary.

:func:`smooth_recording` is the library call every caller shares (the command, studies,
``tune``, the consistency check): a recording and a config in, the problem, its solution
and the trajectory out. :func:`smooth_summary` is ``summary.json``'s content; the warnings
(solver, calibration, observability) and the named correlations are here too, so a study
row and a run folder say the same. Writing the run folder is :mod:`gnss_ins.runs.smooth`'s.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins import __version__
from gnss_ins.config.common import Config
from gnss_ins.config.smoother import (
    SmootherConfig,
)
from gnss_ins.factors.problem import MagModel, Problem, build_problem
from gnss_ins.factors.residuals import (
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
    soft_iron_correction,
)
from gnss_ins.fixes import Outage
from gnss_ins.geomag import earth_field
from gnss_ins.outage import empty_window_warnings
from gnss_ins.plausible import PLAUSIBLE, X_C_SIGMA_MAX_M, outside
from gnss_ins.recording import (
    Recording,
)
from gnss_ins.series import Trajectory
from gnss_ins.smoother.noise_auto import auto_noise, noise_summary, noise_warnings
from gnss_ins.smoother.predict import withheld_score
from gnss_ins.smoother.prior_check import prior_warnings
from gnss_ins.smoother.solve import Solution, solve
from gnss_ins.smoother.trajectory import (
    trajectory_of,
)

if TYPE_CHECKING:
    from gnss_ins.calib.magcal import MagCalibration

FloatArray = NDArray[np.float64]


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


def smooth_summary(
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
