r"""``gnss-ins tune``: the graph's noise levels chosen by cross-validation on the drive.

Folds
    ``(F + R) · K`` outage windows of ``duration_s`` are placed on the drive by the study's
    rule (:func:`gnss_ins.study.spec.place_windows`: quantiles of the moving time) and dealt
    in turn to ``F + R`` sets of K (so every set spans the drive). The first F sets
    *choose*: every point of the search is F smoother runs, each with one set's K windows
    withheld together, on the study's engines (local process pool or Dask). The other R
    sets *report*: the starting and the chosen config are run once per set, and only these
    numbers are the held-out score. No window that chose a value scores it.

Score
    A point's score is the mean over its F runs of the withheld fixes' negative
    log-likelihood under the smoother's own prediction of them — the antenna plus the
    correlated GNSS error bridged from the fixes seen on either side, with σ from the joint
    marginal, the fix's white noise and the bridge's conditional variance (the one
    withheld-fix metric, :mod:`gnss_ins.eval.withheld`, and
    :mod:`gnss_ins.smoother.predict`). Unlike the median of the antenna's errors it does not
    reward a track that follows the receiver's Gauss-Markov wander (measured on simulated
    drives: the antenna's median ranked the simulator-matched config worst,
    ``benchmarks/withheld_score_ranking.py``), and it scores the stated σ. Several folds
    because one set of windows is few independent samples: inside an outage the bridge's
    errors are one slow curve (seed 41: the point chosen on 4 windows scored 2.49 there and
    2.45 on 4 others, the simulator-matched config 2.75 and 2.35).

Consistency
    RMS(|r_k| / s_k) of the prediction at the held-out fixes (gross errors left out, see
    the metric): near 1 the σ describe the errors (0.7-1.4 is the issue's band).

Level
    The search chooses the σ's *ratios*; their common level hardly moves the estimate
    (multiplying every σ by c leaves it as it is but for the priors and the robust
    kernels' thresholds) but scales the stated σ by c. So after the search every σ is
    multiplied by c = RMS(r/s) measured on the *choosing* windows, twice
    (:data:`LEVEL_ROUNDS`): the common scale the score would choose.

The search is :mod:`gnss_ins.tune.search` over :mod:`gnss_ins.tune.space`; the number of
runs is fixed before the first one and printed.

Reading
    The drive is read once (:func:`gnss_ins.study.tasks.load_drive`); what the reader
    counted (:func:`gnss_ins.recording.reading_summary`) is printed as ``smooth`` prints
    it, written in ``report.json`` (``reading``) and, when something was dropped, said in
    the tuned config's header.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from gnss_ins import __version__
from gnss_ins.config.common import config_to_toml
from gnss_ins.config.smoother import SmootherConfig, config_value
from gnss_ins.errors import ConfigError, InputError, OutputError
from gnss_ins.io.output import write_text_file
from gnss_ins.progress import Progress
from gnss_ins.recording import reading_dropped, reading_lines, reading_summary, reading_warnings
from gnss_ins.study.engine import Engine, LocalEngine
from gnss_ins.study.run import StudyOptions
from gnss_ins.study.spec import DriveSpec, RunSpec, place_windows
from gnss_ins.study.tasks import load_drive, run_task
from gnss_ins.tune.search import REFINE_RUNS, SearchResult, run_count, search
from gnss_ins.tune.space import BY_NAME, PARAMETERS, Parameter, config_at

Window = tuple[float, float]  # (start_s, duration_s) from the first message
SCORE = "withheld_nll"  # the study's column the search minimises (module docstring)
LEVEL_ROUNDS = 2


@dataclass(frozen=True)
class TuneOptions:
    study: StudyOptions  # the starting smoother config, calibration, reading options
    origins: Mapping[str, str] = field(default_factory=dict)  # dotted key → origin text
    windows: int = 3  # outages withheld together in one run
    duration_s: float = 30.0
    params: tuple[Parameter, ...] = PARAMETERS
    refine_runs: int = REFINE_RUNS
    folds: int = 3  # choosing runs per point, each with its own set of windows
    report_folds: int = 1  # sets of windows (one run each) that score the start and the result
    truth: Path | None = None  # the drive's truth CSV, when the user gave one (--truth)


@dataclass(frozen=True)
class HeldOut:
    """One config scored on the report windows."""

    withheld_median_m: float
    withheld_p95_m: float
    withheld_n: int
    sigma_ratio_rms: float  # RMS(r/σ) of the model's prediction (module docstring)
    truth: dict[str, float]  # rel-10 s, RMSE ... when the drive has a truth
    nll: float = math.nan  # the score: mean negative log-likelihood of the withheld fixes
    prediction_median_m: float = math.nan  # median |fix − prediction|

    def to_dict(self) -> dict[str, Any]:
        return {
            "withheld_median_m": self.withheld_median_m,
            "withheld_p95_m": self.withheld_p95_m,
            "withheld_n": self.withheld_n,
            "withheld_nll": self.nll,
            "prediction_median_m": self.prediction_median_m,
            "error_over_sigma_rms": self.sigma_ratio_rms,
            **self.truth,
        }


@dataclass
class TuneResult:
    start: SmootherConfig
    tuned: SmootherConfig
    search: SearchResult
    choose: list[list[Window]]  # one list per choosing run (fold)
    report: list[list[Window]]  # one list per held-out run
    held_out: dict[str, HeldOut]  # start, tuned
    params: tuple[Parameter, ...]
    origins: Mapping[str, str]
    level: float = 1.0  # the common σ factor of the level step
    level_history: list[dict[str, float]] = field(default_factory=list)
    reading: dict[str, Any] = field(default_factory=dict)  # the drive's reading_summary

    def text(self) -> str:
        s, t = self.held_out["start"], self.held_out["tuned"]
        lines = [
            f"tune: {self.search.runs} points × {len(self.choose)} runs; chosen on "
            f"{sum(map(len, self.choose))} windows, scored on {sum(map(len, self.report))} "
            "others",
        ]
        lines += reading_lines(self.reading)
        for p in self.params:
            x = self.search.best.get(p.name, 0.0)
            lines.append(f"  {p.name:14s} × {math.exp(x):.3g}")
        lines.append(f"  then every σ × {self.level:.3g} (level: error/σ on the choosing windows)")
        lines.append(
            f"  held out: score (NLL) start {s.nll:.3f}, tuned {t.nll:.3f}; withheld-fix median "
            f"{s.withheld_median_m:.3f} → {t.withheld_median_m:.3f} m, prediction "
            f"{s.prediction_median_m:.3f} → {t.prediction_median_m:.3f} m; error/σ RMS "
            f"{s.sigma_ratio_rms:.2f} → {t.sigma_ratio_rms:.2f}"
        )
        for k in ("relative_10s_rms_m", "horizontal_rmse_m"):
            if k in t.truth:
                lines.append(f"  {k}: start {s.truth[k]:.3f}, tuned {t.truth[k]:.3f}")
        lines += [f"warning: {w}" for w in reading_warnings(self.reading)]
        return "\n".join(lines)


def starting_config(
    cfg: SmootherConfig, cfg_source: str, imu_file: Path | None
) -> tuple[SmootherConfig, dict[str, str]]:
    """The search's start: ``cfg`` with the ``[imu]`` values of an ``allan`` file, and the
    origin of every value the search can touch."""
    origins = {k: cfg_source for p in PARAMETERS for k in p.keys}
    if imu_file is None:
        return cfg, origins
    try:
        data = tomllib.loads(imu_file.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ConfigError(f"{imu_file}: cannot read the allan [imu] file: {err}") from None
    imu = data.get("imu")
    if not isinstance(imu, dict) or not imu:
        raise ConfigError(f"{imu_file}: no [imu] values; write one with `gnss-ins allan`")
    known = set(type(cfg.imu).__dataclass_fields__)
    bad = sorted(set(imu) - known)
    if bad:
        raise ConfigError(f"{imu_file}: unknown [imu] keys {', '.join(bad)}")
    try:
        values: dict[str, Any] = {k: float(v) for k, v in imu.items()}
        new_imu = replace(cfg.imu, **values)
    except (TypeError, ValueError):
        raise ConfigError(f"{imu_file}: [imu] values must be numbers") from None
    for k in imu:
        origins[f"imu.{k}"] = f"from allan ({imu_file.name})"
    return replace(cfg, imu=new_imu), origins


def folds(
    drive: DriveSpec, windows: int, duration_s: float, n_folds: int = 1, n_report: int = 1
) -> tuple[list[list[Window]], list[list[Window]]]:
    """The choosing sets of windows (``n_folds`` of ``windows`` each) and the reporting
    sets (``n_report``), module docstring: ``(n_folds + n_report) · windows`` outages placed
    by the study's rule, dealt in turn to the sets so that each spans the drive."""
    rec = load_drive(drive).rec  # read once: kept for the held-out runs
    n_sets = n_folds + n_report
    n = n_sets * windows
    placed = place_windows(rec, [duration_s], n, drive.label)
    starts = sorted(s for _, s, _ in placed)
    gaps = np.diff(starts)
    if len(gaps) and gaps.min() < duration_s:
        raise ConfigError(
            f"{drive.label}: {n} outages of {duration_s:g} s ({n_folds} + {n_report} sets of "
            f"{windows}) overlap on this drive (closest starts {gaps.min():.0f} s apart); give "
            "fewer --windows, --folds or --report-folds, or a shorter --duration"
        )
    wins = [(s, duration_s) for s in starts]
    sets = [wins[k::n_sets] for k in range(n_sets)]
    return sets[:n_folds], sets[n_folds:]


