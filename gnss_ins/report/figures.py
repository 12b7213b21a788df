"""The figures of the calibration and the baseline (matplotlib, Agg canvas, PNG files), and
what every figure of every report shares: the canvas, the line that draws only what its
pixels can show, and how figures are saved.

Only this package imports matplotlib. Figures are built on :class:`matplotlib.figure.Figure`
with an Agg canvas (no pyplot, no global state, no display needed) from plain arrays (and
a :class:`~gnss_ins.calib.magcal.MagCalibration`), so the package knows nothing of the
estimators that feed it. Units are in the axis labels:
field in µT (inputs in tesla), headings in degrees clockwise from true north, time in
seconds since the drive's first message.

Lines of many samples (an hour at 40 Hz is 144 000) are drawn through :func:`plot`: at draw
time, in the output's own pixels, each run of consecutive samples that falls in one column
(half a pixel wide) is reduced to its first, last, lowest and highest sample
(:func:`pixel_decimate`), which draws the same pixels up to anti-aliasing; markers keep one
sample per cell. The resolution is the
file's (``--figure-dpi``; for svg/pdf that DPI too), so a zoomed axis or a paper figure
loses nothing.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backend_bases import RendererBase
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import NDArray

from gnss_ins.calib.magcal import MagCalibration, ellipse_points
from gnss_ins.report.html import Image
from gnss_ins.report.settings import DEFAULT_DPI, FIGURE_FORMATS, SCREEN_DPI, FigureSettings

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

UT = 1e6  # tesla → µT
FIGURE_WIDTH_IN = 11.0  # every report figure: 1100 px at SCREEN_DPI, the page's width
LEGEND_FONT = 8
__all__ = ["DEFAULT_DPI", "FIGURE_FORMATS", "SCREEN_DPI", "FigureSettings", "save_figure"]


# Margins of every figure, inches: room for tick labels and an axis label on the left and at
# the bottom, a title above. Fixed margins instead of matplotlib's constrained layout, which
# measures every text before each save: that measuring cost more than all the drawing.
MARGIN_LEFT_IN = 0.85
MARGIN_RIGHT_IN = 0.25
MARGIN_BOTTOM_IN = 0.6
MARGIN_TOP_IN = 0.6
SPACE_BETWEEN = 0.32  # between panels: the fraction of a panel's width or height


def new_figure(
    width_in: float = FIGURE_WIDTH_IN, height_in: float = 6.0, *, titled_panels: bool = False
) -> Figure:
    """An empty figure on an Agg canvas, with the fixed margins (``fig.subplots`` and
    ``fig.add_gridspec`` place their panels inside them). ``titled_panels``: room above
    for a figure title over the panels' own titles."""
    fig = Figure(figsize=(width_in, height_in))
    top_in = MARGIN_TOP_IN + (0.3 if titled_panels else 0.0)
    fig.subplots_adjust(
        left=MARGIN_LEFT_IN / width_in,
        right=1.0 - MARGIN_RIGHT_IN / width_in,
        bottom=MARGIN_BOTTOM_IN / height_in,
        top=1.0 - top_in / height_in,
        wspace=SPACE_BETWEEN,
        hspace=SPACE_BETWEEN + 0.1,
    )
    FigureCanvasAgg(fig)
    return fig


# -- drawing only what the pixels show -----------------------------------------------------


def pixel_decimate(px: FloatArray, py: FloatArray, *, connected: bool, marked: bool) -> IntArray:
    """The samples (indices, increasing) that draw the same pixels as all of them.

    Args:
        px, py: the samples in output pixels (display coordinates: x right, y up).
        connected: the samples are joined by a line: of each run of consecutive samples in
            one pixel column keep the first, the last, the lowest and the highest (the line
            covers the same pixels; its ends join the neighbouring columns as before). A
            non-finite sample breaks the line and is kept.
        marked: a marker is drawn at each sample: keep the first sample in each pixel cell.

    With both, the union. A polyline's extremes are never lost: every local minimum and
    maximum of y within a column is one of the kept samples.
    """
    n = len(px)
    if n <= 4:
        return np.arange(n)
    finite = np.isfinite(px) & np.isfinite(py)
    col = np.floor(np.where(finite, px, 0.0))
    keep: list[IntArray] = []
    if connected:
        start = np.ones(n, dtype=bool)
        start[1:] = (col[1:] != col[:-1]) | ~finite[1:] | ~finite[:-1]
        first = np.flatnonzero(start)
        count = np.diff(np.append(first, n))
        run = np.repeat(np.arange(len(first)), count)
        order = np.lexsort((np.where(finite, py, 0.0), run))  # by run, then by y
        keep += [first, first + count - 1, order[first], order[first + count - 1]]
    if marked:
        idx = np.flatnonzero(finite)
        cell = np.column_stack([col[idx], np.floor(py[idx])])
        _, at = np.unique(cell, axis=0, return_index=True)
        keep.append(idx[at])
    return np.unique(np.concatenate(keep)) if keep else np.arange(n)


