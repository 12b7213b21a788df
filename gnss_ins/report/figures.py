"""The figures of the calibration and the baseline (matplotlib, Agg canvas, PNG files).

Only this package imports matplotlib. Figures are built on :class:`matplotlib.figure.Figure`
with an Agg canvas (no pyplot, no global state, no display needed) from plain arrays (and
a :class:`~gnss_ins.calib.magcal.MagCalibration`), so the package knows nothing of the
estimators that feed it. Units are in the axis labels:
field in µT (inputs in tesla), headings in degrees clockwise from true north, time in
seconds since the drive's first message.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from gnss_ins.calib.magcal import MagCalibration, ellipse_points
from gnss_ins.report.settings import DEFAULT_DPI, FIGURE_FORMATS, FigureSettings

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

MAX_POINTS = 6000  # per line: more only slows the drawing down
UT = 1e6  # tesla → µT
__all__ = ["DEFAULT_DPI", "FIGURE_FORMATS", "FigureSettings", "save_figure"]


def new_figure(width_in: float = 10.0, height_in: float = 6.0) -> Figure:
    """An empty figure on an Agg canvas."""
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_withheld(ax: Axes, en_m: FloatArray, label: str) -> None:
    """Fixes withheld by an outage (east, north), as red crosses; nothing if there are none."""
    if len(en_m):
        ax.plot(en_m[:, 0], en_m[:, 1], "x", ms=4, color="tab:red", label=label)


def save_figure(fig: Figure, path: Path, settings: FigureSettings | None = None) -> Path:
    """Write ``fig`` to ``path`` (its suffix replaced by the format's) and return the image
    the report page shows: the file itself for png and svg, a PNG copy beside a pdf."""
    st = settings or FigureSettings()
    out = path.with_suffix(f".{st.fmt}")
    fig.savefig(out, dpi=st.dpi, format=st.fmt, metadata=_METADATA[st.fmt])
    if st.fmt == "pdf":
        out = path.with_suffix(".png")
        fig.savefig(out, dpi=st.dpi, format="png")
    return out


# no creation date in svg and pdf: the same run gives the same files
_METADATA: dict[str, dict[str, str | None]] = {
    "png": {},
    "svg": {"Date": None},
    "pdf": {"CreationDate": None},
}


def thin(*arrays: FloatArray) -> list[FloatArray]:
    """Every k-th sample so that a line has at most MAX_POINTS points."""
    n = len(arrays[0])
    k = max(1, n // MAX_POINTS)
    return [np.asarray(a)[::k] for a in arrays]


def _shade(ax: Axes, t_s: FloatArray, mask: BoolArray, label: str, color: str = "0.85") -> None:
    """Shade the runs of ``mask`` on a time axis."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    for i, (s, e) in enumerate(zip(edges[::2], edges[1::2], strict=True)):
        ax.axvspan(t_s[s], t_s[e - 1], color=color, lw=0, label=label if i == 0 else None)


def calibration_figure(
    raw_t: FloatArray,
    corrected_t: FloatArray,
    ellipse_t: FloatArray,
    radius_t: float,
    title: str,
    other_ellipse_t: FloatArray | None = None,
    other_label: str = "",
) -> Figure:
    """Raw and corrected magnetometer x–y with the fitted ellipse and the target circle.

    Args:
        raw_t, corrected_t: (N, ≥2) field samples, tesla (x forward, y left).
        ellipse_t: (K, 2) points of the fitted ellipse, tesla.
        radius_t: the corrected circle's radius, tesla.
        title: the figure title.
        other_ellipse_t, other_label: a second ellipse for comparison (the lab's method).
    """
    fig = new_figure(11.0, 5.5)
    ax_raw, ax_cor = fig.subplots(1, 2)
    rx, ry = thin(raw_t[:, 0] * UT, raw_t[:, 1] * UT)
    ax_raw.plot(rx, ry, ".", ms=1.5, color="tab:blue", alpha=0.5, label="measured")
    ax_raw.plot(ellipse_t[:, 0] * UT, ellipse_t[:, 1] * UT, "r-", lw=1.5, label="ellipse fit")
    if other_ellipse_t is not None:
        ax_raw.plot(
            other_ellipse_t[:, 0] * UT, other_ellipse_t[:, 1] * UT, "k--", lw=1, label=other_label
        )
    cx, cy = thin(corrected_t[:, 0] * UT, corrected_t[:, 1] * UT)
    ax_cor.plot(cx, cy, ".", ms=1.5, color="tab:green", alpha=0.5, label="corrected")
    a = np.linspace(0.0, 2.0 * np.pi, 361)
    r = radius_t * UT
    ax_cor.plot(r * np.cos(a), r * np.sin(a), "r-", lw=1.5, label=f"circle r = {r:.1f} µT")
    for ax, name in ((ax_raw, "raw"), (ax_cor, "calibrated")):
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("field x (forward), µT")
        ax.set_ylabel("field y (left), µT")
        ax.set_title(name)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, markerscale=5)
    fig.suptitle(title)
    return fig


