"""Figures and the page of a study folder (``gnss-ins study``): drawn from ``results.csv``.

* ``error_vs_duration.png``: the withheld-fix error (each run's median over its withheld
  fixes) against the outage duration, per estimator: the median over runs, the 25-75 %
  band and the 5-95 % range (the spread over windows and drives).
* ``error_cdf.png``: the distribution over runs of the study's main error (withheld-fix
  median, or horizontal RMSE against truth), per estimator (and per duration).
* ``<metric>_vs_<param>.png``: the main error against each swept or varied parameter
  (median and 25-75 % over the other runs of that value).
"""

from __future__ import annotations

import re
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins.report.figures import new_figure, plot, save_figure
from gnss_ins.report.html import Section, Table, write_report

LABELS = {
    "withheld_median_m": "error at the withheld fixes, median per run (m)",
    "horizontal_rmse_m": "horizontal RMSE against truth (m)",
}
OUTAGE_AXES = ("duration_s", "window", "start_s")


def _num(v: str) -> float:
    try:
        return float(v) if v != "" else float("nan")
    except ValueError:
        return float("nan")


def main_metric(rows: Sequence[dict[str, str]]) -> str | None:
    """The study's main error: the withheld-fix median where runs have one, else the RMSE."""
    for m in ("withheld_median_m", "horizontal_rmse_m"):
        if any(np.isfinite(_num(r.get(m, ""))) for r in rows):
            return m
    return None


def _values(rows: Sequence[dict[str, str]], metric: str) -> NDArray[np.float64]:
    v = np.array([_num(r[metric]) for r in rows if r["status"] == "ok"], dtype=np.float64)
    out: NDArray[np.float64] = v[np.isfinite(v)]
    return out