def held_out(
    drive_spec: DriveSpec,
    cfg: SmootherConfig,
    opts: StudyOptions,
    window_sets: Sequence[Sequence[Window]],
) -> HeldOut:
    """Smooth once per set of windows, that set withheld; the withheld fixes of all runs
    pooled into one score and consistency, the truth errors averaged over the runs."""
    from gnss_ins.eval.metrics import trajectory_errors
    from gnss_ins.eval.withheld import WithheldScore
    from gnss_ins.smoother.drive import mag_model_from, smooth_recording
    from gnss_ins.study.tasks import smoother_withheld

    drive = load_drive(drive_spec)
    cfg = replace(cfg, solver=replace(cfg.solver, marginals=True))
    mag = None
    if opts.calibration is not None:
        mag = mag_model_from(opts.calibration, cfg, f"tune ({opts.calibration.method})")
    scores, truths = [], []
    for windows in window_sets:
        outages = tuple(windows)
        pb, sol, traj, _ = smooth_recording(drive.rec, cfg, outages_s=list(outages), mag_model=mag)
        scores.append(smoother_withheld(drive, pb, sol, drive.withheld(outages)))
        if drive.truth is not None:
            ev = trajectory_errors(traj, drive.truth, list(outages), drive.first_ns)
            truths.append(
                {
                    "relative_10s_rms_m": float(ev.get("relative_10s_rms_m", float("nan"))),
                    "horizontal_rmse_m": float(ev["horizontal"]["rmse_m"]),
                }
            )
    score = WithheldScore.pooled(scores)
    truth = {k: float(np.mean([t[k] for t in truths])) for k in (truths[0] if truths else {})}
    return HeldOut(
        score.stat("median"),
        score.stat("p95"),
        score.n,
        score.sigma_ratio_rms,
        truth,
        score.nll,
        score.prediction_median_m,
    )


