"""``gnss-ins study outage|montecarlo|sweep``: many runs of both estimators, one folder."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from gnss_ins.commands.options import (
    HelpFormatter,
    SubParsers,
    add_calib_options,
    add_quiet_option,
    add_read_options,
    progress_of,
    topics,
)

if TYPE_CHECKING:
    from gnss_ins.config.smoother import SmoothConfig


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="STUDY_FOLDER",
        help="the study folder (a repeated command continues the study in it)",
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="WORKERS",
        help="worker processes (default: all cores; with --engine dask, the LocalCluster's)",
    )
    p.add_argument(
        "--engine",
        choices=("local", "dask"),
        default="local",
        help="where runs execute: a local process pool or dask.distributed",
    )
    p.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="with --engine dask: an existing scheduler (default: a LocalCluster)",
    )
    p.add_argument("--retry-failed", action="store_true", help="run the failed runs again")
    add_calib_options(p, "calibrate the magnetometer once from these circles files")
    add_quiet_option(p)
    add_read_options(
        p,
        config_help="the smooth config for every run: smoother, [read], [calib] and baseline "
        "sections, as for gnss-ins smooth (default: built-in; montecarlo: "
        "configs/smoother-sim.toml)",
    )


def _drives(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "files",
        nargs="+",
        metavar="DRIVE_FILE",
        help="one drive per argument; join a drive's IMU and GPS files with '+'",
    )
    p.add_argument(
        "--durations", default="30", metavar="S,S,...", help="outage durations in seconds"
    )
    p.add_argument(
        "--windows", type=int, default=5, metavar="WINDOWS", help="outage places per drive"
    )
    p.add_argument(
        "--truth",
        action="append",
        default=[],
        metavar="TRUTH_CSV",
        help="a drive's truth (a simulated drive's truth.csv): its runs are scored against it "
        "too (sweep: against it instead of outages); with several drives write "
        "DRIVE_FILE:TRUTH_CSV (any file of that drive); repeatable. No truth is read unless "
        "given",
    )


def add_parser(sub: SubParsers) -> None:
    p = sub.add_parser(
        "study",
        help="outage, Monte-Carlo and sweep studies over many runs",
        description="Run both estimators over many outages, simulated drives or config "
        "values, on a local process pool or a Dask cluster; results stream to "
        "STUDY_FOLDER/results.csv, a repeated command continues, and summary.csv, figures "
        "and report.html are written at the end.",
    )
    kinds = p.add_subparsers(
        dest="study", required=True, metavar="KIND", help="outage, montecarlo or sweep"
    )
    o = kinds.add_parser(
        "outage",
        help="GPS outages of several durations over real drives",
        description="For each drive, --windows places over its moving parts times each of "
        "--durations, one outage per run, scored at the withheld fixes.",
        formatter_class=HelpFormatter,
    )
    _drives(o)
    _common(o)
    m = kinds.add_parser(
        "montecarlo",
        help="simulated drives with known truth",
        description="--runs simulated drives per combination of --vary values (the same "
        "seeds in each), scored against their truth.",
        formatter_class=HelpFormatter,
    )
    m.add_argument("--scenario", default="city", help="simulator scenario (circles, city, hills)")
    m.add_argument("--sim-config", type=Path, metavar="SIM_TOML", help="simulator TOML file")
    m.add_argument("--runs", type=int, default=10, metavar="RUNS", help="drives per group")
    m.add_argument("--duration", type=float, default=300.0, metavar="S", help="drive length")
    m.add_argument("--seed", type=int, default=1, help="the first seed (then +1 per run)")
    m.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=V1,V2",
        help="simulator key (or smoother.KEY) values; groups are their product (repeatable)",
    )
    _common(m)
    s = kinds.add_parser(
        "sweep",
        help="the product of smoother config values in GRID.toml",
        description="Every combination of the smoother values in GRID_TOML on every drive: "
        "outages on drives without a truth, the truth on drives given one (--truth).",
        formatter_class=HelpFormatter,
    )
    s.add_argument("grid", type=Path, metavar="GRID_TOML", help="smoother keys with value lists")
    _drives(s)
    _common(s)
    p.set_defaults(func=run)


def _options(args: argparse.Namespace, full: SmoothConfig):  # type: ignore[no-untyped-def]
    """The study's options from the one smooth config (``--config``, read by the caller once)
    and the other arguments."""
    from gnss_ins.config.common import Config
    from gnss_ins.study.run import StudyOptions

    read = full.read
    if args.time_order:
        read = dataclasses.replace(read, time_order=args.time_order)
    rcfg = Config(read, full.stationary)
    cal, source = None, StudyOptions().calibration_source
    if args.calib is not None:
        from gnss_ins.calib.magcal import load_calibration

        cal, source = load_calibration(args.calib), f"{args.calib}"
    elif args.calib_from:
        from gnss_ins.calib.drive import calibrate_circles
        from gnss_ins.io.load import load_recording

        circles = load_recording(
            list(args.calib_from), rcfg, args.msg_dir, topics(args), require=("imu",)
        )
        cal = calibrate_circles(
            circles, full.calib, rcfg.stationary, [str(c) for c in args.calib_from]
        )
        source = f"calibrated from {', '.join(map(str, args.calib_from))} ({cal.method})"
    return StudyOptions(
        smoother=full.smoother,
        baseline=full.baseline,
        read=rcfg,
        msg_dirs=tuple(str(d) for d in args.msg_dir),
        topics=tuple(sorted(topics(args).items())),
        calibration=cal,
        calibration_source=source,
    )


def run(args: argparse.Namespace) -> int:
    from gnss_ins.config.sim import SIM_SMOOTHER_CONFIG
    from gnss_ins.config.smoother import load_smooth_config
    from gnss_ins.errors import ConfigError
    from gnss_ins.recording import reading_lines, reading_warnings
    from gnss_ins.study.engine import DaskEngine, LocalEngine
    from gnss_ins.study.run import (
        plan_montecarlo,
        plan_outage,
        plan_sweep,
        run_study,
        truths_for,
    )
    from gnss_ins.study.spec import parse_durations, parse_vary, read_grid

    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: give at least 1")
    if args.scheduler and args.engine != "dask":
        raise ConfigError("--scheduler needs --engine dask")
    if args.study == "montecarlo":
        from gnss_ins.config.sim import resolve_sim_config

        if args.runs < 1:
            raise ConfigError(f"--runs {args.runs}: give at least 1")
        opts = _options(args, load_smooth_config(args.config or SIM_SMOOTHER_CONFIG))
        sim = resolve_sim_config(args.scenario, args.sim_config, args.duration, args.seed)
        plan = plan_montecarlo(sim, args.runs, args.seed, parse_vary(args.vary), opts)
    else:
        if args.windows < 1:
            raise ConfigError(f"--windows {args.windows}: give at least 1")
        opts = _options(args, load_smooth_config(args.config))
        drives = [[Path(p) for p in f.split("+")] for f in args.files]
        truths = truths_for(drives, args.truth)
        durations = parse_durations(args.durations)
        if args.study == "outage":
            plan = plan_outage(drives, durations, args.windows, opts, truths)
        else:
            grid = read_grid(str(args.grid))
            plan = plan_sweep(grid, drives, durations, args.windows, opts, truths)
    engine = (
        DaskEngine(args.scheduler, args.workers)
        if args.engine == "dask"
        else LocalEngine(args.workers)
    )
    out = run_study(
        plan,
        args.output,
        engine,
        opts=opts,
        command=["gnss-ins", *sys.argv[1:]],
        progress=progress_of(args),
        retry_failed=args.retry_failed,
    )
    print(
        f"study {plan.kind}: {out.total} runs ({out.computed} computed now, {out.skipped} "
        f"already done, {out.failed_runs} failed) -> {out.folder}"
    )
    several = len(out.reading) > 1
    for drive, reading in out.reading.items():
        for line in reading_lines(reading, drive if several else ""):
            print(line)
    if out.runs_with_drops:
        print(
            f"  read: the reader left messages or samples out of the drive of "
            f"{out.runs_with_drops} run(s); results.csv's column read_dropped says how many"
        )
    print(f"  results: {out.folder / 'results.csv'}; summary: {out.folder / 'summary.csv'}")
    print(f"  report: {out.folder / 'report.html'}")
    for drive, reading in out.reading.items():
        for w in reading_warnings(reading):
            print(f"warning: {w}" + (f" ({drive})" if several else ""))
    if out.failed_runs:
        print(
            f"warning: {out.failed_runs} runs failed (the first: {out.first_error}); every "
            "error is in results.csv"
        )
    return 0
