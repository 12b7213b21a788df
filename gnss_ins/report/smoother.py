"""The smoother's figures and ``report.html``, written for a researcher reading the run.

Sections: the headline numbers, then the warnings; the drive and its inputs; the
calibration with ±1σ, the correlations that matter and the baseline's values beside; the
trajectories with a zoom on where smoother and baseline differ most and the rejected fixes
marked; the GNSS residuals; the IMU biases with σ bands; speed; heading error against the
GPS course while moving (both estimators, the same reference); each GPS outage with both
estimators' errors; the uncertainty; the truth when given; the solver. Drawing lives in
:mod:`gnss_ins.report`; times are seconds since the drive's first message, one unit per
axis. The baseline is drawn under the smoother (:data:`gnss_ins.report.comparison.STYLES`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins import __version__
from gnss_ins.baseline.gps import course_deg
from gnss_ins.baseline.velocity import gps_speed
from gnss_ins.baseline.yaw import unwrap_deg, wrap180
from gnss_ins.config.baseline import GpsConfig
from gnss_ins.config.smoother import ImuNoise
from gnss_ins.eval.metrics import trajectory_at
from gnss_ins.factors.problem import Problem
from gnss_ins.factors.residuals import (
    ACCEL_SCALE,
    ARM,
    CALIB,
    CALIB_LAYOUT,
    CALIB_UNKNOWN,
    HARD,
    LATENCY,
    MOUNT_YAW,
    SOFT,
    sigma_key,
)
from gnss_ins.progress import silent
from gnss_ins.recording import CIRCLES
from gnss_ins.report.comparison import (
    FixSets,
    bias_figure,
    outage_figure,
    residuals_figure,
    series_figure,
    speed_figure,
    trajectory_zoom_figure,
    uncertainty_figure,
)
from gnss_ins.report.figures import heading_error_figure, save_figure
from gnss_ins.report.html import Image, Section, Table, write_report
from gnss_ins.report.inertial import free_inertial_section, outage_rows
from gnss_ins.report.reading import reading_section
from gnss_ins.report.settings import FigureSettings
from gnss_ins.series import Trajectory
from gnss_ins.smoother.groups import CORRELATION_TIME
from gnss_ins.smoother.predict import trajectory_withheld_score, withheld_score
from gnss_ins.smoother.solve import Solution, antenna_enu

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

ZOOM_HALF_WINDOW_S = 20.0  # the zoom shows ±20 s around the largest difference
DOWNWEIGHTED = 0.5  # a robust weight below this: the fix was down-weighted
UT = 1e6

# The calibration table's rows, in the order a reader meets them (CALIB_LAYOUT's names)
CALIB_TABLE = (
    "x_c_m",
    "rear_slip_s",
    "pitch_centre_m",
    "latency_s",
    *CALIB[ARM],
    "mount_yaw_rad",
    "mount_pitch_rad",
    *CALIB[HARD],
    *CALIB[SOFT],
    *CALIB[ACCEL_SCALE],
)
# the calibration's names (CALIB) as a reader says them, and the IMU's height beside them
SHORT = {u.name: u.short for u in CALIB_LAYOUT} | {"p_z_m": "IMU height"}
CORRELATION_SHOWN = 0.5  # |ρ| at or above this is listed


def num(v: Any, decimals: int = 3, unit: str = "") -> str:
    """A number rounded for reading, with its unit; "n/a" for None or NaN."""
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v}{' ' + unit if unit else ''}"
    text = f"{float(v):.{decimals}f}"
    if unit in ("°", "%"):
        return text + unit
    return text + (f" {unit}" if unit else "")


def correlations(summary: dict[str, Any], cov: FloatArray | None) -> list[tuple[str, str, float]]:
    """The calibration correlations that matter, strongest first, with readers' names.

    From ``summary["calibration_correlations"]`` when the solver chose them (a list of
    {"a", "b", "r"} by CALIB name), else every pair of the marginal covariance with
    |ρ| ≥ CORRELATION_SHOWN.
    """
    given = summary.get("calibration_correlations")
    out: list[tuple[str, str, float]] = []
    if isinstance(given, list):
        for c in given:
            r = c.get("r", c.get("rho")) if isinstance(c, dict) else None
            if isinstance(r, int | float) and np.isfinite(r):
                out.append((SHORT.get(c["a"], c["a"]), SHORT.get(c["b"], c["b"]), float(r)))
        return sorted(out, key=lambda c: -abs(c[2]))
    if cov is None:
        return []
    s = np.sqrt(np.clip(np.diag(cov), 0, None))
    for i in range(len(CALIB)):
        for j in range(i + 1, len(CALIB)):
            if s[i] > 0 and s[j] > 0:
                r = float(cov[i, j] / (s[i] * s[j]))
                if abs(r) >= CORRELATION_SHOWN:
                    out.append((SHORT[CALIB[i]], SHORT[CALIB[j]], r))
    return sorted(out, key=lambda c: -abs(c[2]))


@dataclass(frozen=True)
class _Fixes:
    """Every fix at a state: index, time (s since the first message), what happened to it."""

    idx: NDArray[np.intp]
    t_s: FloatArray
    kind: list[str]
    residual_enu_m: FloatArray  # fix − smoothed antenna


def _fixes(pb: Problem, sol: Solution, t: FloatArray) -> _Fixes:
    idx = np.flatnonzero(np.isfinite(pb.z_enu[:, 0]))
    res = pb.z_enu[idx] - antenna_enu(pb, sol, idx)
    kind = []
    for i in idx:
        if pb.fix_withheld[i]:
            kind.append("withheld")
        elif sol.fix_rejected[i]:
            kind.append("rejected")
        elif sol.gnss_weight[i] < DOWNWEIGHTED:
            kind.append("down-weighted")
        else:
            kind.append("used")
    return _Fixes(idx, t[idx], kind, res)


def _en(pb: Problem, traj: Trajectory) -> FloatArray:
    out: FloatArray = pb.frame.to_enu(traj.lat_deg, traj.lon_deg, traj.alt_m)
    return out


def write_smoother_report(
    out_dir: Path,
    pb: Problem,
    sol: Solution,
    traj: Trajectory,
    base: Trajectory | None,
    truth: Trajectory | None,
    summary: dict[str, Any],
    outages: list[tuple[float, float]],
    figures: FigureSettings | None = None,
    base_summary: dict[str, Any] | None = None,
    *,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Write ``figures/*`` and ``report.html`` into the run folder; returns the page.
    ``progress`` gets a line per figure."""
    say = progress or silent
    folder = out_dir / "figures"
    folder.mkdir(exist_ok=True)
    s = summary
    t = pb.t_s + (pb.t0_ns - pb.first_message_ns) / 1e9

    def save(name: str, fig: Any) -> Image:
        say(f"figure {name}")
        return save_figure(fig, folder / name, figures)

    page = _Page(pb, sol, traj, base, truth, t, _fixes(pb, sol, t), outages, save, base_summary)
    sections: list[Section] = [_results_section(s), _drive_section(pb, sol, s, page.fx)]
    sections.append(_calibration_section(sol, s, base_summary))
    sections.append(_trajectory_section(page, s))
    sections.append(_residuals_section(page))
    sections.append(_bias_section(page))
    sections.append(_speed_section(page))
    sections.append(_heading_section(page))
    # -- outages, and how long the IMU alone was predicted to last
    if outages:
        sections.append(_outage_section(pb, sol, traj, base, t, outages, save))
    sections.append(_free_inertial_section(pb, sol, base, s, t, outages))
    if truth is not None:
        sections.append(_truth_section(page, truth))
    if s.get("noise", {}).get("mode") == "auto":
        sections.append(_noise_section(s["noise"]))
    sections.append(_solver_section(s))
    sections.append(reading_section(s.get("reading", {})))
    if s.get("calibration_reading"):
        sections.append(reading_section(s["calibration_reading"], CIRCLES))
    drive = ", ".join(Path(p).name for p in s["inputs"]["drive"])
    return write_report(
        out_dir / "report.html",
        f"gnss-ins smoother: {drive}",
        sections,
        f"Written by gnss-ins {__version__}; the configuration is in config.toml, every number "
        "in summary.json (and comparison.json).",
    )


