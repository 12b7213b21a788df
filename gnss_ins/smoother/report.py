"""The smoother's figures and ``report.html`` (drawing lives in :mod:`gnss_ins.report`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gnss_ins import __version__
from gnss_ins.eval.metrics import trajectory_at
from gnss_ins.graph.build import Problem
from gnss_ins.report.comparison import overlay_figure, series_figure
from gnss_ins.report.figures import save_figure
from gnss_ins.report.html import Section, Table, write_report
from gnss_ins.series import Trajectory
from gnss_ins.smoother.solve import Solution


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def comparison_rows(comp: dict[str, Any]) -> list[tuple[str, str]]:
    """``comparison.json`` as (what, smoother / baseline) rows."""

    def pair(a: Any, b: Any, unit: str) -> str:
        return f"{_fmt(a)} / {_fmt(b)} {unit}"

    rows = [
        (
            "difference between them: horizontal RMS / max",
            pair(
                comp["horizontal_difference_m"]["rms"], comp["horizontal_difference_m"]["max"], "m"
            ),
        ),
        (
            "difference between them: heading RMS / max",
            pair(comp["heading_difference_deg"]["rms"], comp["heading_difference_deg"]["max"], "°"),
        ),
    ]
    w = comp.get("withheld_fix_error_m")
    if w and w.get("n"):
        rows.append(
            (
                f"error at the {w['n']} withheld fixes, median: smoother / baseline",
                pair(w["smoother"]["median"], w["baseline"]["median"], "m"),
            )
        )
    truth = comp.get("truth")
    if truth:
        sm, bl = truth["smoother"], truth["baseline"]
        rows.append(
            (
                "against truth, horizontal RMSE: smoother / baseline",
                pair(sm["horizontal"]["rmse_m"], bl["horizontal"]["rmse_m"], "m"),
            )
        )
        rows.append(
            (
                "against truth, heading RMSE: smoother / baseline",
                pair(sm["heading_rmse_deg"], bl["heading_rmse_deg"], "°"),
            )
        )
        for o_s, o_b in zip(sm["outages"], bl["outages"], strict=True):
            rows.append(
                (
                    f"outage {o_s['start_s']:g}+{o_s['duration_s']:g} s, max error: smoother / "
                    "baseline",
                    pair(o_s.get("max_m"), o_b.get("max_m"), "m"),
                )
            )
    return rows


def write_smoother_report(
    out_dir: Path,
    pb: Problem,
    sol: Solution,
    traj: Trajectory,
    base: Trajectory | None,
    truth: Trajectory | None,
    summary: dict[str, Any],
    outages: list[tuple[float, float]],
) -> Path:
    """Write ``figures/*.png`` and ``report.html`` into the run folder."""
    figs = out_dir / "figures"
    figs.mkdir(exist_ok=True)
    frame = pb.frame
    shift = (pb.t0_ns - pb.first_message_ns) / 1e9
    t = pb.t_s + shift
    tracks = [("smoother", sol.p[:, :2])]
    if base is not None:
        tracks.append(("baseline", frame.to_enu(base.lat_deg, base.lon_deg, base.alt_m)[:, :2]))
    if truth is not None:
        tracks.append(("truth", frame.to_enu(truth.lat_deg, truth.lon_deg, truth.alt_m)[:, :2]))
    used = pb.z_enu[sol.fix_used][:, :2]
    withheld = pb.z_enu[pb.fix_withheld][:, :2]
    paths: list[tuple[Path, str]] = []
    p = save_figure(overlay_figure(tracks, used, withheld), figs / "trajectories.png")
    paths.append((p, "The smoother, the baseline (and the truth) over the GNSS fixes."))
    heading = [("smoother", np.unwrap(traj.heading_deg, period=360.0))]
    if base is not None:
        bt = (base.stamp_ns - pb.first_message_ns) / 1e9
        heading.append(("baseline", np.interp(t, bt, np.unwrap(base.heading_deg, period=360.0))))
    p = save_figure(
        series_figure(t, heading, "heading (deg, unwrapped)", "Heading", outages),
        figs / "heading.png",
    )
    paths.append((p, "Heading of the IMU x axis, clockwise from true north."))
    if sol.sigma_p is not None and sol.sigma_heading_rad is not None:
        sig = [
            ("σ east (m)", sol.sigma_p[:, 0]),
            ("σ north (m)", sol.sigma_p[:, 1]),
            ("σ heading (deg)", np.degrees(sol.sigma_heading_rad)),
        ]
        p = save_figure(
            series_figure(t, sig, "1σ", "Uncertainty from the marginals", outages),
            figs / "uncertainty.png",
        )
        paths.append((p, "Per-state 1σ from the marginal covariances; outages shaded."))
    if truth is not None:
        truth_p = trajectory_at(truth, traj.stamp_ns, frame)[0][:, :2]
        errs = [("smoother", np.hypot(*(sol.p[:, :2] - truth_p).T))]
        if base is not None:
            bp = trajectory_at(base, traj.stamp_ns, frame)[0][:, :2]
            errs.append(("baseline", np.hypot(*(bp - truth_p).T)))
        p = save_figure(
            series_figure(t, errs, "horizontal error (m)", "Error against the truth", outages),
            figs / "error_vs_truth.png",
        )
        paths.append((p, "Horizontal error of the IMU position against the simulated truth."))
    s = summary
    rows = [
        (k, _fmt(s[k]))
        for k in (
            "x_c_m",
            "x_c_sigma_m",
            "gnss_antenna_lever_arm_m",
            "gnss_latency_s",
            "imu_mounting_rpy_deg",
            "declination_deg",
            "converged",
            "stop_reason",
            "iterations",
            "initial_cost",
            "final_cost",
            "states",
            "fixes_used",
        )
    ]
    rows.append(("GNSS fixes down-weighted", str(len(s["gps_fixes_downweighted"]))))
    rows.append(("GNSS fixes rejected (gross errors)", str(len(s["gps_fixes_rejected"]))))
    said = [f"Warning: {w}" for w in s.get("warnings", [])] + list(s.get("notes", []))
    obs_rows = [
        (name, "no marginals" if r is None else f"{r:.2f}")
        for name, r in s.get("calibration_observability", {}).items()
    ]
    corr_rows = [
        (f"{c['a']} / {c['b']}", f"{c['r']:+.2f}") for c in s.get("calibration_correlations", [])
    ]
    sections = [
        Section(
            "Estimate",
            paragraphs=said,
            tables=[
                Table("Smoother summary", rows),
                Table("Calibration: posterior σ / prior σ (above 0.5: barely observed)", obs_rows),
                Table(
                    "Calibration correlations (antenna arm z with the IMU's height p_z; pairs "
                    "that trade against each other)",
                    corr_rows,
                ),
            ],
            figures=paths,
        )
    ]
    if "comparison" in s:
        sections.append(
            Section(
                "Smoother vs baseline",
                tables=[Table("Smoother vs baseline", comparison_rows(s["comparison"]))],
            )
        )
    timing = [(k, f"{v:.2f} s") for k, v in s["timings_s"].items()]
    sections.append(Section("Timings", tables=[Table("Wall time by stage", timing)]))
    return write_report(
        out_dir / "report.html",
        "gnss-ins smoother",
        sections,
        f"gnss-ins {__version__}; inputs: {', '.join(s['inputs'])}",
    )