def magcal_figure(field_t: FloatArray, cal: MagCalibration, what: str) -> Figure:
    """:func:`calibration_figure` of a calibration, with the other 2-D method's ellipse."""
    other_name = "min-max" if cal.method != "min-max" else "ellipse"
    other = cal.details.get("comparison", {}).get(other_name)
    other_pts = (
        ellipse_points(other["hard_iron_t"], other["semi_axes_t"], other["rotation_deg"] or 0.0)
        if other
        else None
    )
    return calibration_figure(
        field_t,
        cal.correct(field_t),
        cal.ellipse_points(),
        cal.radius_t,
        f"Magnetometer calibration ({cal.method}) on {what}",
        other_pts,
        f"{other_name} method",
    )


def heading_figure(
    t_s: FloatArray,
    headings_deg: Mapping[str, FloatArray],
    course_t_s: FloatArray,
    course_deg: FloatArray,
) -> Figure:
    """One panel per heading estimate (wrapped to [0, 360)) over the GPS course."""
    fig = new_figure(11.0, 2.2 * len(headings_deg) + 0.6)
    axes = fig.subplots(len(headings_deg), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (name, h) in zip(axes, headings_deg.items(), strict=True):
        tt, hh = thin(t_s, np.mod(h, 360.0))
        ax.plot(tt, hh, ".", ms=1.0, color="tab:blue", label=name)
        ax.plot(course_t_s, course_deg, ".", ms=2.5, color="tab:orange", label="GPS course")
        ax.set_ylim(0, 360)
        ax.set_yticks([0, 90, 180, 270, 360])
        ax.set_ylabel("heading, °")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, markerscale=4)
    axes[-1].set_xlabel("time since the first message, s")
    fig.suptitle("Heading estimates (true north, clockwise) and the GPS course while moving")
    return fig


def heading_error_figure(
    course_t_s: FloatArray, errors_deg: Mapping[str, FloatArray], limit_deg: float = 60.0
) -> Figure:
    """Each heading estimate minus the GPS course, wrapped to (−180, 180]."""
    fig = new_figure(11.0, 4.5)
    ax = fig.subplots()
    for name, e in errors_deg.items():
        rms = float(np.sqrt(np.mean(e**2))) if e.size else float("nan")
        ax.plot(course_t_s, e, ".", ms=2.5, label=f"{name} (RMS {rms:.1f}°)")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylim(-limit_deg, limit_deg)
    ax.set_xlabel("time since the first message, s")
    ax.set_ylabel("estimate − GPS course, °")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, markerscale=3)
    ax.set_title("Heading error against the GPS course (car axis, while moving)")
    return fig


def filter_figure(
    f_hz: FloatArray,
    lowpass_gain: FloatArray,
    highpass_gain: FloatArray,
    t_s: FloatArray,
    mag_part_deg: FloatArray,
    gyro_part_deg: FloatArray,
    mag_cutoff_hz: float,
    gyro_cutoff_hz: float,
) -> Figure:
    """The complementary filter: magnitude responses, and the two parts of the heading."""
    fig = new_figure(11.0, 7.0)
    ax_f, ax_t = fig.subplots(2, 1)
    ax_f.semilogx(f_hz, lowpass_gain, label=f"low-pass on magnetometer ({mag_cutoff_hz:g} Hz)")
    ax_f.semilogx(f_hz, highpass_gain, label=f"high-pass on gyro ({gyro_cutoff_hz:g} Hz)")
    ax_f.semilogx(f_hz, lowpass_gain + highpass_gain, "k--", label="sum")
    ax_f.set_xlabel("frequency, Hz")
    ax_f.set_ylabel("gain (zero phase)")
    ax_f.set_ylim(-0.05, 1.15)
    ax_f.grid(True, which="both", alpha=0.3)
    ax_f.legend(fontsize=8)
    ax_f.set_title("Filter responses")
    tt, mp, gp = thin(t_s, mag_part_deg, gyro_part_deg)
    ax_t.plot(tt, mp, lw=1, label="low-passed magnetometer heading")
    ax_t.plot(tt, mp + gp, lw=1, label="complementary = low-passed magnetometer + high-passed gyro")
    ax_t.set_xlabel("time since the first message, s")
    ax_t.set_ylabel("heading (unwrapped), °")
    ax_t.grid(True, alpha=0.3)
    ax_t.legend(fontsize=8)
    return fig