@dataclass(frozen=True)
class _Page:
    """What the page's sections draw from: the solve, both estimators, the fixes, the clock."""

    pb: Problem
    sol: Solution
    traj: Trajectory
    base: Trajectory | None
    truth: Trajectory | None
    t: FloatArray  # the states' times, seconds since the drive's first message
    fx: _Fixes
    outages: list[tuple[float, float]]
    save: Callable[[str, Any], Image]
    base_summary: dict[str, Any] | None

    @property
    def base_t(self) -> FloatArray | None:
        """The baseline's times on the same clock."""
        if self.base is None:
            return None
        out: FloatArray = (self.base.stamp_ns - self.pb.first_message_ns) / 1e9
        return out

    @cached_property
    def used(self) -> BoolArray:
        """Over the fixes of :class:`_Fixes`: the ones the solve used (made once)."""
        return np.array([k == "used" for k in self.fx.kind], dtype=bool)

    def fixes_en(self, kind: str) -> FloatArray:
        """East and north of the fixes of one kind (used, withheld, rejected, ...)."""
        i = self.fx.idx[np.array([x == kind for x in self.fx.kind], dtype=bool)]
        out: FloatArray = self.pb.z_enu[i][:, :2]
        return out


def _trajectory_section(page: _Page, s: dict[str, Any]) -> Section:
    """Every track and the fixes, with a zoom on where smoother and baseline differ most."""
    pb, sol, traj, base, t = page.pb, page.sol, page.traj, page.base, page.t
    kinds = ("used", "withheld", "rejected", "down-weighted")
    fixsets = FixSets(*(page.fixes_en(k) for k in kinds))
    tracks: list[tuple[str, FloatArray]] = [("smoother", sol.p[:, :2])]
    zoom_c, zoom_half, zoom_title = None, 0.0, ""
    if base is not None:
        tracks.append(("baseline", _en(pb, base)[:, :2]))
        inside = (traj.stamp_ns >= base.stamp_ns[0]) & (traj.stamp_ns <= base.stamp_ns[-1])
        if inside.any():
            bp, _ = trajectory_at(base, traj.stamp_ns[inside], pb.frame)
            d = np.hypot(*(sol.p[inside, :2] - bp[:, :2]).T)
            k = int(np.flatnonzero(inside)[int(np.argmax(d))])
            near = np.abs(t - t[k]) <= ZOOM_HALF_WINDOW_S
            pts = np.vstack(
                [sol.p[near, :2], trajectory_at(base, traj.stamp_ns[near], pb.frame)[0][:, :2]]
            )
            zoom_c = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
            zoom_half = max(0.55 * float(np.max(pts.max(axis=0) - pts.min(axis=0))), 10.0)
            zoom_title = (
                f"Zoom: the largest difference, {float(d.max()):.1f} m at {t[k]:.0f} s "
                f"(±{ZOOM_HALF_WINDOW_S:g} s shown)"
            )
    if page.truth is not None:
        tracks.append(("truth", _en(pb, page.truth)[:, :2]))
    traj_fig = page.save(
        "trajectory", trajectory_zoom_figure(tracks, fixsets, zoom_c, zoom_half, zoom_title)
    )
    rows = comparison_rows(s["comparison"]) if "comparison" in s else []
    return Section(
        "Trajectory",
        paragraphs=[
            "Positions of the IMU in the local ENU frame (origin: the first fix). The "
            "smoother ties every state to the fixes through the antenna lever arm and "
            "the latency; rejected fixes (gross errors, circled) had no influence, "
            "down-weighted ones (diamonds) little."
        ],
        tables=[Table("Smoother and baseline", rows, ("", "smoother", "baseline"))] if rows else [],
        figures=[(traj_fig, "Left: the whole drive; right: the zoom (box on the left).")],
    )


