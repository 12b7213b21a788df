"""Figures and the page of a study folder (``gnss-ins study``): drawn from ``results.csv``.

The page puts the answer first: the headline figure, then one compact table, then the
detail figures, the failures and the plan (each drive's path once).

* ``error_vs_duration.png`` (outage studies, the headline): the withheld-fix error (each
  run's median over its withheld fixes) against the outage duration, every run's point per
  estimator and the median over runs as a line; beside them the physics: the 1-σ
  horizontal error of free inertial navigation with the smoother's IMU noise model
  (:func:`gnss_ins.allan.inertial.horizontal_error_m`) and the same IMU held to the road by
  the non-holonomic constraint (:func:`gnss_ins.allan.inertial.horizontal_error_nhc_m`, at
  the drives' median moving speed).
* :func:`duration_table`: per estimator and duration the median over runs, the worst fix
  (the largest error at any withheld fix of any run), the runs, and error/σ (the RMS of
  error/σ over every withheld fix: 1 for an honest σ, below 1 a conservative one).
* ``error_cdf.png``: the distribution over runs of the study's main error (withheld-fix
  median, or horizontal RMSE against truth): one colour per estimator, a line style per
  duration.
* ``worst_fix.png``: each run's largest error at a withheld fix against the duration.
* ``<metric>_vs_<param>.png``: the main error against each swept or varied parameter
  (median and 25-75 % over the other runs of that value).
"""

from __future__ import annotations

import re
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins.allan.inertial import (
    ImuNoiseTerms,
    horizontal_error_m,
    horizontal_error_nhc_m,
)
from gnss_ins.report.figures import new_figure, plot, save_figure
from gnss_ins.report.html import Section, Table, write_report
from gnss_ins.report.reading import reading_section

LABELS = {
    "withheld_median_m": "error at the withheld fixes, median per run (m)",
    "withheld_max_m": "largest error at a withheld fix, per run (m)",
    "horizontal_rmse_m": "horizontal RMSE against truth (m)",
}
OUTAGE_AXES = ("duration_s", "window", "start_s")
COLORS = {"smoother": "C0", "baseline": "C1"}  # the estimators' hues in every figure
LINE_STYLES = ("-", "--", ":", "-.", (0, (5, 1, 1, 1)), (0, (1, 3)))
DEFAULT_SPEED_MPS = 10.0  # the non-holonomic bound's speed when no drive says (36 km/h)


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
    v = np.array([_num(r.get(metric, "")) for r in rows if r["status"] == "ok"], dtype=np.float64)
    out: NDArray[np.float64] = v[np.isfinite(v)]
    return out


