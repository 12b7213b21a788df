"""Allan-deviation figures: one log-log plot per sensor, the three axes with their 1-σ bands,
the fitted model, and the line of every term the curve shows (the white noise read off at
τ = 1 s, the bias walk at τ = 3 s, in the style of allan_variance_ros / imu_utils). The
legend names only what is drawn."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from gnss_ins.allan.deviation import AxisFit
from gnss_ins.report.figures import new_figure

_COLORS = ("tab:red", "tab:green", "tab:blue")
_STYLES = {"Q": (0, (1, 1)), "N": ":", "K": "--", "G1": "-.", "G2": (0, (5, 2, 1, 2))}
_LABELS = {
    "Q": "vibration / quantisation √3·Q/τ",
    "N": "white noise N/√τ (□ at τ = 1 s)",
    "K": "bias walk K√(τ/3) (△ at τ = 3 s)",
    "G1": "Gauss-Markov hump",
    "G2": "second Gauss-Markov hump",
}


def allan_figure(axes_fit: Sequence[AxisFit], title: str) -> Figure:
    """The Allan deviation of each axis (points and bands), its model and its terms' lines."""
    fig = new_figure(8.0, 6.0)
    ax = fig.add_subplot()
    unit = axes_fit[0].unit
    drawn: set[str] = set()
    for fit, color in zip(axes_fit, _COLORS, strict=False):
        c = fit.curve
        tau = c.tau_s
        ax.fill_between(tau, c.lo, c.hi, color=color, alpha=0.15, linewidth=0)
        ax.loglog(tau, c.adev, "o", ms=3, color=color, label=fit.label)
        ax.loglog(tau, fit.model_adev, "-", lw=1.2, color=color, alpha=0.9)
        for term, style in _STYLES.items():
            if fit.shown(term) is None:
                continue
            ax.loglog(tau, fit.line_adev(term, tau), ls=style, lw=0.9, color=color, alpha=0.8)
            drawn.add(term)
        n, k = fit.shown("N"), fit.shown("K")
        if n is not None:
            ax.plot([1.0], [n], "s", ms=6, mfc="none", color=color)
        if k is not None:
            ax.plot([3.0], [k], "^", ms=6, mfc="none", color=color)
    ax.set_xlabel("cluster time τ (s)")
    ax.set_ylabel(f"Allan deviation ({unit})")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.plot([], [], "k-", lw=1.2, label="fitted model")
    for term in (t for t in _STYLES if t in drawn):
        ax.plot([], [], color="k", ls=_STYLES[term], lw=0.9, label=_LABELS[term])
    ax.legend(fontsize=8)
    top = max(float(np.max(f.curve.hi)) for f in axes_fit)
    bottom = min(float(np.min(f.curve.lo)) for f in axes_fit)
    ax.set_ylim(bottom / 3.0, top * 2.0)  # term lines may run far below the curve
    return fig