# Columns per output pixel: at 2, the anti-aliased edges of a thinned 1-pt line differ from
# the whole line's in 0.6 % of the pixels (by more than a quarter of full scale), at 1 in
# 0.9 % (matplotlib's own path simplification: 0.8 %); ≤ 8 samples per pixel column.
OVERSAMPLE = 2.0
# The resolution (dots per inch) the figure being saved is written at; vector outputs draw
# in points (72 per inch) but are thinned to this.
_RESOLUTION_DPI: ContextVar[float | None] = ContextVar("resolution_dpi", default=None)


class PixelLine(Line2D):
    """A :class:`~matplotlib.lines.Line2D` that hands the renderer only the samples its
    pixels can show (:func:`pixel_decimate`), decided at each draw; the data stay whole."""

    def draw(self, renderer: RendererBase) -> None:
        x = np.asarray(self.get_xdata(orig=True), dtype=np.float64)
        y = np.asarray(self.get_ydata(orig=True), dtype=np.float64)
        if not self.get_visible() or len(x) <= 4:
            super().draw(renderer)
            return
        dpi = float(np.asarray(renderer.points_to_pixels(72.0)))  # renderer pixels per inch
        scale = OVERSAMPLE * max(1.0, (_RESOLUTION_DPI.get() or dpi) / dpi)
        xy = self.get_transform().transform(np.column_stack([x, y])) * scale
        keep = pixel_decimate(
            xy[:, 0],
            xy[:, 1],
            connected=self.get_linestyle() not in ("None", " ", ""),
            marked=self.get_marker() not in ("None", " ", "", None),
        )
        if len(keep) == len(x):
            super().draw(renderer)
            return
        self.set_data(x[keep], y[keep])
        try:
            super().draw(renderer)
        finally:
            self.set_data(x, y)


def plot(ax: Axes, x: Any, y: Any, fmt: str = "", **kwargs: Any) -> Line2D:
    """``ax.plot(x, y, fmt, **kwargs)`` for one line of many samples, drawn as a
    :class:`PixelLine`: the same look, the colour cycle and the axis limits as ``ax.plot``."""
    (template,) = ax.plot(x, y, fmt, **kwargs) if fmt else ax.plot(x, y, **kwargs)
    line = PixelLine(template.get_xdata(orig=True), template.get_ydata(orig=True))
    line.update_from(template)
    line.set_zorder(template.get_zorder())
    template.remove()
    ax.add_line(line)
    return line


# -- saving --------------------------------------------------------------------------------


@contextmanager
def _resolution(dpi: float) -> Iterator[None]:
    token = _RESOLUTION_DPI.set(dpi)
    try:
        yield
    finally:
        _RESOLUTION_DPI.reset(token)


def _png_bytes(fig: Figure, dpi: float) -> bytes:
    """The figure drawn at ``dpi`` as a PNG file's bytes (:func:`png_bytes`)."""
    buf = io.BytesIO()
    with _resolution(dpi):  # the pixels, as savefig draws them
        fig.savefig(buf, dpi=dpi, format="raw")
    width = int(fig.get_figwidth() * dpi)  # as the Agg canvas sizes its buffer
    rgba = np.frombuffer(buf.getbuffer(), dtype=np.uint8)
    if width <= 0 or rgba.size % (4 * width):
        raise ValueError(f"a {rgba.size}-byte RGBA buffer is not {width} pixels wide")
    return png_bytes(rgba.reshape(-1, width, 4))