def _by(rows: Sequence[dict[str, str]], *keys: str) -> dict[tuple[str, ...], list[dict[str, str]]]:
    out: dict[tuple[str, ...], list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        out[tuple(r.get(k, "") for k in keys)].append(r)
    return out


def _estimators(rows: Sequence[dict[str, str]]) -> list[str]:
    """Smoother first, then the baseline, then any other."""
    names = {r["estimator"] for r in rows}
    return sorted(
        names, key=lambda e: (e not in COLORS, list(COLORS).index(e) if e in COLORS else 0, e)
    )


def _by_duration(rows: Sequence[dict[str, str]]) -> dict[str, dict[float, list[dict[str, str]]]]:
    """The rows that have an outage duration, by estimator (smoother first) and duration
    (ascending)."""
    timed = [r for r in rows if r.get("duration_s", "") != ""]
    out: dict[str, dict[float, list[dict[str, str]]]] = {}
    for est in _estimators(timed):
        per: dict[float, list[dict[str, str]]] = defaultdict(list)
        for r in timed:
            if r["estimator"] == est:
                per[_num(r["duration_s"])].append(r)
        out[est] = dict(sorted(per.items()))
    return out


def _color(est: str, k: int) -> str:
    return COLORS.get(est, f"C{2 + k}")


@dataclass(frozen=True)
class DurationRow:
    """One estimator at one outage duration, over the study's runs."""

    estimator: str
    duration_s: float
    runs: int  # runs that ended ok
    failed: int
    median_m: float  # the median over runs of each run's withheld-fix median
    low_m: float  # the smallest and largest run median
    high_m: float
    worst_m: float  # the largest error at any withheld fix of any run
    error_over_sigma: float  # RMS of error/σ over every withheld fix (nan: no σ)
    fixes: int  # withheld fixes scored, over the runs


def duration_table(rows: Sequence[dict[str, str]]) -> list[DurationRow]:
    """Per estimator and outage duration: median, worst fix, runs and error/σ (module
    docstring), from the rows of ``results.csv``; empty for a study without durations."""
    out = []
    for est, per in _by_duration(rows).items():
        for d, rs in per.items():
            ok = [r for r in rs if r["status"] == "ok"]
            med, worst = _values(ok, "withheld_median_m"), _values(ok, "withheld_max_m")
            n = np.array([_num(r.get("withheld_n", "")) for r in ok])
            z = np.array([_num(r.get("error_over_sigma_rms", "")) for r in ok])
            use = np.isfinite(z) & np.isfinite(n) & (n > 0)
            pooled = (
                float(np.sqrt(np.sum(n[use] * z[use] ** 2) / np.sum(n[use])))
                if use.any()
                else float("nan")
            )
            out.append(
                DurationRow(
                    est,
                    d,
                    len(ok),
                    len(rs) - len(ok),
                    float(np.median(med)) if med.size else float("nan"),
                    float(np.min(med)) if med.size else float("nan"),
                    float(np.max(med)) if med.size else float("nan"),
                    float(np.max(worst)) if worst.size else float("nan"),
                    pooled,
                    int(np.nansum(n)),
                )
            )
    return out


def _jitter(k: int, n: int, width: float) -> float:
    """The x offset of the k-th of n estimators' points (a fraction of the duration)."""
    return (k - (n - 1) / 2.0) * width


def duration_figure(
    rows: Sequence[dict[str, str]],
    path: Path,
    terms: ImuNoiseTerms | None = None,
    speed_mps: float = DEFAULT_SPEED_MPS,
) -> Path | None:
    """The headline figure (module docstring): every run's point, the median line, and the
    free-inertial bounds of ``terms`` (left out when None)."""
    metric = "withheld_median_m"
    groups = _by_duration(rows)
    if not groups:
        return None
    fig = new_figure(8.0, 5.5)
    ax = fig.subplots()
    ests = list(groups)
    all_d: list[float] = []
    for k, est in enumerate(ests):
        durs = list(groups[est])
        all_d += durs
        color = _color(est, k)
        medians = []
        for d in durs:
            v = _values(
                groups[est][d],
                metric,
            )
            x = np.full(v.size, d * (1.0 + _jitter(k, len(ests), 0.04)))
            ax.plot(x, v, "o", color=color, ms=4, alpha=0.6, mec="none")
            medians.append(float(np.median(v)) if v.size else np.nan)
        ax.plot(
            durs, medians, "-", color=color, lw=2, label=f"{est}: median over runs (dots: runs)"
        )
    if terms is not None and all_d:
        t = np.geomspace(max(min(all_d) * 0.8, 1.0), max(all_d) * 1.2, 60)
        ax.plot(
            t,
            horizontal_error_m(terms, t),
            color="0.35",
            lw=1.2,
            ls="--",
            label="free inertial, 1σ (the smoother's IMU noise model)",
        )
        ax.plot(
            t,
            horizontal_error_nhc_m(terms, t, speed_mps),
            color="0.35",
            lw=1.2,
            ls=":",
            label=f"the same IMU held to the road (non-holonomic), 1σ at {speed_mps:.1f} m/s",
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ticks = sorted(set(all_d))
    ax.set_xticks(ticks, [f"{d:g}" for d in ticks])
    ax.minorticks_off()
    ax.set_xlabel("GPS outage duration (s)")
    ax.set_ylabel(LABELS[metric])
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.suptitle("Error vs outage duration")
    return save_figure(fig, path).path


def worst_fix_figure(rows: Sequence[dict[str, str]], path: Path) -> Path | None:
    """Each run's largest withheld-fix error against the duration, the worst run as a line."""
    groups = _by_duration(rows)
    if not groups:
        return None
    fig = new_figure(8.0, 4.5)
    ax = fig.subplots()
    ests = list(groups)
    drawn = False
    for k, est in enumerate(ests):
        durs = list(groups[est])
        worst = []
        for d in durs:
            v = _values(
                groups[est][d],
                "withheld_max_m",
            )
            drawn |= bool(v.size)
            x = np.full(v.size, d * (1.0 + _jitter(k, len(ests), 0.04)))
            ax.plot(x, v, "o", color=_color(est, k), ms=4, alpha=0.6, mec="none")
            worst.append(float(np.max(v)) if v.size else np.nan)
        ax.plot(durs, worst, "-", color=_color(est, k), lw=1.5, label=f"{est}: worst run")
    if not drawn:
        return None
    ax.set_xscale("log")
    ax.set_yscale("log")
    ticks = sorted({d for per in groups.values() for d in per})
    ax.set_xticks(ticks, [f"{d:g}" for d in ticks])
    ax.minorticks_off()
    ax.set_xlabel("GPS outage duration (s)")
    ax.set_ylabel(LABELS["withheld_max_m"])
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.suptitle("The worst withheld fix of each run")
    return save_figure(fig, path).path


def cdf_figure(rows: Sequence[dict[str, str]], metric: str, path: Path) -> Path | None:
    """The distribution over runs: a colour per estimator, a line style per duration."""
    split = "duration_s" if any(r.get("duration_s", "") != "" for r in rows) else None
    keys = ("estimator", split) if split else ("estimator",)
    groups = _by(rows, *keys)
    ests = _estimators(rows)
    durs = sorted({_num(k[1]) for k in groups if len(k) > 1 and k[1] != ""})
    fig = new_figure(8.0, 5.0)
    ax = fig.subplots()
    drawn = False
    for key in sorted(groups, key=lambda k: (ests.index(k[0]), _num(k[1]) if len(k) > 1 else 0.0)):
        v = np.sort(_values(groups[key], metric))
        if not v.size:
            continue
        has_d = len(key) > 1 and key[1] != ""
        style = LINE_STYLES[durs.index(_num(key[1])) % len(LINE_STYLES)] if has_d else "-"
        label = key[0] + (f", {_num(key[1]):g} s" if has_d else "")
        plot(
            ax,
            v,
            np.arange(1, v.size + 1) / v.size,
            drawstyle="steps-post",
            color=_color(key[0], ests.index(key[0])),
            ls=style,
            label=label,
        )
        drawn = True
    if not drawn:
        return None
    if metric in LABELS:
        ax.set_xlabel(LABELS[metric])
    ax.set_xscale("log")
    ax.set_ylabel("fraction of runs")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, ncols=2 if len(groups) > 6 else 1)
    fig.suptitle("Distribution over runs (colour: estimator, line style: duration)")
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


def _m(v: float) -> str:
    """A distance in metres to a sensible precision."""
    if not np.isfinite(v):
        return "–"
    return f"{v:.2f} m" if v < 10 else f"{v:.1f} m" if v < 100 else f"{v:.0f} m"


def duration_table_rows(table: Sequence[DurationRow]) -> list[tuple[str, ...]]:
    """:func:`duration_table` as the page's rows (the README's table has the same columns)."""
    out: list[tuple[str, ...]] = []
    for r in table:
        runs = f"{r.runs}" + (f" ({r.failed} failed)" if r.failed else "")
        z = "–" if not np.isfinite(r.error_over_sigma) else f"{r.error_over_sigma:.2f}"
        out.append((f"{r.estimator}, {r.duration_s:g} s", _m(r.median_m), _m(r.worst_m), runs, z))
    return out


DURATION_HEADER = ("estimator, outage", "median", "worst fix", "runs", "error/σ")


def _verdict(z: float) -> str:
    return "conservative" if z < 0.8 else "optimistic" if z > 1.25 else "about right"


def consistency_sentence(table: Sequence[DurationRow]) -> str | None:
    """What error/σ says about each estimator's σ, in words (None without σ)."""
    parts = []
    for est in dict.fromkeys(r.estimator for r in table):
        z = [(r.duration_s, r.error_over_sigma) for r in table if r.estimator == est]
        z = [(d, v) for d, v in z if np.isfinite(v)]
        if z:
            each = ", ".join(f"{v:.2f} at {d:g} s ({_verdict(v)})" for d, v in z)
            parts.append(f"{est}: {each}")
    if not parts:
        return None
    return (
        "error/σ is the RMS over every withheld fix of the error over the estimate's σ: 1 "
        "for an honest σ, below 0.8 a conservative one (the errors are smaller than σ "
        "says), above 1.25 an optimistic one. " + "; ".join(parts) + "."
    )


def _summary_table(summary: Sequence[dict[str, Any]], metric: str | None) -> Table:
    """The non-outage studies' table: per group and estimator the main metric, compact."""
    keys = [
        k
        for k in (summary[0] if summary else {})
        if k
        not in {"input", "estimator", "metric", "runs", "failed", "n", "median", "p95"}
        | {"smoother_over_baseline"}
    ]
    rows = []
    for e in summary:
        if metric is not None and e["metric"] not in (metric, "time_offset_s", "x_c_m"):
            continue
        group = ", ".join(f"{k} {e[k]}" for k in keys if e[k] != "")
        label = f"{group} · {e['estimator']} · {e['metric']}".lstrip(" ·")
        rows.append(
            (
                label,
                _fmt(e["median"]),
                _fmt(e["p95"]),
                f"{e['n']}" + (f" ({e['failed']} failed)" if e["failed"] else ""),
                _fmt(e["smoother_over_baseline"]),
            )
        )
    return Table(
        "per group and estimator (every number in summary.csv)",
        rows,
        ("group · estimator · metric", "median", "p95", "runs", "smoother ÷ baseline"),
    )


def write_study_report(
    folder: Path,
    kind: str,
    rows: Sequence[dict[str, str]],
    summary: Sequence[dict[str, Any]],
    params: Sequence[str],
    info: dict[str, Any],
    terms: ImuNoiseTerms | None = None,
    speed_mps: float | None = None,
    reading: dict[str, dict[str, Any]] | None = None,
) -> list[Path]:
    """The figures (``folder/figures``) and ``report.html``; returns the files written.

    ``terms``: the smoother's IMU noise model, for the free-inertial bounds of the headline
    figure; ``speed_mps``: the drives' median moving speed, for the non-holonomic one
    (default :data:`DEFAULT_SPEED_MPS`); ``reading``: per drive read from files, what the
    reader counted (:func:`gnss_ins.recording.reading_summary`): one section each.
    """
    figs_dir = folder / "figures"
    figs_dir.mkdir(exist_ok=True)
    metric = main_metric(rows)
    speed = speed_mps if speed_mps is not None and np.isfinite(speed_mps) else DEFAULT_SPEED_MPS
    table = duration_table(rows)
    headline = (
        duration_figure(rows, figs_dir / "error_vs_duration.png", terms, speed) if table else None
    )
    cdf = cdf_figure(rows, metric, figs_dir / "error_cdf.png") if metric is not None else None
    worst = worst_fix_figure(rows, figs_dir / "worst_fix.png") if table else None
    param_figs = _parameter_figures(rows, params, metric, figs_dir)
    runs = len({r["run_id"] for r in rows})
    failed = len({r["run_id"] for r in rows if r["status"] != "ok"})
    inputs = sorted({r["input"] for r in rows if r.get("input")})
    intro = [
        f"{runs} runs ({failed} with a failure) in {folder}; every number in results.csv and "
        "summary.csv."
        + (f" Drive{'s' * (len(inputs) > 1)}: {'; '.join(inputs)}." if inputs else ""),
    ]
    if headline is not None:
        sections = _duration_sections(
            kind, intro, table, (headline, cdf, worst), param_figs, terms, speed
        )
    else:
        first = [(cdf, f"distribution of {metric}")] if cdf is not None else []
        sections = [
            Section(f"Study: {kind}", intro, figures=first),
            Section("Summary", tables=[_summary_table(summary, metric)]),
        ]
        if param_figs:
            sections.append(Section("Against the parameters", figures=param_figs))
    sections += _failure_and_reading_sections(rows, reading)
    plan = Section(
        "Plan", [f"{k}: {v}" for k, v in info.items() if k not in ("simulator", "placement")]
    )
    sections.append(plan)
    report = write_report(folder / "report.html", f"gnss-ins study {kind}", sections)
    figures = [f for f in (headline, cdf, worst) if f is not None] + [p for p, _ in param_figs]
    return [*figures, report]


def _parameter_figures(
    rows: Sequence[dict[str, str]], params: Sequence[str], metric: str | None, figs_dir: Path
) -> list[tuple[Path, str]]:
    """The main metric against each swept parameter (not the outage's own axes)."""
    out: list[tuple[Path, str]] = []
    if metric is None:
        return out
    for p in params:
        if p in OUTAGE_AXES:
            continue
        safe = re.sub(r"[^A-Za-z0-9_]+", "_", p)
        made = parameter_figure(rows, p, metric, figs_dir / f"{metric}_vs_{safe}.png")
        if made is not None:
            out.append((made, f"{metric} vs {p}"))
    return out


def _duration_sections(
    kind: str,
    intro: list[str],
    table: list[DurationRow],
    figures: tuple[Path, Path | None, Path | None],
    param_figs: list[tuple[Path, str]],
    terms: ImuNoiseTerms | None,
    speed: float,
) -> list[Section]:
    """An outage study's page: error vs duration with the physics, the table by estimator
    and duration, the distribution and the worst fixes."""
    headline, cdf, worst = figures
    physics = (
        f"Grey: the 1-σ horizontal error of the smoother's IMU noise model alone (free "
        f"inertial, dashed) and held to the road by the non-holonomic constraint (dotted, "
        f"at the drives' median moving speed {speed:.1f} m/s; gnss_ins/allan/inertial.py)."
        if terms is not None
        else "No IMU noise model given: the free-inertial bounds are not drawn."
    )
    sentence = consistency_sentence(table)
    detail = [(f, c) for f, c in ((cdf, "distribution over runs"), (worst, "worst fix"))]
    return [
        Section(
            f"Study: {kind}: error vs outage duration",
            [
                *intro,
                "Each dot is one run's median error at its withheld fixes: the distance "
                "from each withheld fix to the estimate's antenna at the fix's time of "
                "validity, each run aligned in time on the fixes it saw (time_offset_s in "
                "results.csv). " + physics,
            ],
            figures=[(headline, "error vs outage duration, every run")],
        ),
        Section(
            "By estimator and duration",
            [
                "median: over the runs of each run's median; worst fix: the largest error "
                "at any withheld fix of any run.",
                *([sentence] if sentence else []),
            ],
            [Table("withheld-fix error", duration_table_rows(table), DURATION_HEADER)],
        ),
        Section(
            "Distribution and worst fixes",
            figures=[(f, c) for f, c in detail if f is not None] + param_figs,
        ),
    ]


def _failure_and_reading_sections(
    rows: Sequence[dict[str, str]], reading: dict[str, dict[str, Any]] | None
) -> list[Section]:
    """The first 20 failed runs, and what the reader left out of each drive."""
    sections: list[Section] = []
    errors = [r for r in rows if r["status"] != "ok"][:20]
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
    for drive, r in (reading or {}).items():
        sections.append(reading_section(r, drive, warnings=True))
    dropped = [r for r in rows if r.get("read_dropped") not in (None, "", "0")]
    if dropped and not reading:
        runs = len({r["run_id"] for r in dropped})
        sections.append(
            Section(
                "Reading",
                [
                    f"The reader left messages or samples out of the drive of {runs} run(s): "
                    "results.csv's column read_dropped gives how many per run."
                ],
            )
        )
    return sections
