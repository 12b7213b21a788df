"""The baseline run folder's figures and report page, from a :class:`BaselineResult`.

This module turns the result into the plain arrays and tables that :mod:`gnss_ins.report`
draws; it imports matplotlib only through that package.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins.baseline.calibration import CalibrationSource
from gnss_ins.baseline.core import BaselineResult
from gnss_ins.baseline.deadreckon import interp_rows
from gnss_ins.baseline.filters import lowpass, lowpass_gain, sample_rate_hz
from gnss_ins.baseline.yaw import unwrap_deg, wrap180
from gnss_ins.config.baseline import BaselineConfig
from gnss_ins.config.smoother import ImuNoise
from gnss_ins.progress import silent
from gnss_ins.recording import CIRCLES, Recording
from gnss_ins.report import figures as fg
from gnss_ins.report.html import Image, Section, Table, write_report
from gnss_ins.report.inertial import free_inertial_section
from gnss_ins.report.reading import reading_section

FloatArray = NDArray[np.float64]


def write_figures(
    res: BaselineResult,
    cal: CalibrationSource,
    drive: Recording,
    folder: Path,
    cfg: BaselineConfig,
    settings: fg.FigureSettings | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Image]:
    """Draw and save every figure; returns {name: the image the page shows}. ``progress``
    gets a line per figure."""
    out: dict[str, Image] = {}
    t = res.t_s
    say = progress or silent

    def save(name: str, fig: Any) -> None:
        say(f"figure {name}")
        out[name] = fg.save_figure(fig, folder / name, settings)

    c = cal.calibration
    field = cal.fitted_field_t
    if field is None:
        field = drive.mag.field_t if drive.mag is not None else np.zeros((0, 3))
    what = {
        "file": "the drive, with the calibration from file",
        "circles": "the circles drive",
        "drive": "the drive itself (fallback)",
    }[cal.kind]
    save("calibration", fg.magcal_figure(field, c, what))
    _heading_figures(res, save)
    save("filter_response", _filter_response_figure(res, cfg))
    save(
        "velocity",
        fg.velocity_figure(
            t,
            res.speed_integrated_mps,
            res.speed_corrected_mps,
            res.gps_speed_t_s,
            res.gps_speed_mps,
            res.rest,
        ),
    )
    a = res.agreement
    save(
        "omega_xdot",
        fg.omega_xdot_figure(
            t,
            res.omega_xdot_mps2,
            res.y_obs_mps2,
            res.dynamics_used,
            a.correlation,
            a.rms_difference_mps2,
        ),
    )
    x = res.x_c
    save(
        "x_c",
        fg.x_c_figure(
            res.omega_dot_radps2,
            res.y_obs_mps2 - res.omega_xdot_mps2,
            res.dynamics_used,
            x.x_c_m,
            x.se_m,
            x.intercept_mps2,
        ),
    )
    _reckoning_figures(res, save)
    return out


Save = Callable[[str, Any], None]


def _heading_figures(res: BaselineResult, save: Save) -> None:
    """Every heading estimate over the GPS course, and each one minus the course."""
    t = res.t_s
    h = res.heading
    estimates = {
        "raw magnetometer": h.raw_mag,
        "calibrated magnetometer": h.calibrated_mag,
        "gyro (integrated yaw rate)": h.gyro,
        "complementary": h.complementary,
    }
    save(
        "headings",
        fg.heading_figure(
            t,
            {name: unwrap_deg(v) for name, v in estimates.items()},
            res.gps_course_t_s,
            res.gps_course_deg,
        ),
    )
    mount = res.mount.yaw_deg
    errors = {
        name: wrap180(np.interp(res.gps_course_t_s, t, unwrap_deg(v)) - mount - res.gps_course_deg)
        for name, v in estimates.items()
    }
    save("heading_errors", fg.heading_error_figure(res.gps_course_t_s, errors))


def _filter_response_figure(res: BaselineResult, cfg: BaselineConfig) -> Any:
    """The complementary filter's two responses and its magnetometer and gyro parts."""
    t, h = res.t_s, res.heading
    fs = sample_rate_hz(t)
    f_hz = np.logspace(-4.5, np.log10(fs / 2.0) - 1e-3, 400)
    ycfg = cfg.yaw
    lp = lowpass_gain(f_hz, fs, ycfg.mag_lowpass_hz)
    hp = 1.0 - lowpass_gain(f_hz, fs, ycfg.gyro_highpass_hz)
    mag_u = h.gyro + unwrap_deg(wrap180(h.calibrated_mag - h.gyro))
    mag_part = lowpass(mag_u, fs, ycfg.mag_lowpass_hz)
    return fg.filter_figure(
        f_hz,
        lp,
        hp,
        t,
        mag_part,
        h.complementary - mag_part,
        ycfg.mag_lowpass_hz,
        ycfg.gyro_highpass_hz,
    )


