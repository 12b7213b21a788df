"""What every figure shares: lines thinned to the output's pixels without changing a pixel,
extremes kept, and the page's images at screen resolution whatever the paper settings.

The pixel tests draw the same data twice on the Agg canvas, once through
:func:`gnss_ins.report.figures.plot` (thinned at draw time) and once with every sample, and
compare the rendered buffers.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image as PILImage

from gnss_ins.report import figures as fg
from gnss_ins.report.figures import PixelLine, pixel_decimate, plot, same_turn_deg
from gnss_ins.report.settings import SCREEN_DPI, FigureSettings

# Anti-aliased edges of a thinned line differ in a few pixels' coverage (matplotlib's own
# path simplification changes 0.8 % of the pixels of the random walk below by this much).
VISIBLE = 64  # of 255, in any channel


def _render(draw, dpi: float = 100.0) -> np.ndarray:
    fig = fg.new_figure(6.0, 3.0)
    ax = fig.subplots()
    draw(ax)
    buf = io.BytesIO()
    with fg._resolution(dpi):
        fig.savefig(buf, dpi=dpi, format="png")
    return np.asarray(PILImage.open(buf).convert("RGB"), dtype=np.int16)


@pytest.mark.parametrize(
    ("style", "max_fraction"),
    # measured: 0.56 %, 0.37 %, 0.78 % of the pixels
    [({"lw": 1.0}, 0.007), ({"lw": 2.5}, 0.005), ({"marker": ".", "ls": "none"}, 0.01)],
)
def test_a_thinned_line_draws_the_same_pixels(
    style: dict[str, object], max_fraction: float
) -> None:
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 3600.0, 144_000)  # an hour at 40 Hz
    y = np.cumsum(rng.normal(size=t.size)) + 40.0 * (rng.random(t.size) < 1e-4)  # spikes
    thinned = _render(lambda ax: plot(ax, t, y, color="k", **style))
    full = _render(lambda ax: ax.plot(t, y, color="k", **style))
    differ = float((np.abs(thinned - full).max(axis=2) > VISIBLE).mean())
    assert differ <= max_fraction


def test_a_track_crossing_itself_draws_the_same_pixels() -> None:
    a = np.linspace(0.0, 40.0 * np.pi, 50_000)  # twenty loops of a wobbling circle
    e, n = 100 * np.cos(a) + 3 * np.sin(37 * a), 100 * np.sin(a) + 2 * np.cos(23 * a)
    thinned = _render(lambda ax: (plot(ax, e, n, color="b"), ax.set_aspect("equal")))
    full = _render(lambda ax: (ax.plot(e, n, color="b"), ax.set_aspect("equal")))
    differ = float((np.abs(thinned - full).max(axis=2) > VISIBLE).mean())
    assert differ <= 0.001  # measured 0.04 %


def test_columns_keep_first_last_lowest_and_highest() -> None:
    px = np.array([0.1, 0.5, 0.7, 0.9, 1.2, 1.4, 1.6, 2.5])
    py = np.array([5.0, 9.0, 1.0, 4.0, 3.0, 3.0, 3.0, 0.0])
    keep = pixel_decimate(px, py, connected=True, marked=False)
    # column 0: first (0), highest (1), lowest (2), last (3); column 1: first and last only
    assert keep.tolist() == [0, 1, 2, 3, 4, 6, 7]
    # a sample that is not finite breaks the line: kept, and the neighbours too
    py[5] = np.nan
    assert pixel_decimate(px, py, connected=True, marked=False).tolist() == [0, 1, 2, 3, 4, 5, 6, 7]
    # markers: one sample per pixel cell
    cells = pixel_decimate(
        np.array([0.1, 0.2, 0.3, 5.0, 5.1]),
        np.array([0.1, 0.2, 1.5, 0.0, 0.9]),
        connected=False,
        marked=True,
    )
    assert cells.tolist() == [0, 2, 3]


def test_a_spike_survives_thinning() -> None:
    t = np.arange(100_000.0)
    y = np.zeros_like(t)
    y[61_234] = 50.0
    y[7_000] = -20.0
    keep = pixel_decimate(t / 100.0, y, connected=True, marked=False)  # 1000 columns
    assert len(keep) <= 4 * 1000
    assert {61_234, 7_000} <= set(keep.tolist())


def test_lines_are_thinned_to_the_output_resolution(tmp_path: Path) -> None:
    t = np.arange(144_000.0)
    drawn: list[int] = []

    class Spy(PixelLine):
        def set_data(self, *args) -> None:  # type: ignore[no-untyped-def]
            drawn.append(len(args[0]))
            super().set_data(*args)

    fig = fg.new_figure(11.0, 4.0)
    ax = fig.subplots()
    line = plot(ax, t, np.sin(t / 50.0))
    line.__class__ = Spy
    drawn.clear()
    fg.save_figure(fig, tmp_path / "f", FigureSettings())
    at_screen = drawn[0]  # the first set_data of the draw: the thinned samples
    columns = fg.OVERSAMPLE * (11.0 - fg.MARGIN_LEFT_IN - fg.MARGIN_RIGHT_IN) * SCREEN_DPI
    assert at_screen <= 4 * columns + 8
    drawn.clear()
    fg.save_figure(fig, tmp_path / "g", FigureSettings(dpi=300, fmt="pdf"))
    in_pdf = drawn[0]  # thinned to the paper's 300 DPI, not the pdf's 72 points per inch
    assert 2.5 * at_screen < in_pdf <= 4 * columns * 3 + 8


def test_the_page_shows_screen_resolution_whatever_the_paper_settings(tmp_path: Path) -> None:
    def figure() -> Figure:
        fig = fg.new_figure(fg.FIGURE_WIDTH_IN, 4.0)
        plot(fig.subplots(), np.arange(10.0), np.arange(10.0))
        return fig

    def size(data: bytes) -> tuple[int, int]:
        w, h = PILImage.open(io.BytesIO(data)).size
        return w, h

    screen = (round(fg.FIGURE_WIDTH_IN * SCREEN_DPI), round(4.0 * SCREEN_DPI))
    default = fg.save_figure(figure(), tmp_path / "a")
    assert default.path == tmp_path / "a.png" and size(default.path.read_bytes()) == screen
    assert default.data == default.path.read_bytes() and default.mime == "image/png"
    paper = fg.save_figure(figure(), tmp_path / "b", FigureSettings(dpi=300))
    assert size(paper.path.read_bytes()) == (screen[0] * 3, screen[1] * 3)
    assert size(paper.data) == screen  # the page's copy
    pdf = fg.save_figure(figure(), tmp_path / "c", FigureSettings(dpi=300, fmt="pdf"))
    assert pdf.path.read_bytes()[:5] == b"%PDF-" and size(pdf.data) == screen
    assert size((tmp_path / "c.png").read_bytes()) == screen
    svg = fg.save_figure(figure(), tmp_path / "d", FigureSettings(fmt="svg"))
    assert svg.mime == "image/svg+xml" and svg.data.startswith(b"<?xml")


def test_a_wrapped_course_joins_the_unwrapped_heading() -> None:
    reference = np.array([350.0, 365.0, 725.0, -10.0])
    course = np.array([349.0, 6.0, 4.0, 352.0])
    assert same_turn_deg(reference, course).tolist() == [349.0, 366.0, 724.0, -8.0]


def test_baseline_heading_panels_have_no_jumps() -> None:
    t = np.linspace(0.0, 100.0, 4001)
    unwrapped = 10.0 * t  # turning clockwise through 1000°
    fig = fg.heading_figure(t, {"gyro": unwrapped}, t[::40], np.mod(10.0 * t[::40], 360.0))
    line, course = fig.axes[0].lines[:2]
    assert np.max(np.abs(np.diff(line.get_ydata(orig=True)))) < 1.0
    assert np.max(np.abs(np.diff(course.get_ydata(orig=True)))) < 10.0 + 1e-9


def test_the_speed_before_correction_is_not_clipped() -> None:
    t = np.linspace(0.0, 600.0, 24_001)
    drifting = 0.2 * t  # up to 120 m/s: the integrated accelerometer's drift
    fig = fg.velocity_figure(t, drifting, np.clip(np.sin(t), 0, None), t[::40], np.ones(601), t < 5)
    bottom, top = fig.axes[0].get_ylim()
    assert top >= 120.0 and bottom <= 0.0


def test_the_calibration_figure_marks_the_samples_left_out() -> None:
    a = np.linspace(0.0, 4 * np.pi, 800)
    field = np.c_[20e-6 * np.cos(a) + 5e-6, 15e-6 * np.sin(a), np.zeros_like(a)]
    used = np.ones(len(a), dtype=bool)
    used[:100] = False
    ellipse = np.c_[20e-6 * np.cos(a) + 5e-6, 15e-6 * np.sin(a)]
    fig = fg.calibration_figure(field, field, ellipse, 20e-6, "t", used=used)
    labels = [str(line.get_label()) for line in fig.axes[0].lines]
    left_out = [lab for lab in labels if lab.startswith("left out of the fit")]
    assert left_out == ["left out of the fit (100: at rest or outliers)"]
    marked = next(line for line in fig.axes[0].lines if line.get_label() == left_out[0])
    assert len(marked.get_xdata(orig=True)) == 100
    every = fg.calibration_figure(field, field, ellipse, 20e-6, "t")  # no mask: all used
    assert not any(str(x.get_label()).startswith("left out") for x in every.axes[0].lines)


def test_png_bytes_decode_to_the_same_pixels() -> None:
    """The report's own PNG writer: RGB when opaque, RGBA otherwise, read back exactly."""
    rng = np.random.default_rng(5)
    rgba = rng.integers(0, 256, size=(7, 11, 4), dtype=np.uint8)
    rgba[..., 3] = 255
    opaque = PILImage.open(io.BytesIO(fg.png_bytes(rgba)))
    assert opaque.mode == "RGB" and opaque.size == (11, 7)
    assert np.array_equal(np.asarray(opaque), rgba[..., :3])
    rgba[3, 4, 3] = 17
    seen = PILImage.open(io.BytesIO(fg.png_bytes(rgba)))
    assert seen.mode == "RGBA" and np.array_equal(np.asarray(seen), rgba)


def test_a_saved_figure_has_the_pixels_savefig_draws(tmp_path: Path) -> None:
    fig = fg.new_figure(6.0, 3.0)
    plot(fig.subplots(), np.arange(1000.0), np.sin(np.arange(1000.0) / 30.0), lw=1.0)
    ours = np.asarray(PILImage.open(fg.save_figure(fig, tmp_path / "f").path).convert("RGB"))
    buf = io.BytesIO()
    with fg._resolution(SCREEN_DPI):
        fig.savefig(buf, dpi=SCREEN_DPI, format="png")
    theirs = np.asarray(PILImage.open(buf).convert("RGB"))
    assert np.array_equal(ours, theirs)