def png_bytes(rgba: NDArray[np.uint8]) -> bytes:
    """An (H, W, 4) image as PNG (RFC 2083): RGB when every pixel is opaque (a figure's
    are), no row filter, zlib level 1. Against Pillow's PNG at level 1 (adaptive filters,
    RGBA) as savefig writes it: half the time (6 report figures: 0.06 s, was 0.11 s) and
    15 % smaller; level 6 would be 25 % smaller again at three times the time."""
    h, w, _ = rgba.shape
    opaque = bool((rgba[..., 3] == 255).all())
    pixels = rgba[..., :3] if opaque else rgba
    rows = np.zeros((h, 1 + pixels.shape[1] * pixels.shape[2]), dtype=np.uint8)
    rows[:, 1:] = pixels.reshape(h, -1)  # each row: filter type 0 (none), then its bytes
    header = struct.pack(">IIBBBBB", w, h, 8, 2 if opaque else 6, 0, 0, 0)
    return b"".join(
        [
            b"\x89PNG\r\n\x1a\n",
            _png_chunk(b"IHDR", header),
            _png_chunk(b"IDAT", zlib.compress(rows.tobytes(), 1)),
            _png_chunk(b"IEND", b""),
        ]
    )


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    crc = zlib.crc32(kind + data)
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def save_figure(fig: Figure, path: Path, settings: FigureSettings | None = None) -> Image:
    """Write ``fig`` to ``path`` (its suffix replaced by the format's) and return the image
    the report page shows: a PNG at :data:`SCREEN_DPI` (the file itself with the default
    settings; drawn again for the page when the file is at another DPI, and for a pdf also
    written beside it as ``NAME.png``), or the SVG file itself."""
    st = settings or FigureSettings()
    out = path.with_suffix(f".{st.fmt}")
    if st.fmt == "png":
        data = _png_bytes(fig, st.dpi)
        out.write_bytes(data)
        if st.dpi != SCREEN_DPI:
            data = _png_bytes(fig, SCREEN_DPI)
        return Image(data, "image/png", out)
    with _resolution(st.dpi):
        fig.savefig(out, dpi=st.dpi, format=st.fmt, metadata=_METADATA[st.fmt])
    if st.fmt == "svg":
        return Image(out.read_bytes(), "image/svg+xml", out)
    data = _png_bytes(fig, SCREEN_DPI)
    path.with_suffix(".png").write_bytes(data)
    return Image(data, "image/png", out)


# no creation date in svg and pdf: the same run gives the same files
_METADATA: dict[str, dict[str, str | None]] = {
    "svg": {"Date": None},
    "pdf": {"CreationDate": None},
}


def plot_withheld(ax: Axes, en_m: FloatArray, label: str) -> None:
    """Fixes withheld by an outage (east, north), as red crosses; nothing if there are none."""
    if len(en_m):
        ax.plot(en_m[:, 0], en_m[:, 1], "x", ms=4, color="tab:red", label=label)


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
    used: BoolArray | None = None,
) -> Figure:
    """Raw and corrected magnetometer x–y with the fitted ellipse and the target circle.

    Args:
        raw_t, corrected_t: (N, ≥2) field samples, tesla (x forward, y left).
        ellipse_t: (K, 2) points of the fitted ellipse, tesla.
        radius_t: the corrected circle's radius, tesla.
        title: the figure title.
        other_ellipse_t, other_label: a second ellipse for comparison (the lab's method).
        used: (N,) the samples the fit used; the others (at rest, outliers) are drawn as
            grey crosses. None: every sample counts as used.
    """
    fig = new_figure(FIGURE_WIDTH_IN, 5.5, titled_panels=True)
    ax_raw, ax_cor = fig.subplots(1, 2)
    use = np.ones(len(raw_t), dtype=bool) if used is None else np.asarray(used, dtype=bool)
    left_out = int((~use).sum())
    for ax, xy, color, label in (
        (ax_raw, raw_t, "tab:blue", "measured, used in the fit"),
        (ax_cor, corrected_t, "tab:green", "corrected, used in the fit"),
    ):
        plot(ax, xy[use, 0] * UT, xy[use, 1] * UT, ".", ms=1.5, color=color, label=label)
        if left_out:
            plot(
                ax,
                xy[~use, 0] * UT,
                xy[~use, 1] * UT,
                "x",
                ms=3,
                color="0.45",
                zorder=3.0,
                label=f"left out of the fit ({left_out}: at rest or outliers)",
            )
    ax_raw.plot(ellipse_t[:, 0] * UT, ellipse_t[:, 1] * UT, "r-", lw=1.5, label="ellipse fit")
    if other_ellipse_t is not None:
        ax_raw.plot(
            other_ellipse_t[:, 0] * UT, other_ellipse_t[:, 1] * UT, "k--", lw=1, label=other_label
        )
    a = np.linspace(0.0, 2.0 * np.pi, 361)
    r = radius_t * UT
    ax_cor.plot(r * np.cos(a), r * np.sin(a), "r-", lw=1.5, label=f"circle r = {r:.1f} µT")
    for ax, name in ((ax_raw, "raw"), (ax_cor, "calibrated")):
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("field x (forward), µT")
        ax.set_ylabel("field y (left), µT")
        ax.set_title(name)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="center", fontsize=LEGEND_FONT, markerscale=3)  # inside the ring
    fig.suptitle(title)
    return fig


