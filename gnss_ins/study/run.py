"""``gnss-ins study``: plan the runs, run the missing ones on an engine, write the folder.

The folder::

    study.toml    the command, the kind, the resolved configs, the drives, the outage
                  windows or seeds, the package versions (written when the study starts)
    results.csv   one row per run and estimator, streamed (gnss_ins.study.store); its
                  column read_dropped: the messages or rows the reader left out of the drive
    reading.json  per drive read from files, every count of the reader, its notes and
                  warnings (gnss_ins.recording.reading_summary)
    summary.csv   per group: runs, failures, median, 95th percentile, smoother ÷ baseline
    calib.json    the magnetometer calibration every run used (with --calib/--calib-from)
    figures/*.png error vs outage duration, error CDFs, metric vs swept parameter
    report.html   the figures and the summary on one page

Repeating the command continues the study: runs already in ``results.csv`` are skipped
(``retry_failed`` runs the failed ones again). A folder holding a different study (other
runs, other columns) is refused.
"""

from __future__ import annotations

import hashlib
import json
import platform
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from gnss_ins import __version__
from gnss_ins.calib.magcal import MagCalibration
from gnss_ins.config.baseline import BaselineConfig
from gnss_ins.config.common import Config, config_to_dict, dict_to_toml, read_toml
from gnss_ins.config.sim import SimConfig
from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.errors import InputError, OutputError
from gnss_ins.io.jsonfile import write_json
from gnss_ins.io.output import write_text_file
from gnss_ins.progress import Progress
from gnss_ins.study.engine import Engine
from gnss_ins.study.spec import (
    DriveSpec,
    RunSpec,
    Value,
    grid_points,
    moving_speed_mps,
    place_windows,
    with_overrides,
)
from gnss_ins.study.store import (
    STUDY_TOML,
    SUMMARY,
    ResultsFile,
    summarize,
    write_summary,
)
from gnss_ins.study.tasks import ESTIMATES, OUTAGE_METRICS, TRUTH_METRICS

READING_JSON = "reading.json"
SMOOTHER_PREFIX = "smoother."  # --vary keys with this prefix change the smoother config


@dataclass(frozen=True)
class StudyOptions:
    """The smoother's own options, applied to every run."""

    smoother: SmootherConfig = field(default_factory=SmootherConfig)
    baseline: BaselineConfig = field(default_factory=BaselineConfig)
    read: Config = field(default_factory=Config)
    msg_dirs: tuple[str, ...] = ()
    topics: tuple[tuple[str, str], ...] = ()
    calibration: MagCalibration | None = None
    calibration_source: str = (
        "none: the smoother fits the hard iron, the baseline calibrates from the drive itself"
    )


@dataclass
class StudyPlan:
    kind: str
    specs: list[RunSpec]
    params: list[str]
    metrics: list[str]
    info: dict[str, Any]

    @property
    def columns(self) -> list[str]:
        head = ["run", "run_id", "input", *self.params, "seed", "estimator", "status", "error"]
        return [*head, *self.metrics, "read_dropped", "runtime_s"]


@dataclass(frozen=True)
class StudyOutcome:
    folder: Path
    total: int
    computed: int
    skipped: int
    failed_runs: int
    files: tuple[Path, ...]
    first_error: str = ""  # the first failed run's error (results.csv holds them all)
    reading: dict[str, dict[str, Any]] = field(default_factory=dict)  # drive -> reading_summary
    runs_with_drops: int = 0  # runs whose drive the reader left messages or rows out of


def _drive_spec(paths: Sequence[Path], opts: StudyOptions, truth: Path | None) -> DriveSpec:
    """A drive's files and reading options; ``truth``: its truth CSV, only when the user
    named one (``--truth``: no file is read for its name or place)."""
    return DriveSpec(
        tuple(str(p) for p in paths),
        opts.read,
        opts.msg_dirs,
        opts.topics,
        str(truth) if truth is not None else None,
    )