def _reckoning_figures(res: BaselineResult, save: Save) -> None:
    """Dead reckoning against the GPS, and the estimate in each outage (if any)."""
    t = res.t_s
    g = res.gps
    ref_t, ref_en = g.t_s[res.fixes_reference], g.enu_m[res.fixes_reference, :2]
    err = np.linalg.norm(interp_rows(ref_t, t, res.dr_en_m) - ref_en, axis=1)
    dr = res.numbers["dead_reckoning"]
    save(
        "dead_reckoning",
        fg.dead_reckoning_figure(res.dr_en_m, ref_en, ref_t, err, dr["within_m"], dr["within_s"]),
    )
    tracks = []
    for o in res.numbers["gps_outages"]:
        inside = (t >= o["start_s"]) & (t < o["start_s"] + o["duration_s"])
        if inside.any():
            tracks.append(res.fused_en_m[inside])
    if tracks:  # elsewhere the estimate is the GPS by construction: no map of it
        save(
            "trajectory",
            fg.outage_tracks_figure(
                res.fused_en_m,
                g.enu_m[res.fixes_used, :2],
                g.enu_m[g.withheld & g.valid, :2],
                tracks,
            ),
        )


HEADING_LABELS = {  # summary.json's names as the page says them
    "raw_mag": "raw magnetometer",
    "calibrated_mag": "calibrated magnetometer",
    "gyro": "gyro (integrated yaw rate)",
    "complementary": "complementary",
    "complementary_imu_axis": "complementary, IMU axis (mounting yaw not removed)",
    "aligned": "aligned (complementary turned to the GPS on the first straight: the output)",
}


def _f(value: Any, fmt: str, unit: str = "") -> str:
    if isinstance(value, bool) or value is None:
        return "n/a" if value is None else str(value)
    if isinstance(value, int | float):
        return format(value, fmt) + unit
    return str(value)


def _sigma(sd: Any, scale: float, fmt: str) -> str:
    """`` ± σ`` where the calibration has one, else nothing."""
    ok = isinstance(sd, int | float) and not isinstance(sd, bool) and math.isfinite(sd)
    return f" ± {format(sd * scale, fmt)}" if ok else ""


def write_html(
    path: Path, res: BaselineResult, summary: dict[str, Any], figures: dict[str, Image]
) -> Path:
    """The report page: every number of the summary that matters, every figure."""
    s = summary
    sections = [
        _summary_section(s),
        _calibration_section(s, figures),
        _heading_section(s, figures),
        _velocity_section(s, figures),
        _dynamics_section(s, figures),
        _dead_reckoning_section(s, figures),
    ]
    within = s["dead_reckoning_within"]
    # The baseline has no IMU noise model of its own: the shipped smoother's [imu] stands in.
    measured = [
        (
            f"dead reckoning from the start, within {within['radius_m']:g} m",
            _f(within["time_s"], ".0f", " s"),
        )
    ] + [
        (
            f"outage at {o['start_s']:g} s ({o['duration_s']:g} s), baseline",
            "largest error " + _f(o.get("error_max_m"), ".1f", " m"),
        )
        for o in s["gps_outages"]
    ]
    sections.append(
        free_inertial_section(
            ImuNoise(), measured, source="the shipped smoother config's [imu] values"
        )
    )
    sections.append(reading_section(s.get("reading", {})))
    if s.get("calibration_reading"):
        sections.append(reading_section(s["calibration_reading"], CIRCLES))
    return write_report(
        path,
        "gnss-ins baseline: " + ", ".join(Path(p).name for p in s["inputs"]["drive"]),
        sections,
        footer=f"Written by gnss-ins {s['version']}; the configuration is in config.toml.",
    )