def _residuals_section(page: _Page) -> Section:
    """Each fix minus the smoothed antenna, and the used fixes' residual statistics."""
    fx = page.fx
    res_fig = page.save(
        "gnss_residuals", residuals_figure(fx.t_s, fx.residual_enu_m, fx.kind, page.outages)
    )
    used = page.used
    h = np.hypot(fx.residual_enu_m[used, 0], fx.residual_enu_m[used, 1])
    return Section(
        "GNSS residuals",
        paragraphs=[
            "Each fix minus the smoothed antenna at its instant. White-looking residuals "
            "of a metre or two are the receiver's noise; slow wander is its correlated "
            "error (the smoother models it as a Gauss-Markov state); at a withheld fix "
            "this is the prediction error of the outage."
        ],
        tables=[
            Table(
                "Residuals of the used fixes",
                [
                    (
                        "horizontal RMS",
                        num(float(np.sqrt(np.mean(h**2))) if h.size else None, 2, "m"),
                    ),
                    (
                        "horizontal 95th percentile",
                        num(float(np.percentile(h, 95)) if h.size else None, 2, "m"),
                    ),
                    (
                        "vertical RMS",
                        num(
                            float(np.sqrt(np.nanmean(fx.residual_enu_m[used, 2] ** 2)))
                            if used.any()
                            else None,
                            2,
                            "m",
                        ),
                    ),
                    *(
                        (f"{k} fixes", str(fx.kind.count(k)))
                        for k in ("used", "down-weighted", "rejected", "withheld")
                    ),
                ],
            )
        ],
        figures=[(res_fig, "East and north (top) and up (bottom) residuals; outages shaded.")],
    )