def truths_for(drives: Sequence[Sequence[Path]], values: Sequence[str]) -> list[Path | None]:
    """``--truth [DRIVE_FILE:]TRUTH_CSV`` values matched to the drives: a plain TRUTH_CSV
    when there is one drive, else named by any file of its drive."""
    out: list[Path | None] = [None] * len(drives)
    for v in values:
        file, sep, truth = v.rpartition(":")
        if not sep:
            if len(drives) != 1:
                raise InputError(
                    f"--truth {v}: {len(drives)} drives are given; name the drive as "
                    "DRIVE_FILE:TRUTH_CSV (any file of that drive)"
                )
            k = 0
        else:
            found = [
                i
                for i, d in enumerate(drives)
                if any(Path(file).resolve() == p.resolve() for p in d)
            ]
            if not found:
                names = "; ".join("+".join(map(str, d)) for d in drives)
                raise InputError(f"--truth {v}: {file} is not a file of any drive given ({names})")
            k = found[0]
        if out[k] is not None:
            raise InputError(f"--truth {v}: the drive already has the truth {out[k]}")
        out[k] = Path(truth)
    return out


def _outage_runs(
    kind: str,
    drives: Sequence[Sequence[Path]],
    durations_s: Sequence[float],
    windows: int,
    opts: StudyOptions,
    configs: Sequence[tuple[dict[str, Value], SmootherConfig]],
    start: int = 0,
    truths: Sequence[Path | None] | None = None,
) -> tuple[list[RunSpec], list[dict[str, Any]]]:
    from gnss_ins.io.load import load_recording

    specs: list[RunSpec] = []
    placed = []
    for k, paths in enumerate(drives):
        ds = _drive_spec(paths, opts, truths[k] if truths else None)
        rec = load_recording(
            list(paths), opts.read, [Path(p) for p in opts.msg_dirs], dict(opts.topics)
        )
        wins = place_windows(rec, durations_s, windows, ds.label)
        speed = moving_speed_mps(rec)
        del rec
        placed.append(
            {
                "drive": ds.label,
                "moving_speed_mps": round(speed, 2),
                "windows": [{"window": w, "start_s": s, "duration_s": d} for w, s, d in wins],
            }
        )
        for point, cfg in configs:
            for w, s, d in wins:
                specs.append(
                    RunSpec(
                        start + len(specs),
                        kind,
                        ds,
                        (*point.items(), ("duration_s", d), ("window", w), ("start_s", s)),
                        None,
                        ((s, d),),
                        cfg,
                        opts.baseline,
                        opts.calibration,
                    )
                )
    return specs, placed


def plan_outage(
    drives: Sequence[Sequence[Path]],
    durations_s: Sequence[float],
    windows: int,
    opts: StudyOptions,
    truths: Sequence[Path | None] | None = None,
) -> StudyPlan:
    """For each drive, ``windows`` places × each duration, one outage per run; ``truths``
    (one per drive, or None) scores the runs of a drive against its truth too."""
    specs, placed = _outage_runs(
        "outage", drives, durations_s, windows, opts, [({}, opts.smoother)], truths=truths
    )
    info = {"durations_s": list(durations_s), "windows_per_drive": windows, "placement": placed}
    metrics = [*OUTAGE_METRICS, *ESTIMATES]
    return StudyPlan("outage", specs, ["duration_s", "window", "start_s"], metrics, info)