def _summary_section(summary: dict[str, Any]) -> Section:
    """The run and the key numbers, with the warnings."""
    s, d = summary, summary["details"]
    mc = s["mag_calibration"]
    fit = mc.get("fit", {})
    h = d["heading_vs_gps_course"]
    dr = d["dead_reckoning"]
    gps = d["gps"]
    mount = d["mount_yaw"]
    within = s["dead_reckoning_within"]
    agree = s["omega_xdot_agreement"]
    return Section(
        "Summary",
        warnings=s["warnings"],
        paragraphs=[
            "The classic pipeline of the course lab, done carefully: magnetometer "
            "calibration, complementary-filter heading, forward velocity with "
            "zero-velocity updates, dead reckoning, ω·Ẋ against the lateral "
            "accelerometer, and x_c. Positions are of the IMU in a local ENU frame at the "
            "origin below; headings are clockwise from true north."
        ],
        tables=[
            Table(
                "Run",
                [
                    ("drive", ", ".join(s["inputs"]["drive"])),
                    ("calibration", s["inputs"]["calibration"]["description"]),
                    ("GPS outages", ", ".join(s["inputs"]["gps_outages"]) or "none"),
                    ("duration", _f(d["duration_s"], ".1f", " s")),
                    ("GPS distance (moving)", _f(d["distance_gps_m"], ".0f", " m")),
                    (
                        "origin",
                        f"{s['origin']['lat_deg']:.7f}, {s['origin']['lon_deg']:.7f}, "
                        f"{s['origin']['alt_m']:.1f} m",
                    ),
                    (
                        "declination",
                        _f(s["declination_deg"], ".2f", "°") + f" ({s['declination_source']})",
                    ),
                    ("gnss-ins", s["version"]),
                ],
            ),
            Table(
                "Key numbers",
                [
                    (
                        "calibration residual",
                        _f(mc["fit_residual_relative"], ".2%", " of the field"),
                    ),
                    ("raw ellipse axis ratio", _f(fit.get("axis_ratio"), ".3f")),
                    (
                        "complementary vs GPS course (RMS, moving)",
                        _f(h["complementary"]["rms_deg"], ".2f", "°"),
                    ),
                    (
                        "dead reckoning within " + _f(within["radius_m"], "g", " m"),
                        _f(within["time_s"], ".1f", " s")
                        + " from the start, "
                        + _f(within["after_first_motion_s"], ".1f", " s")
                        + " after the first motion",
                    ),
                    ("dead reckoning end error", _f(dr["end_error_m"], ".1f", " m")),
                    (
                        "ω·Ẋ vs ÿ_obs",
                        "correlation "
                        + _f(agree["correlation"], ".3f")
                        + ", RMS difference "
                        + _f(agree["rms_difference_mps2"], ".3f", " m/s²"),
                    ),
                    (
                        "x_c",
                        _f(s["x_c_m"], ".3f") + " ± " + _f(s["x_c_sigma_m"], ".3f", " m"),
                    ),
                    (
                        "IMU mounting yaw",
                        _f(mount["yaw_deg"], ".2f", "°") + " (" + mount["note"] + ")",
                    ),
                    (
                        "GPS latency",
                        _f(gps["latency_s"], ".2f", " s") + f" ({gps['latency_source']})",
                    ),
                ],
            ),
        ],
    )


