"""Figures of the smoother's run folder: trajectories overlaid, heading, differences, errors.

Pure drawing on the Agg canvas (see :mod:`gnss_ins.report.figures`); inputs are arrays in
one ENU frame, times in seconds from the first message.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from gnss_ins.report.figures import new_figure, plot_withheld

FloatArray = NDArray[np.float64]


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
        ax.plot(en[:, 0], en[:, 1], lw=1.2, label=label)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.suptitle("Trajectories of the IMU")
    return fig


def series_figure(
    t_s: FloatArray,
    series: Sequence[tuple[str, FloatArray]],
    ylabel: str,
    title: str,
    outages: Sequence[tuple[float, float]] = (),
) -> Figure:
    """Several time series on one axis, outage windows shaded."""
    fig = new_figure(10.0, 4.5)
    ax = fig.subplots()
    for start, length in outages:
        ax.axvspan(start, start + length, color="0.88", lw=0)
    for label, y in series:
        ax.plot(t_s[: len(y)], y, lw=1.0, label=label)
    ax.set_xlabel("time since the first message (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.suptitle(title)
    return fig