def _bias_section(page: _Page) -> Section:
    """The IMU biases of every state with their ±1σ bands."""
    sol = page.sol
    sb = sol.sigma_bias
    bias_fig = page.save(
        "imu_biases",
        bias_figure(
            page.t,
            sol.bias[:, 0:3],
            sb[:, 0:3] if sb is not None else None,
            np.degrees(sol.bias[:, 3:6]),
            np.degrees(sb[:, 3:6]) if sb is not None else None,
        ),
    )
    return Section(
        "IMU biases",
        paragraphs=[
            "The accelerometer and gyro biases of every state (a random walk between "
            "states), in the IMU's axes, with ±1σ from the marginals. A band that does "
            "not shrink over the drive means that axis is not observed by it."
        ],
        figures=[(bias_fig, "Accelerometer (top) and gyro (bottom) biases with ±1σ.")],
    )


def _speed_section(page: _Page) -> Section:
    """Both estimators' horizontal speed against the fix-to-fix GNSS speed."""
    t, sol, base, base_t = page.t, page.sol, page.base, page.base_t
    used_idx = page.fx.idx[page.used]
    gs_t, gs_v = gps_speed(t[used_idx], page.pb.z_enu[used_idx][:, :2], GpsConfig().max_gap_s)
    speeds = [("smoother", t, np.hypot(sol.v[:, 0], sol.v[:, 1]))]
    if base is not None and base_t is not None:
        speeds.append(
            ("baseline", base_t, np.hypot(base.vel_enu_mps[:, 0], base.vel_enu_mps[:, 1]))
        )
    speed_fig = page.save("speed", speed_figure(t, speeds, gs_t, gs_v, page.outages))
    return Section(
        "Speed",
        paragraphs=["Horizontal speed of the IMU; the GNSS points are fix-to-fix speeds."],
        figures=[(speed_fig, "Speed; outages shaded.")],
    )


def _heading_section(page: _Page) -> Section:
    """Both estimators' car heading against the GPS course while moving; the uncertainty."""
    t, sol, base, base_t = page.t, page.sol, page.base, page.base_t
    used_idx = page.fx.idx[page.used]
    fix_t, fix_en = t[used_idx], page.pb.z_enu[used_idx]
    gcfg = GpsConfig()
    latency = float(sol.calib[LATENCY])
    c_t, c_deg = course_deg(fix_t - latency, fix_en, gcfg.course_min_speed_mps, gcfg.max_gap_s)
    mount = float(np.degrees(sol.calib[MOUNT_YAW]))
    errors = {}
    head_rows = []
    if c_t.size:
        h_s = np.interp(c_t, t, unwrap_deg(page.traj.heading_deg)) - mount
        errors["smoother"] = wrap180(h_s - c_deg)
        if base is not None and base_t is not None:
            b_mount = (page.base_summary or {}).get("imu_mounting_yaw_deg") or 0.0
            h_b = np.interp(c_t, base_t, unwrap_deg(base.heading_deg)) - float(b_mount)
            errors["baseline"] = wrap180(h_b - c_deg)
        for name, e in errors.items():
            head_rows.append(
                (
                    name,
                    num(float(np.sqrt(np.mean(e**2))), 2, "°"),
                    num(float(np.mean(e)), 2, "°"),
                    num(float(np.std(e)), 2, "°"),
                    str(e.size),
                )
            )
    head_figs = []
    if errors:
        head_figs.append(
            (
                page.save("heading_error", heading_error_figure(c_t, errors, 20.0)),
                "Estimate (car axis) − GPS course.",
            )
        )
    if sol.sigma_p is not None and sol.sigma_heading_rad is not None:
        unc = uncertainty_figure(
            t, sol.sigma_p[:, :2], np.degrees(sol.sigma_heading_rad), page.outages
        )
        head_figs.append((page.save("uncertainty", unc), "Per-state 1σ of position and heading."))
    return Section(
        "Heading",
        paragraphs=[
            "The car's heading (the IMU's minus the mounting yaw of each estimator) against "
            "the GPS course between successive used fixes while moving faster than "
            f"{gcfg.course_min_speed_mps:g} m/s, the fix times taken back by the smoother's "
            f"latency ({latency:.3f} s). Both estimators against the same reference; the "
            "course itself is noisy at low speed."
        ],
        tables=[
            Table(
                "Heading − GPS course while moving",
                head_rows,
                ("", "RMS", "mean", "std", "samples"),
            )
        ]
        if head_rows
        else [],
        figures=head_figs,
    )