def velocity_figure(
    t_s: FloatArray,
    integrated_mps: FloatArray,
    corrected_mps: FloatArray,
    gps_t_s: FloatArray,
    gps_mps: FloatArray,
    rest: BoolArray,
) -> Figure:
    """Forward velocity before and after correction, and the GPS speed."""
    fig = new_figure(11.0, 7.0)
    ax_b, ax_a = fig.subplots(2, 1, sharex=True)
    top = float(np.nanmax(gps_mps)) * 1.3 + 1.0 if gps_mps.size else 30.0
    for ax in (ax_b, ax_a):
        _shade(ax, t_s, rest, "stationary (bias, zero velocity)")
        ax.plot(gps_t_s, gps_mps, ".", ms=3, color="tab:orange", label="GPS speed")
        ax.set_ylabel("forward speed, m/s")
        ax.grid(True, alpha=0.3)
    tt, vi, vc = thin(t_s, integrated_mps, corrected_mps)
    ax_b.plot(tt, vi, lw=1, color="tab:red", label="integrated accelerometer (bias removed)")
    ax_b.set_ylim(min(-5.0, float(np.nanmin(vi)) * 1.05), max(top, float(np.nanmax(vi)) * 1.05))
    ax_b.set_title("Before correction")
    ax_a.plot(tt, vc, lw=1, color="tab:blue", label="corrected (zero-velocity updates, ≥ 0)")
    ax_a.set_ylim(-1.0, top)
    ax_a.set_title("After correction")
    ax_a.set_xlabel("time since the first message, s")
    for ax in (ax_b, ax_a):
        ax.legend(loc="upper right", fontsize=8)
    return fig


def omega_xdot_figure(
    t_s: FloatArray,
    omega_xdot: FloatArray,
    y_obs: FloatArray,
    use: BoolArray,
    correlation: float,
    rms: float,
) -> Figure:
    """ω·Ẋ against the observed lateral acceleration: over time and as a scatter."""
    fig = new_figure(11.0, 7.5)
    grid = fig.add_gridspec(2, 3)
    ax_t = fig.add_subplot(grid[0, :])
    ax_s = fig.add_subplot(grid[1, 0])
    ax_r = fig.add_subplot(grid[1, 1:])
    tt, wx, yo = thin(t_s, omega_xdot, y_obs)
    ax_t.plot(tt, yo, lw=1, label="ÿ_obs (lateral accelerometer)")
    ax_t.plot(tt, wx, lw=1, label="ω·Ẋ (yaw rate × forward speed)")
    ax_t.set_xlabel("time since the first message, s")
    ax_t.set_ylabel("m/s²")
    ax_t.grid(True, alpha=0.3)
    ax_t.legend(fontsize=8)
    ax_t.set_title(f"ω·Ẋ and ÿ_obs: correlation {correlation:.3f}, RMS difference {rms:.3f} m/s²")
    p, q = thin(omega_xdot[use], y_obs[use])
    ax_s.plot(p, q, ".", ms=1, alpha=0.4)
    lim = float(np.nanmax(np.abs(np.concatenate([p, q])))) if p.size else 1.0
    ax_s.plot([-lim, lim], [-lim, lim], "k--", lw=1, label="1:1")
    ax_s.set_xlabel("ω·Ẋ, m/s²")
    ax_s.set_ylabel("ÿ_obs, m/s²")
    ax_s.set_aspect("equal", adjustable="datalim")
    ax_s.grid(True, alpha=0.3)
    ax_s.legend(fontsize=8)
    tr, dr = thin(t_s, y_obs - omega_xdot)
    ax_r.plot(tr, dr, lw=0.8, color="tab:gray")
    ax_r.set_xlabel("time since the first message, s")
    ax_r.set_ylabel("ÿ_obs − ω·Ẋ, m/s²")
    ax_r.grid(True, alpha=0.3)
    return fig