def magcal_figure(field_t: FloatArray, cal: MagCalibration, what: str) -> Figure:
    """:func:`calibration_figure` of a calibration, with the other 2-D method's ellipse and
    the samples the fit left out marked (when the calibration was fitted to ``field_t``)."""
    other_name = "min-max" if cal.method != "min-max" else "ellipse"
    other = cal.details.get("comparison", {}).get(other_name)
    other_pts = (
        ellipse_points(other["hard_iron_t"], other["semi_axes_t"], other["rotation_deg"] or 0.0)
        if other
        else None
    )
    used = cal.used_in_fit
    return calibration_figure(
        field_t,
        cal.correct(field_t),
        cal.ellipse_points(),
        cal.radius_t,
        f"Magnetometer calibration ({cal.method}) on {what}",
        other_pts,
        f"{other_name} method",
        used if used is not None and len(used) == len(field_t) else None,
    )


def same_turn_deg(reference_deg: FloatArray, heading_deg: FloatArray) -> FloatArray:
    """``heading_deg`` moved by whole turns to lie within ±180° of ``reference_deg`` (an
    unwrapped heading): a wrapped heading drawn beside an unwrapped one, without jumps."""
    out: FloatArray = heading_deg + 360.0 * np.round((reference_deg - heading_deg) / 360.0)
    return out