def _truth_section(page: _Page, truth: Trajectory) -> Section:
    """Both estimators' horizontal error against the simulator's truth."""
    pb, traj, base = page.pb, page.traj, page.base
    truth_p = trajectory_at(truth, traj.stamp_ns, pb.frame)[0][:, :2]
    errs = [("smoother", np.hypot(*(page.sol.p[:, :2] - truth_p).T))]
    if base is not None:
        bp = trajectory_at(base, traj.stamp_ns, pb.frame)[0][:, :2]
        errs.append(("baseline", np.hypot(*(bp - truth_p).T)))
    p = page.save(
        "error_vs_truth",
        series_figure(page.t, errs, "horizontal error, m", "Error against the truth", page.outages),
    )
    return Section(
        "Against the truth (simulated drive)",
        figures=[(p, "Horizontal error of the IMU position; outages shaded.")],
    )


def _pm(value: Any, sigma: Any, decimals: int, unit: str = "") -> str:
    """``value ± σ unit`` for the page; the value alone where σ is missing."""
    text = num(value, decimals)
    if isinstance(sigma, int | float) and np.isfinite(sigma):
        text += f" ± {num(sigma, decimals)}"
    return text + ("" if not unit else unit if unit == "°" else f" {unit}")


def _headline(s: dict[str, Any], name: str, text: str = "") -> tuple[str, str]:
    """A calibration unknown's row of the results: its table row's text (or ``text``) and
    summary.json's value ± σ in its shown unit."""
    u = CALIB_UNKNOWN[name]
    value, sigma = (u.shown_from_summary(s.get(k)) for k in (u.summary, sigma_key(u.summary)))
    return text or u.table_row, _pm(value, sigma, u.decimals, u.shown)


def _results_section(s: dict[str, Any]) -> Section:
    """The headline numbers (the console's), then every warning of the run."""
    rpy, rpy_sd = s["imu_mounting_rpy_deg"], s.get("imu_mounting_sigma_deg") or [None] * 3
    arm = s["gnss_antenna_lever_arm_m"]
    arm_sd = s.get("gnss_antenna_lever_arm_sigma_m") or [None] * 3
    stop = s.get("stop_reason")
    rows: list[tuple[str, ...]] = [
        _headline(s, "x_c_m"),
        _headline(s, "rear_slip_s", "rear-axle slip (× lateral acceleration)"),
        _headline(s, "latency_s"),
        (
            "IMU mounting yaw, pitch",
            f"{_pm(rpy[2], rpy_sd[2], 2, '°')}, {_pm(rpy[1], rpy_sd[1], 2, '°')}",
        ),
        (
            "antenna lever arm (forward, left, up)",
            ", ".join(_pm(a, sd, 2) for a, sd in zip(arm, arm_sd, strict=True)) + " m",
        ),
    ]
    comp = s.get("comparison", {})
    w = comp.get("withheld_fix_error_m")
    own = s.get("withheld_fix_error_m") or {}
    if w and w.get("n"):
        rows.append(
            (
                f"error at the {w['n']} withheld fixes, median / max",
                f"smoother {w['smoother']['median']:.2f} / {w['smoother']['max']:.2f} m, "
                f"baseline {w['baseline']['median']:.2f} / {w['baseline']['max']:.2f} m",
            )
        )
    elif own.get("n"):
        rows.append(
            (
                f"error at the {own['n']} withheld fixes, median / max",
                f"smoother {own['median']:.2f} / {own['max']:.2f} m",
            )
        )
    ev = s.get("eval")
    if ev:
        tb = comp.get("truth", {}).get("baseline")
        rows.append(
            (
                "against the truth: horizontal RMSE, heading RMSE",
                f"smoother {ev['horizontal']['rmse_m']:.2f} m, {ev['heading_rmse_deg']:.2f}°"
                + (
                    f"; baseline {tb['horizontal']['rmse_m']:.2f} m, {tb['heading_rmse_deg']:.2f}°"
                    if tb
                    else ""
                ),
            )
        )
    rows.append(
        (
            "solver",
            f"{'converged' if s['converged'] else 'NOT converged'} in {s['iterations']} "
            f"iterations" + (f" ({stop})" if stop else ""),
        )
    )
    warnings = list(s.get("warnings", []))
    if s.get("baseline_error"):
        warnings.append(f"the baseline could not run: {s['baseline_error']}")
    return Section(
        "Results",
        tables=[Table("Headline numbers (±1σ from the marginals)", rows)],
        warnings=warnings,
    )