def x_c_figure(
    omega_dot: FloatArray,
    residual: FloatArray,
    use: BoolArray,
    x_c_m: float,
    se_m: float,
    intercept: float,
) -> Figure:
    """The x_c fit: ÿ_obs − ω·Ẋ against ω̇ with the least-squares line."""
    fig = new_figure(7.0, 5.5)
    ax = fig.subplots()
    x, y = thin(omega_dot[use], residual[use])
    ax.plot(x, y, ".", ms=1.5, alpha=0.4, label="samples while moving")
    if x.size and np.isfinite(x_c_m):
        xs = np.linspace(float(x.min()), float(x.max()), 2)
        ax.plot(xs, x_c_m * xs + intercept, "r-", label=f"x_c = {x_c_m:.3f} ± {se_m:.3f} m")
    ax.set_xlabel("ω̇ (yaw acceleration), rad/s²")
    ax.set_ylabel("ÿ_obs − ω·Ẋ, m/s²")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("x_c: the IMU's offset ahead of the centre of rotation")
    return fig


def dead_reckoning_figure(
    dr_en_m: FloatArray,
    gps_en_m: FloatArray,
    err_t_s: FloatArray,
    err_m: FloatArray,
    within_m: float,
    within_s: float,
) -> Figure:
    """Dead reckoning against GPS: the tracks, and the distance between them over time."""
    fig = new_figure(12.0, 6.0)
    ax_m, ax_e = fig.subplots(1, 2, width_ratios=[1.2, 1.0])
    ax_m.plot(gps_en_m[:, 0], gps_en_m[:, 1], ".", ms=2.5, color="tab:orange", label="GPS")
    e, n = thin(dr_en_m[:, 0], dr_en_m[:, 1])
    ax_m.plot(e, n, lw=1.2, color="tab:blue", label="dead reckoning")
    ax_m.plot([0.0], [0.0], "k*", ms=10, label="start (origin)")
    ax_m.set_aspect("equal", adjustable="datalim")
    ax_m.set_xlabel("east, m")
    ax_m.set_ylabel("north, m")
    ax_m.grid(True, alpha=0.3)
    ax_m.legend(fontsize=8)
    ax_e.semilogy(err_t_s, np.maximum(err_m, 1e-2), lw=1)
    ax_e.axhline(within_m, color="r", lw=1, ls="--", label=f"{within_m:g} m")
    ax_e.axvline(
        within_s, color="k", lw=1, ls=":", label=f"within {within_m:g} m until {within_s:.1f} s"
    )
    ax_e.set_xlabel("time since the first message, s")
    ax_e.set_ylabel("|dead reckoning − GPS|, m")
    ax_e.grid(True, which="both", alpha=0.3)
    ax_e.legend(fontsize=8)
    fig.suptitle("Dead reckoning (corrected speed along the complementary heading) against GPS")
    return fig


def trajectory_figure(
    en_m: FloatArray,
    used_en_m: FloatArray,
    withheld_en_m: FloatArray,
    rejected_en_m: FloatArray,
    outage_tracks: Sequence[FloatArray],
) -> Figure:
    """The usable estimate: GPS where available, dead reckoning from the last fix elsewhere."""
    fig = new_figure(8.0, 7.0)
    ax = fig.subplots()
    e, n = thin(en_m[:, 0], en_m[:, 1])
    ax.plot(e, n, lw=1, color="tab:blue", label="estimate (trajectory.csv)")
    ax.plot(used_en_m[:, 0], used_en_m[:, 1], ".", ms=2.5, color="tab:orange", label="GPS used")
    plot_withheld(ax, withheld_en_m, "GPS withheld (outage)")
    if len(rejected_en_m):
        ax.plot(
            rejected_en_m[:, 0],
            rejected_en_m[:, 1],
            "o",
            ms=5,
            mfc="none",
            color="k",
            label="GPS left out (gate)",
        )
    for i, track in enumerate(outage_tracks):
        ax.plot(
            track[:, 0],
            track[:, 1],
            lw=2.0,
            color="tab:red",
            alpha=0.6,
            label="dead reckoning in outages" if i == 0 else None,
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east, m")
    ax.set_ylabel("north, m")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Baseline estimate of the IMU's track")
    return fig
