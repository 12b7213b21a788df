"""Figures of the smoother's run folder: trajectories with a zoom, GNSS residuals, biases,
speed, uncertainty, outages, errors.

Pure drawing on the Agg canvas (see :mod:`gnss_ins.report.figures`); inputs are arrays in
one ENU frame, times in seconds from the first message.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from numpy.typing import NDArray

from gnss_ins.report.figures import FIGURE_WIDTH_IN, LEGEND_FONT, new_figure, plot, plot_withheld

FloatArray = NDArray[np.float64]

# Each estimator's look on every figure: the smoother on top of the baseline (which would
# otherwise hide it: its errors are larger, its line wanders over the smoother's), the truth
# as a thin dashed line between them.
STYLES: dict[str, dict[str, object]] = {
    "smoother": {"color": "tab:blue", "zorder": 3.0},
    "baseline": {"color": "tab:orange", "zorder": 2.0, "alpha": 0.85},
    "truth": {"color": "k", "zorder": 2.5, "ls": "--", "lw": 0.9},
}


def style(label: str) -> dict[str, object]:
    """The line properties of an estimator's (label's) curves; nothing for other labels."""
    return dict(STYLES.get(label, {}))


def _line(ax: Axes, x: FloatArray, y: FloatArray, who: str, fmt: str = "", **kw: object) -> None:
    """One estimator's curve through :func:`~gnss_ins.report.figures.plot` in its style,
    labelled with its name (``kw`` wins over both)."""
    plot(ax, x, y, fmt, **{"label": who, **style(who), **kw})


def overlay_figure(
    tracks: Sequence[tuple[str, FloatArray]],
    fixes_en_m: FloatArray,
    withheld_en_m: FloatArray,
) -> Figure:
    """Trajectories (label, (N, 2) east/north) over the GNSS fixes."""
    fig = new_figure(8.0, 7.0)
    ax = fig.subplots()
    ax.plot(fixes_en_m[:, 0], fixes_en_m[:, 1], ".", ms=2.5, color="0.6", label="GNSS fixes used")
    plot_withheld(ax, withheld_en_m, "GNSS withheld (outage)")
    for label, en in tracks:
        _line(ax, en[:, 0], en[:, 1], label, lw=1.2)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.legend(loc="best", fontsize=LEGEND_FONT)
    ax.grid(True, alpha=0.3)
    fig.suptitle("Trajectories of the IMU")
    return fig


def shade_outages(ax: Axes, outages: Sequence[tuple[float, float]]) -> None:
    """The GPS outage windows ((start, length) in s) as light grey bands."""
    for start, length in outages:
        ax.axvspan(start, start + length, color="0.9", lw=0)


def series_figure(
    t_s: FloatArray,
    series: Sequence[tuple[str, FloatArray]],
    ylabel: str,
    title: str,
    outages: Sequence[tuple[float, float]] = (),
) -> Figure:
    """Several time series on one axis, outage windows shaded."""
    fig = new_figure(FIGURE_WIDTH_IN, 4.5)
    ax = fig.subplots()
    shade_outages(ax, outages)
    for label, y in series:
        _line(ax, t_s[: len(y)], y, label, lw=1.0)
    ax.set_xlabel("time since the first message (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=LEGEND_FONT)
    fig.suptitle(title)
    return fig


def _zoom_box(ax: Axes, centre_en_m: FloatArray, half_m: float) -> None:
    e, n = float(centre_en_m[0]), float(centre_en_m[1])
    ax.add_patch(
        Rectangle((e - half_m, n - half_m), 2 * half_m, 2 * half_m, fill=False, ec="k", lw=1.0)
    )


def _fixes(ax: Axes, fixes: FixSets, zoom: bool = False) -> None:
    """The fixes by kind; in a zoom the used ones as hollow circles above the tracks (small
    grey dots there would vanish under the lines)."""
    if zoom:
        plot(
            ax,
            fixes.used[:, 0],
            fixes.used[:, 1],
            "o",
            ms=5,
            mfc="none",
            mew=1.0,
            color="0.3",
            zorder=4.0,
            label="GNSS fix used",
        )
    else:
        plot(
            ax, fixes.used[:, 0], fixes.used[:, 1], ".", ms=2.5, color="0.6", label="GNSS fix used"
        )
    plot_withheld(ax, fixes.withheld, "GNSS withheld (outage)")
    if len(fixes.downweighted):
        dw = fixes.downweighted
        ax.plot(
            dw[:, 0],
            dw[:, 1],
            "d",
            ms=4,
            mfc="none",
            color="tab:purple",
            zorder=4.0,
            label="down-weighted (robust)",
        )
    if len(fixes.rejected):
        rj = fixes.rejected
        ax.plot(
            rj[:, 0],
            rj[:, 1],
            "o",
            ms=6,
            mfc="none",
            color="k",
            zorder=4.0,
            label="rejected (gross error)",
        )


@dataclass(frozen=True)
class FixSets:
    """GNSS fixes (east, north in m) by what the smoother did with them."""

    used: FloatArray
    withheld: FloatArray
    rejected: FloatArray
    downweighted: FloatArray


def trajectory_zoom_figure(
    tracks: Sequence[tuple[str, FloatArray]],
    fixes: FixSets,
    zoom_centre_en_m: FloatArray | None,
    zoom_half_m: float,
    zoom_title: str,
) -> Figure:
    """The whole drive (left) and a square zoom around ``zoom_centre_en_m`` (right)."""
    zoom = zoom_centre_en_m is not None
    fig = new_figure(FIGURE_WIDTH_IN, 5.8 if zoom else 8.0, titled_panels=zoom)
    axes = fig.subplots(1, 2 if zoom else 1, squeeze=False)[0]
    for k, ax in enumerate(axes):
        _fixes(ax, fixes, zoom=k == 1)
        for label, en in tracks:
            _line(ax, en[:, 0], en[:, 1], label, lw=1.2 if k == 0 else 1.6)
        ax.set_xlabel("east, m")
        ax.set_ylabel("north, m")
        ax.grid(True, alpha=0.3)
    axes[0].set_aspect("equal", adjustable="datalim")
    if zoom:
        axes[0].set_title("The whole drive")
    axes[0].legend(loc="best", fontsize=LEGEND_FONT, markerscale=2)
    if zoom and zoom_centre_en_m is not None:
        _zoom_box(axes[0], zoom_centre_en_m, zoom_half_m)
        az = axes[1]
        ze, zn = float(zoom_centre_en_m[0]), float(zoom_centre_en_m[1])
        az.set_xlim(ze - zoom_half_m, ze + zoom_half_m)
        az.set_ylim(zn - zoom_half_m, zn + zoom_half_m)
        az.set_aspect("equal", adjustable="box")
        az.set_title(zoom_title, fontsize=10)
        az.legend(loc="best", fontsize=LEGEND_FONT)
    fig.suptitle("Trajectories of the IMU over the GNSS fixes")
    return fig


def residuals_figure(
    t_s: FloatArray,
    residual_enu_m: FloatArray,
    kind: Sequence[str],
    outages: Sequence[tuple[float, float]] = (),
) -> Figure:
    """GNSS fix minus the smoothed antenna over time: east / north, and up.

    ``kind`` per fix: "used" (dots), "down-weighted" (diamonds), "rejected" (circles) or
    "withheld" (crosses), coloured by axis. The axes are scaled to the used fixes; a fix
    beyond them is drawn at the edge (clipped).
    """
    kinds = np.asarray(kind)
    fig = new_figure(FIGURE_WIDTH_IN, 6.5)
    ax_h, ax_v = fig.subplots(2, 1, sharex=True)
    used = kinds == "used"
    for ax, cols, labels in ((ax_h, (0, 1), ("east", "north")), (ax_v, (2,), ("up",))):
        shade_outages(ax, outages)
        ref = residual_enu_m[used][:, list(cols)]
        ref = ref[np.isfinite(ref)]
        lim = 1.4 * float(np.percentile(np.abs(ref), 99.5)) if ref.size else 5.0
        lim = max(lim, 0.5)
        colors = ("tab:blue", "tab:orange")
        for c, lab, color in zip(cols, labels, colors, strict=False):
            plot(ax, t_s[used], residual_enu_m[used, c], ".", ms=2.5, color=color, label=lab)
        styles = {"down-weighted": "d", "rejected": "o", "withheld": "x"}
        for name, marker in styles.items():
            sel = kinds == name
            if not sel.any():
                continue
            for k, (c, color) in enumerate(zip(cols, colors, strict=False)):
                r = np.clip(residual_enu_m[sel, c], -lim, lim)
                ax.plot(
                    t_s[sel],
                    r,
                    marker,
                    ms=4.5,
                    mfc="none",
                    color=color,
                    label=f"{name} ({int(sel.sum())})" if k == len(cols) - 1 else None,
                )
        ax.set_ylim(-lim, lim)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=LEGEND_FONT, ncol=3, markerscale=2)
    ax_h.set_ylabel("horizontal residual, m")
    ax_v.set_ylabel("vertical residual, m")
    ax_v.set_xlabel("time since the first message, s")
    fig.suptitle("GNSS residuals: fix − smoothed antenna (outages shaded)")
    return fig


def bias_figure(
    t_s: FloatArray,
    accel_mps2: FloatArray,
    accel_sigma_mps2: FloatArray | None,
    gyro_degps: FloatArray,
    gyro_sigma_degps: FloatArray | None,
) -> Figure:
    """The smoothed IMU biases per axis over time with their ±1σ bands."""
    fig = new_figure(FIGURE_WIDTH_IN, 6.5)
    ax_a, ax_g = fig.subplots(2, 1, sharex=True)
    for ax, b, sig, unit in (
        (ax_a, accel_mps2, accel_sigma_mps2, "accelerometer bias, m/s²"),
        (ax_g, gyro_degps, gyro_sigma_degps, "gyro bias, °/s"),
    ):
        for k, axis in enumerate("xyz"):
            line = plot(ax, t_s, b[:, k], lw=1.1, label=f"{axis}")
            if sig is not None:
                ax.fill_between(
                    t_s,
                    b[:, k] - sig[:, k],
                    b[:, k] + sig[:, k],
                    color=line.get_color(),
                    alpha=0.18,
                    lw=0,
                )
        ax.set_ylabel(unit)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=LEGEND_FONT, ncol=3)
    ax_g.set_xlabel("time since the first message, s")
    fig.suptitle("IMU biases (IMU axes) with ±1σ bands from the marginals")
    return fig


def speed_figure(
    t_s: FloatArray,
    speeds_mps: Sequence[tuple[str, FloatArray, FloatArray]],
    gps_t_s: FloatArray,
    gps_mps: FloatArray,
    outages: Sequence[tuple[float, float]] = (),
) -> Figure:
    """Horizontal speed of each estimate ((label, t, speed)) and between GNSS fixes."""
    fig = new_figure(FIGURE_WIDTH_IN, 4.5)
    ax = fig.subplots()
    shade_outages(ax, outages)
    plot(ax, gps_t_s, gps_mps, ".", ms=3, color="0.45", zorder=3.5, label="between GNSS fixes")
    for label, t, v in speeds_mps:
        _line(ax, t, v, label, lw=1.0)
    ax.set_xlabel("time since the first message, s")
    ax.set_ylabel("horizontal speed, m/s")
    ax.set_ylim(bottom=-0.5)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=LEGEND_FONT)
    fig.suptitle("Speed (outages shaded)")
    return fig


def uncertainty_figure(
    t_s: FloatArray,
    sigma_en_m: FloatArray,
    sigma_heading_deg: FloatArray,
    outages: Sequence[tuple[float, float]] = (),
) -> Figure:
    """Per-state 1σ: east and north (m) above, heading (°) below."""
    fig = new_figure(FIGURE_WIDTH_IN, 6.0)
    ax_p, ax_h = fig.subplots(2, 1, sharex=True)
    for ax in (ax_p, ax_h):
        shade_outages(ax, outages)
        ax.grid(True, alpha=0.3)
    plot(ax_p, t_s, sigma_en_m[:, 0], lw=1.0, label="east")
    plot(ax_p, t_s, sigma_en_m[:, 1], lw=1.0, label="north")
    ax_p.set_ylabel("position 1σ, m")
    ax_p.set_ylim(bottom=0)
    ax_p.legend(loc="upper right", fontsize=LEGEND_FONT)
    plot(ax_h, t_s, sigma_heading_deg, lw=1.0, color="tab:green")
    ax_h.set_ylabel("heading 1σ, °")
    ax_h.set_ylim(bottom=0)
    ax_h.set_xlabel("time since the first message, s")
    fig.suptitle("Uncertainty from the marginal covariances (outages shaded)")
    return fig


def outage_figure(
    title: str,
    tracks: Sequence[tuple[str, FloatArray]],
    withheld_en_m: FloatArray,
    fixes_en_m: FloatArray,
    errors: Sequence[tuple[str, FloatArray, FloatArray]],
) -> Figure:
    """One GPS outage: the tracks over the withheld fixes (left), and each estimator's
    distance to every withheld fix over time ((label, t, error), right)."""
    fig = new_figure(FIGURE_WIDTH_IN, 5.0)
    ax_m, ax_e = fig.subplots(1, 2, width_ratios=[1.0, 1.2])
    ax_m.plot(
        fixes_en_m[:, 0],
        fixes_en_m[:, 1],
        "o",
        ms=4,
        mfc="none",
        color="0.3",
        zorder=4.0,
        label="GNSS fix used",
    )
    plot_withheld(ax_m, withheld_en_m, "withheld fix")
    for label, en in tracks:
        _line(ax_m, en[:, 0], en[:, 1], label, lw=1.4)
    ax_m.set_aspect("equal", adjustable="datalim")
    ax_m.set_xlabel("east, m")
    ax_m.set_ylabel("north, m")
    ax_m.grid(True, alpha=0.3)
    ax_m.legend(loc="best", fontsize=LEGEND_FONT)
    for label, t, e in errors:
        _line(ax_e, t, e, label, ".-", ms=3, lw=1.0, label=f"{label} (max {np.max(e):.2f} m)")
    ax_e.set_xlabel("time since the first message, s")
    ax_e.set_ylabel("distance to the withheld fix, m")
    ax_e.set_ylim(bottom=0)
    ax_e.grid(True, alpha=0.3)
    ax_e.legend(loc="upper left", fontsize=LEGEND_FONT)
    fig.suptitle(title)
    return fig