def _calibration_section(summary: dict[str, Any], figures: dict[str, Image]) -> Section:
    """The magnetometer calibration and the methods compared."""
    mc = summary["mag_calibration"]
    fit = mc.get("fit", {})
    sig = mc.get("sigma", {})
    return Section(
        "Magnetometer calibration",
        [
            f"Method {mc['method']}; model: {mc['model']}. The soft iron is the symmetric "
            "factor of the distortion (a rotation would look like a heading offset)."
        ],
        [
            Table(
                "Calibration",
                [
                    (
                        "hard iron, ±1σ",
                        ", ".join(
                            _f(v * 1e6, ".2f") + _sigma(sd, 1e6, ".2f")
                            for v, sd in zip(
                                mc["hard_iron_t"][:2],
                                sig.get("hard_iron_t", [None] * 3)[:2],
                                strict=True,
                            )
                        )
                        + " µT",
                    ),
                    (
                        "soft iron, ±1σ (x, y)",
                        "; ".join(
                            ", ".join(
                                f"{v:.4f}" + _sigma(sd, 1.0, ".4f")
                                for v, sd in zip(
                                    row, [*srow, *[None] * (len(row) - len(srow))], strict=True
                                )
                            )
                            for row, srow in zip(
                                mc["soft_iron"],
                                [*sig.get("soft_iron", []), *[list[float]()] * 3][
                                    : len(mc["soft_iron"])
                                ],
                                strict=True,
                            )
                        ),
                    ),
                    ("fit residual", _f(mc["fit_residual_rms_t"] * 1e6, ".3f", " µT RMS")),
                    (
                        "ellipse semi-axes",
                        ", ".join(_f(v * 1e6, ".2f") for v in fit.get("semi_axes_t", [])) + " µT",
                    ),
                    ("major axis rotation", _f(fit.get("rotation_deg"), ".1f", "°")),
                    (
                        "heading error removed",
                        _f(mc["heading_error_removed"]["rms_deg"], ".1f")
                        + _sigma(sig.get("heading_error_removed_rms_deg"), 1.0, ".1f")
                        + "° RMS, "
                        + _f(mc["heading_error_removed"]["max_deg"], ".1f", "° max"),
                    ),
                    ("rotation in the data", _f(mc.get("rotation_turned_deg"), ".0f", "°")),
                    (
                        "samples used",
                        _f(mc["samples"]["used"], "d") + " of " + _f(mc["samples"]["total"], "d"),
                    ),
                    (
                        "3-D ellipsoid",
                        "fitted"
                        if mc["ellipsoid"].get("hard_iron_t")
                        else mc["ellipsoid"].get("reason", ""),
                    ),
                ],
            ),
            Table(
                "Comparison of the methods",
                [
                    (
                        name,
                        "axis ratio "
                        + _f(v["axis_ratio"], ".3f")
                        + ", residual "
                        + _f(v["residual_rms_t"] * 1e6, ".2f", " µT")
                        + ", heading differs "
                        + _f(v["heading_difference_to_chosen"]["rms_deg"], ".2f", "° RMS"),
                    )
                    for name, v in mc.get("comparison", {}).items()
                ],
            ),
        ],
        [(figures["calibration"], "Raw (left) and corrected (right) magnetometer, x–y.")],
    )


def _heading_section(summary: dict[str, Any], figures: dict[str, Image]) -> Section:
    """Each heading against the GPS course."""
    s, d = summary, summary["details"]
    h = d["heading_vs_gps_course"]
    lp_hz, hp_hz = s["config"]["yaw"]["mag_lowpass_hz"], s["config"]["yaw"]["gyro_highpass_hz"]
    return Section(
        "Heading",
        [
            "Each estimate against the GPS course (direction between successive fixes, "
            "while moving) on the car's axis: the IMU heading minus the mounting yaw. The "
            "complementary filter is a zero-phase first-order low-pass on the calibrated "
            f"magnetometer heading (cut-off {lp_hz:g} Hz) plus the matching high-pass on the "
            f"gyro heading ({hp_hz:g} Hz); with equal cut-offs the two gains add up to one "
            "at every frequency."
        ],
        [
            Table(
                "Estimate − GPS course (RMS / mean / std, degrees)",
                [
                    (
                        HEADING_LABELS.get(name, name)
                        + (f" [summary.json: {name}]" if name in HEADING_LABELS else ""),
                        _f(v["rms_deg"], ".2f")
                        + " / "
                        + _f(v["mean_deg"], ".2f")
                        + " / "
                        + _f(v["std_deg"], ".2f")
                        + f"  (n = {v['n']})",
                    )
                    for name, v in h.items()
                ],
            )
        ],
        [
            (figures["headings"], "Every heading estimate over the GPS course."),
            (figures["heading_errors"], "Estimate minus GPS course."),
            (figures["filter_response"], "The complementary filter's responses and parts."),
        ],
    )


def _velocity_section(summary: dict[str, Any], figures: dict[str, Image]) -> Section:
    """The forward velocity against the GPS speed."""
    d = summary["details"]
    dr = d["dead_reckoning"]
    return Section(
        "Forward velocity",
        [
            "The forward acceleration (IMU turned by the mounting yaw) minus its mean on the "
            "last stationary interval, integrated; corrected by closing every moving "
            "segment on zero at the next stop (linear drift removal) and never negative."
        ],
        [
            Table(
                "Velocity",
                [
                    (
                        "corrected − GPS speed",
                        _f(d["velocity"]["corrected_vs_gps_rms_mps"], ".2f", " m/s RMS"),
                    ),
                    (
                        "integrated − GPS speed",
                        _f(d["velocity"]["integrated_vs_gps_rms_mps"], ".2f", " m/s RMS"),
                    ),
                    ("stationary intervals", str(len(d["stationary_intervals"]))),
                    (
                        "GPS / dead-reckoned distance",
                        _f(dr["distance_ratio_gps_over_dr"], ".3f"),
                    ),
                ],
            )
        ],
        [(figures["velocity"], "Forward speed before and after correction, and GPS speed.")],
    )