def plan_montecarlo(
    sim: SimConfig, runs: int, seed: int, vary: dict[str, list[Value]], opts: StudyOptions
) -> StudyPlan:
    """``runs`` simulated drives (seeds seed … seed + runs − 1) per combination of ``vary``
    (simulator keys, or smoother keys prefixed ``smoother.``); the same seeds in every
    combination, so the groups differ only by the varied values."""
    specs: list[RunSpec] = []
    for point in grid_points(vary) if vary else [{}]:
        sim_changes = {k: v for k, v in point.items() if not k.startswith(SMOOTHER_PREFIX)}
        sm_changes = {
            k[len(SMOOTHER_PREFIX) :]: v for k, v in point.items() if k.startswith(SMOOTHER_PREFIX)
        }
        cfg = with_overrides(opts.smoother, sm_changes, "--vary")
        for r in range(runs):
            s = seed + r
            sc = with_overrides(sim, {**sim_changes, "scenario.seed": s}, "--vary")
            specs.append(
                RunSpec(
                    len(specs),
                    "montecarlo",
                    DriveSpec(read=opts.read, sim=sc),
                    tuple(point.items()),
                    s,
                    (),
                    cfg,
                    opts.baseline,
                    opts.calibration,
                )
            )
    info = {
        "scenario": sim.scenario.kind,
        "duration_s": sim.scenario.duration_s,
        "runs_per_group": runs,
        "seeds": [seed, seed + runs - 1],
        "vary": vary,
        "simulator": config_to_dict(sim),  # type: ignore[arg-type]
    }
    metrics = [*TRUTH_METRICS, *ESTIMATES]
    return StudyPlan("montecarlo", specs, list(vary), metrics, info)


def plan_sweep(
    grid: dict[str, list[Value]],
    drives: Sequence[Sequence[Path]],
    durations_s: Sequence[float],
    windows: int,
    opts: StudyOptions,
    truths: Sequence[Path | None] | None = None,
) -> StudyPlan:
    """Every grid point on every drive: outages on drives without a truth, the truth on
    those given one (``truths``, one per drive: ``--truth``)."""
    configs = [(p, with_overrides(opts.smoother, p, "grid")) for p in grid_points(grid)]
    given = list(truths) if truths else [None] * len(drives)
    real = [d for d, t in zip(drives, given, strict=True) if t is None]
    simulated = [(d, t) for d, t in zip(drives, given, strict=True) if t is not None]
    specs, placed = _outage_runs("sweep", real, durations_s, windows, opts, configs)
    for paths, truth in simulated:
        ds = _drive_spec(paths, opts, truth)
        for point, cfg in configs:
            cols = (*point.items(), ("duration_s", ""), ("window", ""), ("start_s", ""))
            specs.append(
                RunSpec(
                    len(specs), "sweep", ds, cols, None, (), cfg, opts.baseline, opts.calibration
                )
            )
    info = {"grid": grid, "durations_s": list(durations_s), "windows_per_drive": windows}
    info["placement"] = placed
    metrics = [*OUTAGE_METRICS, *TRUTH_METRICS, *ESTIMATES]
    params = [*grid, "duration_s", "window", "start_s"]
    return StudyPlan("sweep", specs, params, metrics, info)