class _StudyEvaluator:
    """Scores a batch of points: one study run per point and choosing fold; a point's score
    is the mean of its folds' (NaN if one failed)."""

    def __init__(
        self,
        drive: DriveSpec,
        start: SmootherConfig,
        opts: StudyOptions,
        choose: Sequence[Sequence[Window]],
        engine: Engine,
        bar: Any,
    ) -> None:
        self.drive, self.start, self.opts = drive, start, opts
        self.choose = [tuple(c) for c in choose]
        self.engine, self.bar = engine, bar
        self.count = 0
        self.first_error = ""  # the first failed run's error, for the message if all fail

    def __call__(self, points: Sequence[Mapping[str, float]]) -> list[float]:
        specs: list[list[RunSpec]] = []
        for p in points:
            cfg = config_at(self.start, p)
            cfg = replace(cfg, solver=replace(cfg.solver, marginals=True))  # the score's σ
            specs.append([])
            for windows in self.choose:
                specs[-1].append(
                    RunSpec(
                        self.count,
                        "tune",
                        self.drive,
                        tuple((k, round(v, 6)) for k, v in sorted(p.items())),
                        None,
                        windows,
                        cfg,
                        self.opts.baseline,
                        self.opts.calibration,
                        estimators=("smoother",),
                    )
                )
                self.count += 1
        scores: dict[str, float] = {}

        def done(spec: RunSpec, rows: list[dict[str, Any]]) -> None:
            row = rows[0]
            ok = row.get("status") == "ok"
            v = float(row.get(SCORE, math.nan)) if ok else math.nan
            if not ok and not self.first_error:
                self.first_error = str(row.get("error") or row.get("status"))
            scores[spec.run_id] = v
            self.bar.advance(failed=not ok)

        flat = [s for group in specs for s in group]
        if len(specs) == 1 and isinstance(self.engine, LocalEngine):
            # The refinement's points come one at a time: a process pool would add its start
            # and a fresh read of the drive per worker (about 5 s on drive1) to a few runs.
            for spec in flat:
                done(spec, run_task(spec))
        else:
            self.engine.run(iter(flat), done)
        return [float(np.mean([scores.get(s.run_id, math.nan) for s in group])) for group in specs]


