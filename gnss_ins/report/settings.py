"""How figures are written: one setting for every run folder (no matplotlib imported here,
so the command line can offer the choices without loading it)."""

from __future__ import annotations

from dataclasses import dataclass

from gnss_ins.errors import ConfigError

FIGURE_FORMATS = ("png", "svg", "pdf")
# The report pages show every figure at screen resolution: a figure 11 in wide is 1100 px,
# the page's width. Paper figures ask for more with --figure-dpi (300 is the usual).
SCREEN_DPI = 100
DEFAULT_DPI = SCREEN_DPI


@dataclass(frozen=True)
class FigureSettings:
    """How the figure files of a run folder are written (the baseline's and the smoother's).

    ``fmt``: png, svg (vector) or pdf (vector, for papers). ``dpi``: the resolution of PNG
    files and of the raster parts of the vector formats, and the resolution every line is
    thinned to (:func:`gnss_ins.report.figures.pixel_decimate`). Whatever the settings, the
    report page shows each figure as a PNG at :data:`SCREEN_DPI` (svg: the SVG itself).
    """

    dpi: int = DEFAULT_DPI
    fmt: str = "png"

    def __post_init__(self) -> None:
        if self.fmt not in FIGURE_FORMATS:
            raise ConfigError(
                f"figure format {self.fmt!r}: expected one of {', '.join(FIGURE_FORMATS)}"
            )
        if not 30 <= self.dpi <= 1200:
            raise ConfigError(f"figure DPI {self.dpi}: expected 30 to 1200")
