"""The study folder: ``results.csv`` streamed as runs finish, resumable, and its summary.

``results.csv`` gets one line per estimator of each finished run, appended and flushed as
the run completes (a run's lines are written in one call), so the folder is consistent
after Ctrl-C or a kill: a torn last line is cut off when the folder is opened again, and
the runs whose ``run_id`` is in the file are not run again. When every run is in, the
file is rewritten sorted by run (aside and moved into place), so the same command gives
the same file on any engine; only ``runtime_s`` differs between calls. Numbers are written
with 6 significant digits: the last bits of a float depend on the worker's BLAS threads.

``summary.csv``: per group (the run's parameters without the window and the seed), per
estimator and metric: runs, failures, median, 95th percentile, and smoother ÷ baseline
(the ratio of the medians).
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections import defaultdict
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gnss_ins.errors import OutputError

RESULTS = "results.csv"
SUMMARY = "summary.csv"
STUDY_TOML = "study.toml"
RUNTIME_COLUMNS = ("runtime_s",)
RATIO_METRICS = {  # errors, where smoother ÷ baseline means something
    "withheld_median_m",
    "withheld_p95_m",
    "withheld_max_m",
    "horizontal_rmse_m",
    "horizontal_max_m",
    "relative_10s_rms_m",
    "heading_rmse_deg",
}
NOT_GROUPED = ("run", "run_id", "window", "start_s", "seed", "estimator", "status", "error")


def format_value(v: Any) -> str:
    """A CSV cell: numbers to 6 significant digits, NaN and None empty."""
    if v is None:
        return ""
    if isinstance(v, bool | np.bool_):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        f = float(v)
        return "" if not math.isfinite(f) else f"{f:.6g}"
    return str(v)


def _line(columns: Sequence[str], row: dict[str, Any]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([format_value(row.get(c)) for c in columns])
    return buf.getvalue()


class ResultsFile:
    """``STUDY/results.csv``: open (repairing a torn tail), append runs, sort at the end."""

    def __init__(self, folder: Path, columns: Sequence[str]) -> None:
        self.path = folder / RESULTS
        self.columns = list(columns)
        self.done: set[str] = set()
        self.failed: set[str] = set()
        if self.path.exists():
            self._reopen()
        else:
            self.path.write_text(
                _line(self.columns, dict(zip(self.columns, self.columns, strict=True)))
            )

    def _reopen(self) -> None:
        data = self.path.read_bytes()
        keep = data[: data.rfind(b"\n") + 1]  # a line cut by a kill is not a result
        if len(keep) != len(data):
            self.path.write_bytes(keep)
        reader = csv.DictReader(io.StringIO(keep.decode("utf-8")))
        if reader.fieldnames != self.columns:
            raise OutputError(
                f"{self.path}: its columns differ from this study's; the folder holds another "
                "study: choose another -o folder"
            )
        rows = list(reader)
        per_run: dict[str, int] = defaultdict(int)
        for r in rows:
            per_run[r["run_id"]] += 1
            if r["status"] != "ok":
                self.failed.add(r["run_id"])
        self.done = set(per_run)

    def drop(self, run_ids: Iterable[str]) -> None:
        """Forget these runs (``--retry-failed``): their lines are removed."""
        gone = set(run_ids)
        if not gone:
            return
        rows = self.read()
        self._rewrite([r for r in rows if r["run_id"] not in gone], sort=False)
        self.done -= gone
        self.failed -= gone

    def append(self, rows: Sequence[dict[str, Any]]) -> bool:
        """Write one run's rows (once: a run computed twice by the engine is written once)."""
        rid = str(rows[0]["run_id"])
        if rid in self.done:
            return False
        text = "".join(_line(self.columns, r) for r in rows)
        with self.path.open("a", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        self.done.add(rid)
        if any(r.get("status") != "ok" for r in rows):
            self.failed.add(rid)
        return True

    def read(self) -> list[dict[str, str]]:
        with self.path.open(encoding="utf-8", newline="") as f:
            return list(csv.DictReader(f))

    def _rewrite(self, rows: list[dict[str, str]], *, sort: bool) -> None:
        if sort:
            rows.sort(key=lambda r: (int(r["run"]), r["estimator"]))
        tmp = self.path.with_name(f".{RESULTS}.partial")
        with tmp.open("w", encoding="utf-8", newline="") as f:
            w = csv.DictWriter(f, self.columns, lineterminator="\n")
            w.writeheader()
            w.writerows(rows)
        tmp.replace(self.path)

    def finish(self) -> list[dict[str, str]]:
        """Sort the file by run; return its rows."""
        rows = self.read()
        self._rewrite(rows, sort=True)
        return rows


def _num(v: str) -> float:
    try:
        return float(v) if v != "" else float("nan")
    except ValueError:
        return float("nan")


def group_columns(columns: Sequence[str], metrics: Sequence[str]) -> list[str]:
    skip = set(NOT_GROUPED) | set(metrics) | set(RUNTIME_COLUMNS)
    return [c for c in columns if c not in skip]


def summarize(
    rows: Sequence[dict[str, str]], columns: Sequence[str], metrics: Sequence[str]
) -> list[dict[str, Any]]:
    """The rows of ``summary.csv`` (module docstring)."""
    keys = group_columns(columns, metrics)
    groups: dict[tuple[str, ...], dict[str, list[dict[str, str]]]] = defaultdict(
        lambda: defaultdict(list)
    )
    for r in rows:
        groups[tuple(r[k] for k in keys)][r["estimator"]].append(r)
    out = []
    for g, by_est in groups.items():
        medians: dict[tuple[str, str], float] = {}
        entries = []
        for est, rs in by_est.items():
            ok = [r for r in rs if r["status"] == "ok"]
            for m in metrics:
                v = np.array([_num(r[m]) for r in ok])
                v = v[np.isfinite(v)]
                med = float(np.median(v)) if v.size else float("nan")
                medians[(est, m)] = med
                entries.append(
                    {
                        **dict(zip(keys, g, strict=True)),
                        "estimator": est,
                        "metric": m,
                        "runs": len(rs),
                        "failed": len(rs) - len(ok),
                        "n": int(v.size),
                        "median": med,
                        "p95": float(np.percentile(v, 95.0)) if v.size else float("nan"),
                    }
                )
        for e in entries:
            m = str(e["metric"])
            s, b = medians.get(("smoother", m)), medians.get(("baseline", m))
            has = m in RATIO_METRICS and s is not None and b is not None and b != 0
            ratio = s / b if has and s is not None and b is not None else float("nan")
            e["smoother_over_baseline"] = ratio
        out += [e for e in entries if e["n"] or e["failed"]]
    return out


def write_summary(path: Path, summary: Sequence[dict[str, Any]]) -> Path:
    cols = list(summary[0]) if summary else ["estimator", "metric", "runs"]
    tmp = path.with_name(f".{path.name}.partial")
    with tmp.open("w", encoding="utf-8", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(cols)
        for e in summary:
            w.writerow([format_value(e.get(c)) for c in cols])
    tmp.replace(path)
    return path