def run_tune(
    paths: Sequence[Path],
    opts: TuneOptions,
    engine: Engine,
    progress: Progress | None = None,
) -> TuneResult:
    """Choose the noise levels (module docstring); nothing is written here."""
    prog = progress or Progress(quiet=True)
    if opts.windows < 1:
        raise ConfigError(f"--windows {opts.windows}: give at least 1 (per run)")
    if opts.folds < 1 or opts.report_folds < 1:
        bad = "--folds" if opts.folds < 1 else "--report-folds"
        raise ConfigError(f"{bad} {min(opts.folds, opts.report_folds)}: give at least 1")
    if opts.refine_runs < 0:
        raise ConfigError(f"--refine-runs {opts.refine_runs}: give 0 or more")
    if opts.study.smoother.noise.mode == "auto":
        raise ConfigError(
            '--config: [noise] mode = "auto" would rescale every σ tune tries; tune chooses '
            'them itself: set mode = "config" (or drop the [noise] section)'
        )
    so = opts.study
    drive = DriveSpec(
        tuple(str(p) for p in paths),
        so.read,
        so.msg_dirs,
        so.topics,
        str(opts.truth) if opts.truth is not None else None,
    )
    start = opts.study.smoother
    choose, report = folds(drive, opts.windows, opts.duration_s, opts.folds, opts.report_folds)
    reading = reading_summary(load_drive(drive).rec.report)
    n = run_count(len(opts.params), opts.refine_runs) * opts.folds
    prog(
        f"tune: at most {n} runs of the smoother ({len(opts.params)} parameters, "
        f"{opts.folds} folds of {opts.windows} outages) on the {engine.describe()}, then "
        f"{LEVEL_ROUNDS * opts.folds} to level the σ and {2 * opts.report_folds} held-out runs"
    )
    with prog.bar(n, "tune") as bar:
        evaluator = _StudyEvaluator(drive, start, opts.study, choose, engine, bar)
        res = search(opts.params, evaluator, opts.refine_runs)
    if not math.isfinite(res.best_score):
        raise InputError(
            f"{drive.label}: every tuning run failed; the first: {evaluator.first_error or '?'}"
        )
    level, history = 0.0, []
    for k in range(LEVEL_ROUNDS):
        prog(f"tune: level of the σ, round {k + 1} (choosing windows)")
        h = held_out(drive, config_at(start, {**res.best, "level": level}), opts.study, choose)
        history.append({"level": math.exp(level), **h.to_dict()})
        if not (math.isfinite(h.sigma_ratio_rms) and h.sigma_ratio_rms > 0):
            break
        level += math.log(h.sigma_ratio_rms)
    level = float(np.clip(level, -BY_NAME["level"].high, BY_NAME["level"].high))
    tuned = config_at(start, {**res.best, "level": level})
    prog("tune: scoring the start and the chosen config on the held-out windows")
    scores = {
        "start": held_out(drive, start, opts.study, report),
        "tuned": held_out(drive, tuned, opts.study, report),
    }
    return TuneResult(
        start,
        tuned,
        res,
        choose,
        report,
        scores,
        opts.params,
        opts.origins,
        math.exp(level),
        history,
        reading,
    )