def heading_figure(
    t_s: FloatArray,
    headings_deg: Mapping[str, FloatArray],
    course_t_s: FloatArray,
    course_deg: FloatArray,
) -> Figure:
    """One panel per heading estimate over the GPS course (moved to the estimate's turn at
    each fix: :func:`same_turn_deg`).

    ``headings_deg``: each estimate unwrapped (continuous through 0/360°, so no jumps)."""
    fig = new_figure(FIGURE_WIDTH_IN, 2.2 * len(headings_deg) + 0.6)
    axes = fig.subplots(len(headings_deg), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (name, h) in zip(axes, headings_deg.items(), strict=True):
        hu = np.asarray(h, dtype=np.float64)
        plot(ax, t_s, hu, "-", lw=1.0, color="tab:blue", label=name)
        if len(course_t_s):
            c = same_turn_deg(np.interp(course_t_s, t_s, hu), course_deg)
            ax.plot(course_t_s, c, ".", ms=2.5, color="tab:orange", label="GPS course")
        ax.set_ylabel("heading, ° (unwrapped)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=LEGEND_FONT, markerscale=4)
    axes[-1].set_xlabel("time since the first message, s")
    fig.suptitle(
        "Heading estimates (true north, clockwise; unwrapped: +360° is one more turn "
        "clockwise) and the GPS course while moving"
    )
    return fig


def heading_error_figure(
    course_t_s: FloatArray, errors_deg: Mapping[str, FloatArray], limit_deg: float = 60.0
) -> Figure:
    """Each heading estimate minus the GPS course, wrapped to (−180, 180]; an error beyond
    ±``limit_deg`` is drawn at the edge. The first estimate is drawn on top of the others."""
    fig = new_figure(FIGURE_WIDTH_IN, 4.5)
    ax = fig.subplots()
    for k, (name, e) in enumerate(errors_deg.items()):  # the first on top
        rms = float(np.sqrt(np.mean(e**2))) if e.size else float("nan")
        plot(
            ax,
            course_t_s,
            np.clip(e, -limit_deg, limit_deg),
            ".",
            ms=2.5,
            zorder=3.0 - 0.1 * k,
            label=f"{name} (RMS {rms:.1f}°)",
        )
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylim(-limit_deg * 1.02, limit_deg * 1.02)
    ax.set_xlabel("time since the first message, s")
    ax.set_ylabel("estimate − GPS course, °")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=LEGEND_FONT, markerscale=3)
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
    fig = new_figure(FIGURE_WIDTH_IN, 7.0)
    ax_f, ax_t = fig.subplots(2, 1)
    ax_f.semilogx(f_hz, lowpass_gain, label=f"low-pass on magnetometer ({mag_cutoff_hz:g} Hz)")
    ax_f.semilogx(f_hz, highpass_gain, label=f"high-pass on gyro ({gyro_cutoff_hz:g} Hz)")
    ax_f.semilogx(f_hz, lowpass_gain + highpass_gain, "k--", label="sum")
    ax_f.set_xlabel("frequency, Hz")
    ax_f.set_ylabel("gain (zero phase)")
    ax_f.set_ylim(-0.05, 1.15)
    ax_f.grid(True, which="both", alpha=0.3)
    ax_f.legend(fontsize=LEGEND_FONT)
    ax_f.set_title("Filter responses")
    plot(ax_t, t_s, mag_part_deg, lw=1, label="low-passed magnetometer heading")
    plot(
        ax_t,
        t_s,
        mag_part_deg + gyro_part_deg,
        lw=1,
        label="complementary = low-passed magnetometer + high-passed gyro",
    )
    ax_t.set_xlabel("time since the first message, s")
    ax_t.set_ylabel("heading (unwrapped), °")
    ax_t.grid(True, alpha=0.3)
    ax_t.legend(fontsize=LEGEND_FONT)
    return fig


def velocity_figure(
    t_s: FloatArray,
    integrated_mps: FloatArray,
    corrected_mps: FloatArray,
    gps_t_s: FloatArray,
    gps_mps: FloatArray,
    rest: BoolArray,
) -> Figure:
    """Forward velocity before and after correction, and the GPS speed. Before correction
    the axis holds the whole integrated speed (its drift is the point); after, the GPS's
    range."""
    fig = new_figure(FIGURE_WIDTH_IN, 7.0)
    ax_b, ax_a = fig.subplots(2, 1, sharex=True)
    top = float(np.nanmax(gps_mps)) * 1.3 + 1.0 if gps_mps.size else 30.0
    for ax in (ax_b, ax_a):
        _shade(ax, t_s, rest, "stationary (bias, zero velocity)")
        ax.plot(gps_t_s, gps_mps, ".", ms=3, color="tab:orange", label="GPS speed")
        ax.set_ylabel("forward speed, m/s")
        ax.grid(True, alpha=0.3)
    plot(
        ax_b,
        t_s,
        integrated_mps,
        lw=1,
        color="tab:red",
        label="integrated accelerometer (bias removed)",
    )
    ax_b.set_title("Before correction (the whole range)")
    plot(
        ax_a,
        t_s,
        corrected_mps,
        lw=1,
        color="tab:blue",
        label="corrected (zero-velocity updates, ≥ 0)",
    )
    ax_a.set_ylim(-1.0, max(top, float(np.nanmax(corrected_mps)) * 1.05 if len(t_s) else top))
    ax_a.set_title("After correction")
    ax_a.set_xlabel("time since the first message, s")
    for ax in (ax_b, ax_a):
        ax.legend(loc="upper right", fontsize=LEGEND_FONT)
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
    fig = new_figure(FIGURE_WIDTH_IN, 7.5)
    grid = fig.add_gridspec(2, 3)
    ax_t = fig.add_subplot(grid[0, :])
    ax_s = fig.add_subplot(grid[1, 0])
    ax_r = fig.add_subplot(grid[1, 1:])
    plot(ax_t, t_s, y_obs, lw=1, label="ÿ_obs (lateral accelerometer)")
    plot(ax_t, t_s, omega_xdot, lw=1, label="ω·Ẋ (yaw rate × forward speed)")
    ax_t.set_xlabel("time since the first message, s")
    ax_t.set_ylabel("m/s²")
    ax_t.grid(True, alpha=0.3)
    ax_t.legend(fontsize=LEGEND_FONT)
    ax_t.set_title(f"ω·Ẋ and ÿ_obs: correlation {correlation:.3f}, RMS difference {rms:.3f} m/s²")
    p, q = omega_xdot[use], y_obs[use]
    plot(ax_s, p, q, ".", ms=1, alpha=0.4)
    lim = float(np.nanmax(np.abs(np.concatenate([p, q])))) if p.size else 1.0
    ax_s.plot([-lim, lim], [-lim, lim], "k--", lw=1, label="1:1")
    ax_s.set_xlabel("ω·Ẋ, m/s²")
    ax_s.set_ylabel("ÿ_obs, m/s²")
    ax_s.set_aspect("equal", adjustable="datalim")
    ax_s.grid(True, alpha=0.3)
    ax_s.legend(fontsize=LEGEND_FONT)
    plot(ax_r, t_s, y_obs - omega_xdot, lw=0.8, color="tab:gray")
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
    fig = new_figure(FIGURE_WIDTH_IN, 5.5)
    ax = fig.subplots()
    x, y = omega_dot[use], residual[use]
    plot(ax, x, y, ".", ms=1.5, alpha=0.4, label="samples while moving")
    if x.size and np.isfinite(x_c_m):
        xs = np.linspace(float(x.min()), float(x.max()), 2)
        ax.plot(xs, x_c_m * xs + intercept, "r-", label=f"x_c = {x_c_m:.3f} ± {se_m:.3f} m")
    ax.set_xlabel("ω̇ (yaw acceleration), rad/s²")
    ax.set_ylabel("ÿ_obs − ω·Ẋ, m/s²")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=LEGEND_FONT)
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
    fig = new_figure(FIGURE_WIDTH_IN, 5.5)
    ax_m, ax_e = fig.subplots(1, 2, width_ratios=[1.2, 1.0])
    ax_m.plot(gps_en_m[:, 0], gps_en_m[:, 1], ".", ms=2.5, color="tab:orange", label="GPS")
    plot(ax_m, dr_en_m[:, 0], dr_en_m[:, 1], lw=1.2, color="tab:blue", label="dead reckoning")
    ax_m.plot([0.0], [0.0], "k*", ms=10, label="start (origin)")
    ax_m.set_aspect("equal", adjustable="datalim")
    ax_m.set_xlabel("east, m")
    ax_m.set_ylabel("north, m")
    ax_m.grid(True, alpha=0.3)
    ax_m.legend(fontsize=LEGEND_FONT)
    plot(ax_e, err_t_s, np.maximum(err_m, 1e-2), lw=1)
    ax_e.set_yscale("log")
    ax_e.axhline(within_m, color="r", lw=1, ls="--", label=f"{within_m:g} m")
    ax_e.axvline(
        within_s, color="k", lw=1, ls=":", label=f"within {within_m:g} m until {within_s:.1f} s"
    )
    ax_e.set_xlabel("time since the first message, s")
    ax_e.set_ylabel("|dead reckoning − GPS|, m")
    ax_e.grid(True, which="both", alpha=0.3)
    ax_e.legend(fontsize=LEGEND_FONT)
    fig.suptitle("Dead reckoning (corrected speed along the complementary heading) against GPS")
    return fig