def _plain(v: Any) -> Any:
    """JSON-able plain data (numpy scalars to Python) for study.toml."""
    return json.loads(json.dumps(v, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"gnss_ins": __version__, "python": platform.python_version()}
    for pkg in ("numpy", "scipy", "gtsam", "dask", "distributed"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def fingerprint(plan: StudyPlan) -> str:
    text = json.dumps([plan.kind, plan.columns, sorted(s.run_id for s in plan.specs)])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _write_study_toml(
    folder: Path, plan: StudyPlan, opts: StudyOptions, command: Sequence[str]
) -> None:
    path = folder / STUDY_TOML
    fp = fingerprint(plan)
    if path.exists():
        old = read_toml(path).get("study", {}).get("fingerprint")
        if old != fp:
            raise OutputError(
                f"{folder}: holds another study (fingerprint {old}, this one {fp}: other "
                "drives, windows, seeds or configs); choose another -o folder"
            )
        return
    data = {
        "study": {
            "kind": plan.kind,
            "fingerprint": fp,
            "command": list(command),
            "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "runs": len(plan.specs),
            "calibration": opts.calibration_source,
        },
        "versions": _versions(),
        "plan": _plain(plan.info),
        "seeds": {"run_seeds": sorted({s.seed for s in plan.specs if s.seed is not None})},
        "smoother": config_to_dict(opts.smoother),  # type: ignore[arg-type]
        "baseline": config_to_dict(opts.baseline),  # type: ignore[arg-type]
        "read": config_to_dict(opts.read)
        | {"msg_dirs": list(opts.msg_dirs), "topics": dict(opts.topics)},
    }
    text = dict_to_toml(_plain(data))
    write_text_file(path, text, overwrite=True)


def run_study(
    plan: StudyPlan,
    folder: Path,
    engine: Engine,
    *,
    opts: StudyOptions,
    command: Sequence[str] = (),
    progress: Progress | None = None,
    retry_failed: bool = False,
    on_result: Callable[[RunSpec, list[dict[str, Any]]], None] | None = None,
) -> StudyOutcome:
    """Run the plan's missing runs on ``engine`` into ``folder`` (module docstring)."""
    if not plan.specs:
        raise InputError("the study has no runs: give drives, durations, runs or grid values")
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{folder}: exists and is not a folder; choose another -o")
    folder.mkdir(parents=True, exist_ok=True)
    _write_study_toml(folder, plan, opts, command)
    if opts.calibration is not None:
        cal_path = folder / "calib.json"
        cal_path.write_text(
            json.dumps(opts.calibration.to_dict(), indent=2) + "\n", encoding="utf-8"
        )
    results = ResultsFile(folder, plan.columns)
    reading_path = folder / READING_JSON
    reading: dict[str, dict[str, Any]] = {}
    if reading_path.exists():  # a study continued: the drives read before
        reading = json.loads(reading_path.read_text(encoding="utf-8"))
    if retry_failed:
        results.drop(results.failed)
    todo = [s for s in plan.specs if s.run_id not in results.done]
    skipped = len(plan.specs) - len(todo)
    prog = progress or Progress(quiet=True)
    if skipped:
        prog(f"{skipped} of {len(plan.specs)} runs already in {folder}: not run again")
    prog(f"{len(todo)} runs on the {engine.describe()}")
    computed = 0
    with prog.bar(len(todo), f"study {plan.kind}") as bar:

        def done(spec: RunSpec, rows: list[dict[str, Any]]) -> None:
            nonlocal computed
            for r in rows:
                if "reading" in r:
                    reading[spec.drive.label] = r.pop("reading")
            if results.append(rows):
                computed += 1
                failed = any(r.get("status") != "ok" for r in rows)
                bar.advance(failed=failed)
                if on_result is not None:
                    on_result(spec, rows)

        engine.run(iter(todo), done)
    rows = results.finish()
    summary = summarize(rows, plan.columns, plan.metrics)
    files = [results.path, write_summary(folder / SUMMARY, summary), folder / STUDY_TOML]
    if reading:
        write_json(reading_path, reading)
        files.append(reading_path)
    from gnss_ins.allan.model import noise_terms
    from gnss_ins.report.study import write_study_report

    speeds = [p.get("moving_speed_mps") for p in plan.info.get("placement", [])]
    speeds = [float(v) for v in speeds if isinstance(v, int | float) and np.isfinite(v)]
    files += write_study_report(
        folder,
        plan.kind,
        rows,
        summary,
        plan.params,
        plan.info,
        terms=noise_terms(None, None, opts.smoother.imu),
        speed_mps=float(np.median(speeds)) if speeds else None,
        reading=reading,
    )
    failed = [r for r in rows if r["status"] != "ok"]
    failed_runs = len({r["run_id"] for r in failed})
    first_error = str(failed[0].get("error") or "") if failed else ""
    dropped = {r["run_id"] for r in rows if _count(r.get("read_dropped"))}
    return StudyOutcome(
        folder,
        len(plan.specs),
        computed,
        skipped,
        failed_runs,
        tuple(files),
        first_error,
        reading,
        len(dropped),
    )


def _count(cell: str | None) -> int:
    """A ``read_dropped`` cell of results.csv as a number (empty: the drive was not read)."""
    try:
        return int(float(cell or 0))
    except ValueError:
        return 0