def tuned_toml(res: TuneResult, command: Sequence[str]) -> str:
    """The whole smoother config; every value the search could touch says its origin."""
    touched = set(BY_NAME["level"].keys) | {k for p in res.params for k in p.keys}
    s, t = res.held_out["start"], res.held_out["tuned"]
    head = [
        f"# Smoother config from `{' '.join(command)}` (gnss-ins {__version__}).",
        f"# Chosen by cross-validation: {res.search.runs} points × {len(res.choose)} runs, "
        f"each withholding {len(res.choose[0])} outages of {res.choose[0][0][1]:g} s",
        "# (starts "
        + "; ".join(", ".join(f"{w[0]:g}" for w in c) for c in res.choose)
        + f" s); scored on {len(res.report)} runs with others (starts "
        + "; ".join(", ".join(f"{w[0]:g}" for w in c) for c in res.report)
        + " s):",
        f"# held-out score (NLL of the withheld fixes) {s.nll:.3f} at the start, {t.nll:.3f} "
        f"tuned; withheld-fix median {s.withheld_median_m:.3f} → {t.withheld_median_m:.3f} m;",
        f"# error/σ RMS {s.sigma_ratio_rms:.2f} → {t.sigma_ratio_rms:.2f}.",
        f"# Then every σ × {res.level:.3g} (level: error/σ on the choosing windows).",
        "# Origins: 'tuned (×s of ORIGIN)' = chosen by the search and the level; otherwise",
        "# where the starting value came from. Tuned values rounded to 4 digits.",
    ]
    dropped = reading_dropped(res.reading)
    if dropped:
        roles = ", ".join(f"{r} {n}" for r, n in res.reading["dropped"].items() if n)
        head.append(
            f"# Reading left out {dropped} messages or rows of the drive ({roles}); the "
            "console and report.json (--report) give every count."
        )
    head.append("")
    out = []
    section = ""
    for line in config_to_toml(res.tuned).splitlines():
        if line.startswith("["):
            section = line.strip("[]")
        elif "=" in line and section:
            key = f"{section}.{line.split('=')[0].strip()}"
            if key in touched:
                ratio = config_value(res.tuned, key) / config_value(res.start, key)
                line = f"{line.split('=')[0].strip()} = {config_value(res.tuned, key):.4g}"
                origin = res.origins.get(key, "default")
                line += (
                    f"  # tuned (×{ratio:.3g} of {origin})"
                    if abs(ratio - 1.0) > 1e-9
                    else f"  # {origin} (kept by the search)"
                )
            elif key in res.origins:
                line += f"  # {res.origins[key]}"
        out.append(line)
    return "\n".join(head + out) + "\n"


def tune_report(res: TuneResult) -> dict[str, Any]:
    """report.json: profiles, chosen point, every trial, the held-out scores."""
    return {
        "choose_windows": [
            {"fold": k, "start_s": s, "duration_s": d}
            for k, c in enumerate(res.choose)
            for s, d in c
        ],
        "report_windows": [
            {"fold": k, "start_s": s, "duration_s": d}
            for k, c in enumerate(res.report)
            for s, d in c
        ],
        "runs": res.search.runs,
        "chosen": {p.name: math.exp(res.search.best.get(p.name, 0.0)) for p in res.params},
        "score": SCORE,
        "chosen_score": res.search.best_score,
        "level": res.level,
        "level_rounds": res.level_history,
        "profiles": {
            p.name: [{"scale": math.exp(x), "score": sc} for x, sc in res.search.profile(p.name)]
            for p in res.params
        },
        "trials": [
            {
                "phase": tr.phase,
                "scales": {k: math.exp(v) for k, v in tr.point.items()},
                "score": tr.score,
            }
            for tr in res.search.trials
        ],
        "held_out": {k: v.to_dict() for k, v in res.held_out.items()},
        "reading": res.reading,
    }


def write_tune(
    res: TuneResult, output: Path, report_dir: Path | None, command: Sequence[str], overwrite: bool
) -> list[Path]:
    """Write the tuned config and (with ``report_dir``) report.json and the profile figure."""
    import json

    written = []
    targets = [output] + ([report_dir / "report.json"] if report_dir else [])
    for p in targets:
        if p.exists() and not overwrite:
            raise OutputError(f"{p}: exists; give --overwrite or another path")
    written.append(
        write_text_file(output, tuned_toml(res, command), overwrite=overwrite, create_folder=True)
    )
    if report_dir is not None:
        report_dir.mkdir(parents=True, exist_ok=True)
        data = tune_report(res)
        (report_dir / "report.json").write_text(
            json.dumps(data, indent=2, default=float) + "\n", encoding="utf-8"
        )
        written.append(report_dir / "report.json")
        from gnss_ins.report.tune import plot_profiles

        written.append(plot_profiles(data, report_dir / "profiles.png"))
    return written


__all__ = ["BY_NAME", "TuneOptions", "TuneResult", "run_tune", "starting_config", "write_tune"]
