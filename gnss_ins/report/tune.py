"""The tune report's figure: the choosing score along each tuned parameter."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from gnss_ins.report.figures import new_figure, save_figure


def plot_profiles(report: dict[str, Any], path: Path) -> Path:
    """One panel per parameter: the score (mean negative log-likelihood of the withheld
    fixes) vs its scale (others at the start), the chosen scale marked."""
    profiles: dict[str, list[dict[str, float]]] = report["profiles"]
    n = max(len(profiles), 1)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig = new_figure(3.2 * cols, 2.8 * rows)
    for k, (name, prof) in enumerate(profiles.items()):
        ax = fig.add_subplot(rows, cols, k + 1)
        xs = [p["scale"] for p in prof]
        ys = [p["score"] if math.isfinite(p["score"]) else float("nan") for p in prof]
        ax.semilogx(xs, ys, "o-", color="tab:blue")
        ax.axvline(report["chosen"][name], color="tab:red", lw=1, label="chosen")
        ax.axvline(1.0, color="0.6", lw=1, ls="--", label="start")
        ax.set_title(name)
        ax.set_xlabel("scale of the start")
        if k % cols == 0:
            ax.set_ylabel("withheld-fix NLL (nats/fix)")
        if k == 0:
            ax.legend(fontsize=8)
    fig.suptitle("tune: choosing windows, one parameter at a time")
    return save_figure(fig, path).path