def _drive_section(pb: Problem, sol: Solution, s: dict[str, Any], fx: _Fixes) -> Section:
    inputs = s["inputs"]
    o = s["origin"]
    duration = float(pb.t_s[-1] - pb.t_s[0]) if len(pb.t_s) > 1 else 0.0
    dist = float(np.sum(np.hypot(*np.diff(sol.p[:, :2], axis=0).T)))
    stop = s.get("stop_reason")
    solver = (
        f"{'converged' if s['converged'] else 'NOT converged'} in {s['iterations']} iterations"
        + (f" ({stop})" if stop else "")
        + f"; cost {s['initial_cost']:.4g} → {s['final_cost']:.4g}"
    )
    rows = [
        ("drive", ", ".join(inputs["drive"])),
        ("magnetometer calibration", str(inputs["calibration"]["kind"])),
        ("GPS outages asked", ", ".join(f"{g} s" for g in inputs["gps_outages"]) or "none"),
        ("duration", num(duration, 1, "s")),
        ("distance (smoothed)", num(dist, 0, "m")),
        ("states", f"{s['states']} (1 Hz and at every fix)"),
        (
            "GNSS fixes",
            f"{s['fixes_used']} used, {fx.kind.count('down-weighted')} of them "
            f"down-weighted; {fx.kind.count('rejected')} rejected; "
            f"{fx.kind.count('withheld')} withheld",
        ),
        ("origin (first fix)", f"{o['lat_deg']:.7f}°, {o['lon_deg']:.7f}°, {o['alt_m']:.1f} m"),
        ("magnetic declination", num(s["declination_deg"], 2, "°")),
        ("solver", solver),
        ("gnss-ins", s["version"]),
    ]
    return Section(
        "Drive",
        paragraphs=[
            "A batch factor-graph smoother over the whole drive: IMU preintegration between "
            "1 Hz states, GNSS with lever arm and latency, non-holonomic, magnetometer heading "
            "and zero-velocity factors, one calibration vector for the drive. Headings are "
            "clockwise from true north; times are seconds since the first message.",
            *s.get("notes", []),
        ],
        tables=[Table("Run", rows)],
    )


def _calibration_section(
    sol: Solution, s: dict[str, Any], base_summary: dict[str, Any] | None
) -> Section:
    c = sol.calib
    sc = sol.sigma_calib if sol.sigma_calib is not None else np.full(len(CALIB), np.nan)
    b = base_summary or {}
    obs = s.get("calibration_observability") or {}
    rows = []
    for name in CALIB_TABLE:
        u, k = CALIB_UNKNOWN[name], CALIB.index(name)
        # the baseline's summary writes the unknowns it estimates under the same keys
        keys = (u.summary, sigma_key(u.summary)) if u.summary else ()
        bv, bs = (u.shown_from_summary(b.get(k)) for k in keys) if keys else (None, None)
        dec = u.decimals
        baseline = "" if bv is None else num(bv, dec) + (f" ± {num(bs, dec)}" if bs else "")
        row = [
            f"{u.table_row}{f', {u.shown}' if u.shown else ''}",
            num(c[k] * u.scale, dec),
            num(sc[k] * u.scale, dec),
        ]
        if obs:
            row.append("fixed" if name not in obs else num(obs.get(name), 2))
        rows.append([*row, baseline])
    arm = float(np.linalg.norm(c[ARM]))
    rows.append(["antenna distance from the IMU, m", num(arm, 3), "", *([""] * bool(obs)), ""])
    header = ("", "estimate", "±1σ", *(["σ / prior σ"] * bool(obs)), "baseline")
    corr = correlations(s, sol.calib_covariance)
    mc = s["mag_calibration"]
    tables = [
        Table("Calibration estimated with the trajectory", rows, header),
    ]
    if corr:
        tables.append(
            Table(
                "Correlations of the calibration (pairs the drive trades against each other)",
                [(f"{a} – {bb}", f"{rho:+.2f}") for a, bb, rho in corr[:10]],
                ("pair", "ρ"),
            )
        )
    tables.append(
        Table(
            "Magnetometer model",
            [
                ("calibration", str(mc["source"])),
                ("heading σ of the magnetometer factor", num(mc["heading_sigma_deg"], 2, "°")),
                (
                    "hard iron (with the correction), ±1σ",
                    ", ".join(
                        num(v * UT, 2) + (f" ± {sd * UT:.2f}" if _finite(sd) else "")
                        for v, sd in zip(
                            mc["hard_iron_t"][:2],
                            mc.get("hard_iron_sigma_t", [None] * 3)[:2],
                            strict=True,
                        )
                    )
                    + " µT",
                ),
            ],
        )
    )
    return Section(
        "Calibration",
        paragraphs=[
            "Estimated jointly with the trajectory; ±1σ from the marginal covariance. x_c, "
            "the lever arm and the latency are told apart only by turns and speed changes: "
            "strongly correlated pairs below mean the drive separates them poorly. The "
            "baseline column is the classic pipeline's own estimate (mounting yaw from the "
            "lateral accelerometer, x_c from ω·Ẋ against ÿ).",
            *(
                [
                    "σ / prior σ near 1: the drive adds little to the prior; that number mostly "
                    "repeats the configuration."
                ]
                if obs
                else []
            ),
        ],
        tables=tables,
    )