def _dynamics_section(summary: dict[str, Any], figures: dict[str, Image]) -> Section:
    """ω·Ẋ against ÿ_obs, and x_c."""
    s, d = summary, summary["details"]
    xc = d["x_c"]
    agree = s["omega_xdot_agreement"]
    return Section(
        "ω·Ẋ, ÿ_obs and x_c",
        [
            "ÿ_obs = ω·Ẋ + ω̇·x_c for an IMU x_c ahead of the centre of rotation; x_c and "
            "a constant are fitted by least squares over the moving samples, with a "
            "Newey-West standard error (the filtered samples are correlated)."
        ],
        [
            Table(
                "Agreement and x_c",
                [
                    ("correlation", _f(agree["correlation"], ".3f")),
                    ("RMS difference", _f(agree["rms_difference_mps2"], ".3f", " m/s²")),
                    ("slope ÿ_obs / ω·Ẋ", _f(agree["slope"], ".3f")),
                    ("x_c", _f(xc["x_c_m"], ".3f") + " ± " + _f(xc["se_m"], ".3f", " m")),
                    (
                        "x_c standard error if samples were independent",
                        _f(xc["se_independent_samples_m"], ".4f", " m"),
                    ),
                    ("samples", _f(xc["samples"], "d")),
                ],
            )
        ],
        [
            (figures["omega_xdot"], "ω·Ẋ against ÿ_obs."),
            (figures["x_c"], "The x_c fit."),
        ],
    )


def _dead_reckoning_section(summary: dict[str, Any], figures: dict[str, Image]) -> Section:
    """Dead reckoning, its alignment, and the estimate in the outages."""
    s, d = summary, summary["details"]
    dr = d["dead_reckoning"]
    gps = d["gps"]
    al = d["alignment"]
    within = s["dead_reckoning_within"]
    fixes = f"{gps['used']} / {gps['left_out_by_gate']} / {gps['withheld_by_outages']}"
    return Section(
        "Dead reckoning and the estimate",
        [
            "Dead reckoning: the corrected speed along the complementary heading, from the "
            "start, turned to match GPS on the first straight stretch. The estimate in "
            "trajectory.csv is the last accepted GPS fix plus the dead-reckoned "
            "displacement since it."
        ],
        [
            Table(
                "Dead reckoning",
                [
                    (
                        "alignment",
                        (
                            _f(al["rotation_deg"], ".2f", "° on ")
                            + _f(al["start_s"], ".1f")
                            + "–"
                            + _f(al["end_s"], ".1f", " s")
                        )
                        if al["found"]
                        else al["note"],
                    ),
                    (
                        "scale GPS / DR (first straight)",
                        _f(al["scale"], ".3f")
                        + (" (applied)" if al["scale_applied"] else " (not applied)"),
                    ),
                    (
                        "within " + _f(within["radius_m"], "g", " m"),
                        _f(within["time_s"], ".1f", " s"),
                    ),
                    ("end error", _f(dr["end_error_m"], ".1f", " m")),
                    ("largest error", _f(dr["max_error_m"], ".1f", " m")),
                    ("GPS fixes used / gated out / withheld", fixes),
                ]
                + [
                    (
                        f"outage {o['start_s']:g} s + {o['duration_s']:g} s",
                        f"{o['fixes_withheld']} fixes withheld; estimate error max "
                        + _f(o.get("error_max_m"), ".1f", " m")
                        + ", at the end "
                        + _f(o.get("error_end_m"), ".1f", " m"),
                    )
                    for o in s["gps_outages"]
                ],
            )
        ],
        [(figures["dead_reckoning"], "Dead reckoning against GPS.")]
        + (
            [
                (
                    figures["trajectory"],
                    "The estimate (trajectory.csv) in each GPS outage; elsewhere it is the "
                    "GPS itself.",
                )
            ]
            if "trajectory" in figures
            else []
        ),
    )
