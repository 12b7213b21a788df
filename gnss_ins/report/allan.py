"""Allan-deviation figures: one log-log plot per sensor, the three axes with their 1-σ bands,
the fitted model and the white-noise and bias-walk lines read off at τ = 1 s and τ = 3 s (the
style of allan_variance_ros / imu_utils)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from gnss_ins.noise.allan import AxisFit
from gnss_ins.report.figures import new_figure

_COLORS = ("tab:red", "tab:green", "tab:blue")


def allan_figure(axes_fit: Sequence[AxisFit], title: str) -> Figure:
    """The Allan deviation of each axis (points and bands), its model, the N and K lines."""
    fig = new_figure(8.0, 6.0)
    ax = fig.add_subplot()
    unit = axes_fit[0].unit
    for fit, color in zip(axes_fit, _COLORS, strict=False):
        c = fit.curve
        ax.fill_between(c.tau_s, c.lo, c.hi, color=color, alpha=0.15, linewidth=0)
        ax.loglog(c.tau_s, c.adev, "o", ms=3, color=color, label=fit.label)
        ax.loglog(c.tau_s, fit.model_adev, "-", lw=1, color=color, alpha=0.8)
        tau = c.tau_s
        n, k = fit.value("N"), fit.value("K")
        if n is not None:
            ax.loglog(tau, n / np.sqrt(tau), ":", lw=1, color=color)
            ax.plot([1.0], [n], "s", ms=6, mfc="none", color=color)
        if k is not None:
            ax.loglog(tau, k * np.sqrt(tau / 3.0), "--", lw=1, color=color)
            ax.plot([3.0], [k], "^", ms=6, mfc="none", color=color)
    ax.set_xlabel("cluster time τ (s)")
    ax.set_ylabel(f"Allan deviation ({unit})")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.plot([], [], "k-", lw=1, label="fitted model")
    ax.plot([], [], "k:", lw=1, label="white noise N/√τ (□ at τ = 1 s)")
    ax.plot([], [], "k--", lw=1, label="bias walk K√(τ/3) (△ at τ = 3 s)")
    ax.legend(fontsize=8)
    return fig