def _free_inertial_section(
    pb: Problem,
    sol: Solution,
    base: Trajectory | None,
    s: dict[str, Any],
    t: FloatArray,
    outages: list[tuple[float, float]],
) -> Section:
    """The free-inertial prediction of the run's [imu] beside each outage's measured times."""
    w = np.flatnonzero(pb.fix_withheld)
    errors = []
    if outages:  # the errors at the withheld fixes are only shown beside outages
        errors.append(("smoother", withheld_score(pb, sol).errors_m))
        if base is not None:
            errors.append(("baseline", trajectory_withheld_score(pb, base).errors_m))
    rows: list[tuple[str, str]] = []
    for start, length in outages:
        inside = (t[w] >= start) & (t[w] < start + length)
        for name, e in errors:
            rows += outage_rows(name, start, length, t[w][inside] - start, e[inside])
    imu = dict(s["config"]["imu"])
    for key, value in s.get("noise", {}).get("sigma_used", {}).items():  # --noise auto
        section, leaf = key.split(".")
        if section == "imu":
            imu[leaf] = value
    return free_inertial_section(ImuNoise(**imu), rows)


def _percent(v: Any) -> float | None:
    return None if v is None else 100 * float(v)


def _noise_section(noise: dict[str, Any]) -> Section:
    """``--noise auto``: each group's scale, the σ it gave, and how well the drive knows it."""
    rows = []
    for g, scale in noise["scales"].items():
        gs = noise["groups"].get(g, {})
        rows.append(
            (
                g,
                f"×{scale:.3g}",
                num(gs.get("error_lag1_correlation"), 2),
                num(gs.get("tau_samples"), 2),
                num(gs.get("redundancy"), 0) + f" of {gs.get('n', 0)}",
                num(gs.get("n_effective"), 0),
                num(100 * gs.get("relative_standard_error", float("nan")), 1, "%"),
                str(gs.get("note", "")) or noise["notes"].get(g, ""),
            )
        )
    corr = noise.get("correlation_time")
    if isinstance(corr, dict):  # the Gauss-Markov τ: its own row (a time, not a scale)
        rows.append(
            (
                "gnss_gm τ",
                f"{noise['correlation_time_s']:.3g} s",
                "",
                "",
                "",
                f"{corr['correlation_times']:.1f} τ in the drive",
                num(_percent(corr.get("tau_relative_standard_error")), 1, "%"),
                noise["notes"].get(CORRELATION_TIME.keys[0], ""),
            )
        )
    used = [(k, f"{v:.4g}") for k, v in noise["sigma_used"].items()]
    state = "settled" if noise["settled"] else "NOT settled"
    return Section(
        f"Noise scales (--noise auto: {noise['rounds']} rounds, {state})",
        tables=[
            Table(
                "Scale of each factor group's σ (of the config's), the errors' lag-1 "
                "correlation ρ and integrated time τ (samples), the redundancy (rows the fit "
                "leaves free), the effective sample size (redundancy / τ) and the scale's "
                "relative standard error",
                rows,
                ("group", "scale", "ρ", "τ", "redundancy", "n_eff", "± (rel.)", "note"),
            ),
            Table("σ used", used),
        ],
    )


