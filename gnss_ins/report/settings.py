"""How figures are written: one setting for every run folder (no matplotlib imported here,
so the command line can offer the choices without loading it)."""

from __future__ import annotations

from dataclasses import dataclass

from gnss_ins.errors import ConfigError

FIGURE_FORMATS = ("png", "svg", "pdf")
DEFAULT_DPI = 200  # good for print; the page scales the images to its width


@dataclass(frozen=True)
class FigureSettings:
    """How every figure of a run folder is written (the baseline's and the smoother's).

    ``fmt``: png, svg (vector; the page embeds it) or pdf (vector, for papers; the page then
    shows a PNG copy written beside it). ``dpi`` sets the PNG resolution (and the raster
    parts of the vector formats).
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