def outage_tracks_figure(
    en_m: FloatArray,
    used_en_m: FloatArray,
    withheld_en_m: FloatArray,
    outage_tracks: Sequence[FloatArray],
) -> Figure:
    """The baseline in its GPS outages (one panel each, at most four): the dead-reckoned
    track over the withheld fixes, between the fixes used before and after. Elsewhere the
    estimate is the GPS itself (the last fix plus the displacement since), so no map of the
    whole drive is drawn."""
    shown = list(outage_tracks[:4])
    fig = new_figure(FIGURE_WIDTH_IN, 5.0, titled_panels=True)
    axes = fig.subplots(1, max(len(shown), 1), squeeze=False)[0]
    for k, (ax, track) in enumerate(zip(axes, shown, strict=False)):
        lo, hi = track.min(axis=0), track.max(axis=0)
        if len(withheld_en_m):
            lo = np.minimum(lo, withheld_en_m.min(axis=0))
            hi = np.maximum(hi, withheld_en_m.max(axis=0))
        pad = 0.15 * float(np.max(hi - lo)) + 10.0
        near = np.all((used_en_m >= lo - pad) & (used_en_m <= hi + pad), axis=1)
        ax.plot(
            used_en_m[near, 0], used_en_m[near, 1], ".", ms=3, color="tab:orange", label="GPS used"
        )
        inside = np.all((withheld_en_m >= lo - pad) & (withheld_en_m <= hi + pad), axis=1)
        plot_withheld(ax, withheld_en_m[inside], "GPS withheld (outage)")
        plot(ax, track[:, 0], track[:, 1], lw=1.6, color="tab:red", label="dead reckoning")
        half = 0.5 * float(np.max(hi - lo)) + pad  # a square around the outage
        mid = 0.5 * (lo + hi)
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("east, m")
        ax.set_ylabel("north, m")
        ax.set_title(f"outage {k + 1}", fontsize=10)
        ax.grid(True, alpha=0.3)
        if k == 0:
            ax.legend(fontsize=LEGEND_FONT)
    fig.suptitle("The baseline in the GPS outages: dead reckoning from the last fix")
    return fig