def _outage_section(
    pb: Problem,
    sol: Solution,
    traj: Trajectory,
    base: Trajectory | None,
    t: FloatArray,
    outages: list[tuple[float, float]],
    save: Any,
) -> Section:
    w = np.flatnonzero(pb.fix_withheld)
    # the one withheld-fix metric; its errors follow the withheld fixes in state order
    e_s = withheld_score(pb, sol).errors_m
    e_b = trajectory_withheld_score(pb, base).errors_m if base is not None else None
    used = np.flatnonzero(sol.fix_used)
    rows: list[list[str]] = []
    figs = []
    for n, (start, length) in enumerate(outages, 1):
        inside = (t[w] >= start) & (t[w] < start + length)
        label = f"{start:g} s + {length:g} s"
        if not inside.any():
            rows.append([label, "0", "no fix in this window", ""])
            continue
        row = [
            label,
            str(int(inside.sum())),
            f"{np.median(e_s[inside]):.2f} / {np.max(e_s[inside]):.2f} m",
        ]
        errs = [("smoother", t[w][inside], e_s[inside])]
        margin = 10.0
        near = (t >= start - margin) & (t <= start + length + margin)
        tracks = [("smoother", sol.p[near, :2])]
        if e_b is not None and base is not None:
            row.append(f"{np.median(e_b[inside]):.2f} / {np.max(e_b[inside]):.2f} m")
            errs.append(("baseline", t[w][inside], e_b[inside]))
            tracks.append(
                ("baseline", trajectory_at(base, traj.stamp_ns[near], pb.frame)[0][:, :2])
            )
        else:
            row.append("")
        rows.append(row)
        fix_near = used[(t[used] >= start - margin) & (t[used] <= start + length + margin)]
        fig = outage_figure(
            f"GPS outage {n}: {label}",
            tracks,
            pb.z_enu[w[inside], :2],
            pb.z_enu[fix_near, :2],
            errs,
        )
        figs.append(
            (
                save(f"outage_{n}", fig),
                f"Outage {n}: tracks over the withheld fixes (left), distance to each (right).",
            )
        )
    return Section(
        "GPS outages",
        paragraphs=[
            "The fixes inside each window were withheld from both estimators and kept to "
            "score them: the smoother's predicted antenna and the baseline's IMU position "
            "(the baseline has no lever arm) against every withheld fix, horizontally."
        ],
        tables=[
            Table(
                "Error at the withheld fixes (median / max)",
                rows,
                ("window", "fixes", "smoother", "baseline"),
            )
        ],
        figures=figs,
    )


def _solver_section(s: dict[str, Any]) -> Section:
    def cell(h: dict[str, Any], key: str, fmt: str, scale: float = 1.0) -> str:
        v = h.get(key)
        return "" if not isinstance(v, int | float) else format(scale * v, fmt)

    hist = [
        (
            str(h.get("iteration", "")),
            cell(h, "cost", ".6g"),
            cell(h, "relative_decrease", ".3g", 100.0) + (" %" if "relative_decrease" in h else ""),
            cell(h, "lambda", ".1e"),
        )
        for h in s.get("iteration_history", [])
    ]
    timing = [
        (k.removesuffix("_s").replace("_", " "), f"{v:.2f} s") for k, v in s["timings_s"].items()
    ]
    return Section(
        "Solver",
        tables=[
            Table("Levenberg-Marquardt iterations", hist, ("iteration", "cost", "decrease", "λ")),
            Table("Wall time by stage", timing),
        ],
    )


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and bool(np.isfinite(v))


def comparison_rows(comp: dict[str, Any]) -> list[tuple[str, str, str]]:
    """``comparison.json`` as (what, smoother, baseline) rows."""
    hd, dh = comp["horizontal_difference_m"], comp["heading_difference_deg"]
    rows = [
        (
            "difference between them: horizontal RMS / max",
            f"{hd['rms']:.2f} / {hd['max']:.2f} m",
            "",
        ),
        ("difference between them: heading RMS / max", f"{dh['rms']:.2f}° / {dh['max']:.2f}°", ""),
    ]
    w = comp.get("withheld_fix_error_m")
    if w and w.get("n"):
        sm, bl = w["smoother"], w["baseline"]
        rows.append(
            (
                f"error at the {w['n']} withheld fixes: median / max",
                f"{sm['median']:.2f} / {sm['max']:.2f} m",
                f"{bl['median']:.2f} / {bl['max']:.2f} m",
            )
        )
    truth = comp.get("truth")
    if truth:
        sm, bl = truth["smoother"], truth["baseline"]
        rows.append(
            (
                "against the truth: horizontal RMSE",
                num(sm["horizontal"]["rmse_m"], 2, "m"),
                num(bl["horizontal"]["rmse_m"], 2, "m"),
            )
        )
        rows.append(
            (
                "against the truth: heading RMSE",
                num(sm["heading_rmse_deg"], 2, "°"),
                num(bl["heading_rmse_deg"], 2, "°"),
            )
        )
        for o_s, o_b in zip(sm["outages"], bl["outages"], strict=True):
            rows.append(
                (
                    f"against the truth: outage {o_s['start_s']:g} s + "
                    f"{o_s['duration_s']:g} s, max",
                    num(o_s.get("max_m"), 2, "m"),
                    num(o_b.get("max_m"), 2, "m"),
                )
            )
    return rows