def _by(rows: Sequence[dict[str, str]], *keys: str) -> dict[tuple[str, ...], list[dict[str, str]]]:
    out: dict[tuple[str, ...], list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        out[tuple(r[k] for k in keys)].append(r)
    return out


def duration_figure(rows: Sequence[dict[str, str]], path: Path) -> Path | None:
    metric = "withheld_median_m"
    groups = _by([r for r in rows if r.get("duration_s", "") != ""], "estimator", "duration_s")
    if not groups:
        return None
    fig = new_figure(8.0, 5.0)
    ax = fig.subplots()
    for est in sorted({k[0] for k in groups}, reverse=True):
        durs = sorted({_num(k[1]) for k in groups if k[0] == est})
        q = []
        for d in durs:
            v = _values(
                [r for (e, dd), rs in groups.items() if e == est and _num(dd) == d for r in rs],
                metric,
            )
            q.append(np.percentile(v, [5, 25, 50, 75, 95]) if v.size else np.full(5, np.nan))
        qa = np.array(q)
        (line,) = ax.plot(durs, qa[:, 2], "o-", label=f"{est}: median over runs")
        ax.fill_between(durs, qa[:, 1], qa[:, 3], color=line.get_color(), alpha=0.25, lw=0)
        ax.plot(durs, qa[:, 0], ":", color=line.get_color(), lw=1)
        ax.plot(durs, qa[:, 4], ":", color=line.get_color(), lw=1, label=f"{est}: 5-95 %")
    ax.set_yscale("log")
    ax.set_xlabel("GPS outage duration (s)")
    ax.set_ylabel(LABELS[metric])
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle("Error vs outage duration (band: 25-75 % of runs)")
    return save_figure(fig, path).path


def cdf_figure(rows: Sequence[dict[str, str]], metric: str, path: Path) -> Path | None:
    split = "duration_s" if any(r.get("duration_s", "") != "" for r in rows) else None
    keys = ("estimator", split) if split else ("estimator",)
    groups = _by(rows, *keys)
    fig = new_figure(8.0, 5.0)
    ax = fig.subplots()
    drawn = False
    for key in sorted(groups, key=lambda k: (k[0], _num(k[1]) if len(k) > 1 else 0.0)):
        v = np.sort(_values(groups[key], metric))
        if not v.size:
            continue
        label = key[0] + (f", {key[1]} s" if len(key) > 1 and key[1] else "")
        plot(ax, v, np.arange(1, v.size + 1) / v.size, drawstyle="steps-post", label=label)
        drawn = True
    if not drawn:
        return None
    if metric in LABELS:
        ax.set_xlabel(LABELS[metric])
    ax.set_xscale("log")
    ax.set_ylabel("fraction of runs")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle("Distribution over runs")
    return save_figure(fig, path).path


def parameter_figure(
    rows: Sequence[dict[str, str]], param: str, metric: str, path: Path
) -> Path | None:
    values = sorted({r[param] for r in rows}, key=lambda s: (np.isnan(_num(s)), _num(s), s))
    if len(values) < 2:
        return None
    numeric = all(np.isfinite(_num(v)) for v in values)
    x = [_num(v) for v in values] if numeric else list(range(len(values)))
    fig = new_figure(8.0, 5.0)
    ax = fig.subplots()
    for est in sorted({r["estimator"] for r in rows}, reverse=True):
        q = []
        for v in values:
            vals = _values([r for r in rows if r["estimator"] == est and r[param] == v], metric)
            q.append(np.percentile(vals, [25, 50, 75]) if vals.size else np.full(3, np.nan))
        qa = np.array(q)
        ax.errorbar(
            x,
            qa[:, 1],
            yerr=[qa[:, 1] - qa[:, 0], qa[:, 2] - qa[:, 1]],
            fmt="o-",
            capsize=3,
            label=f"{est} (median, 25-75 %)",
        )
    if not numeric:
        ax.set_xticks(x, values)
    ax.set_xlabel(param)
    ax.set_ylabel(LABELS.get(metric, metric))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle(f"{metric} vs {param}")
    return save_figure(fig, path).path


def _fmt(v: Any) -> str:
    return (
        "–"
        if isinstance(v, float) and not np.isfinite(v)
        else f"{v:.3g}"
        if isinstance(v, float)
        else str(v)
    )


def write_study_report(
    folder: Path,
    kind: str,
    rows: Sequence[dict[str, str]],
    summary: Sequence[dict[str, Any]],
    params: Sequence[str],
    info: dict[str, Any],
) -> list[Path]:
    """The figures (``folder/figures``) and ``report.html``; returns the files written."""
    figs_dir = folder / "figures"
    figs_dir.mkdir(exist_ok=True)
    metric = main_metric(rows)
    figures: list[tuple[Path, str]] = []
    if metric is not None:
        made = [
            (duration_figure(rows, figs_dir / "error_vs_duration.png"), "error vs outage duration"),
            (cdf_figure(rows, metric, figs_dir / "error_cdf.png"), f"distribution of {metric}"),
        ]
        for p in params:
            if p in OUTAGE_AXES:
                continue
            safe = re.sub(r"[^A-Za-z0-9_]+", "_", p)
            out = figs_dir / f"{metric}_vs_{safe}.png"
            made.append((parameter_figure(rows, p, metric, out), f"{metric} vs {p}"))
        figures = [(p, c) for p, c in made if p is not None]
    runs = len({r["run_id"] for r in rows})
    failed = len({r["run_id"] for r in rows if r["status"] != "ok"})
    keys = [
        k
        for k in (summary[0] if summary else {})
        if k
        not in {
            "estimator",
            "metric",
            "runs",
            "failed",
            "n",
            "median",
            "p95",
            "smoother_over_baseline",
        }
    ]
    table_rows = []
    for e in summary:
        if metric is not None and e["metric"] not in (metric, "time_offset_s", "x_c_m"):
            continue
        group = ", ".join(f"{k} {e[k]}" for k in keys if e[k] != "")
        label = f"{group} · {e['estimator']} · {e['metric']}".lstrip(" ·")
        table_rows.append(
            (
                label,
                f"median {_fmt(e['median'])}, p95 {_fmt(e['p95'])} ({e['n']} runs, "
                f"{e['failed']} failed); smoother ÷ baseline {_fmt(e['smoother_over_baseline'])}",
            )
        )
    errors = [r for r in rows if r["status"] != "ok"][:20]
    sections = [
        Section(
            f"Study: {kind}",
            [
                f"{runs} runs ({failed} with a failure) in {folder}; every number in "
                "results.csv and summary.csv.",
                "Withheld-fix errors: the distance from each withheld fix to the estimate's "
                "antenna at the fix's time of validity, each run aligned in time on the fixes "
                "it saw (time_offset_s in results.csv).",
            ],
            [Table("summary (main metric, time offset, x_c)", table_rows)],
            figures,
        )
    ]
    if errors:
        sections.append(
            Section(
                "Failed runs (first 20)",
                tables=[
                    Table(
                        "errors", [(f"run {r['run']} {r['estimator']}", r["error"]) for r in errors]
                    )
                ],
            )
        )
    plan = Section(
        "Plan", [f"{k}: {v}" for k, v in info.items() if k not in ("simulator", "placement")]
    )
    sections.append(plan)
    report = write_report(folder / "report.html", f"gnss-ins study {kind}", sections)
    return [p for p, _ in figures] + [report]
