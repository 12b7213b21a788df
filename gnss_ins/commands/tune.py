"""``gnss-ins tune``: the graph's noise levels by cross-validation on the drive itself."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gnss_ins.commands.options import SubParsers, add_calib_options, add_read_options
from gnss_ins.progress import Progress

if TYPE_CHECKING:
    from gnss_ins.config.smoother import SmootherConfig


def add_parser(sub: SubParsers) -> None:
    p = sub.add_parser(
        "tune",
        help="choose the smoother's noise levels by cross-validation on withheld fixes",
        description=(
            "Withholds K outage windows per run and searches the noise levels (log-scales of "
            "the IMU, non-holonomic, magnetometer and GNSS sigmas) that minimise the "
            "mean negative log-likelihood of the withheld fixes under the smoother's own "
            "prediction (track + bridged Gauss-Markov error, with its sigma) (scipy's Powell "
            "after a one-at-a-time grid); K other windows "
            "score the start and the chosen config. Writes the whole smoother config."
        ),
    )
    p.add_argument(
        "files", nargs="+", type=Path, metavar="DRIVE_FILE", help="the drive's files (one drive)"
    )
    p.add_argument(
        "-o", "--output", type=Path, required=True, metavar="TUNED_TOML", help="config to write"
    )
    p.add_argument("--report", type=Path, metavar="DIR", help="write report.json and profiles.png")
    p.add_argument(
        "--truth",
        type=Path,
        metavar="TRUTH_CSV",
        help="the drive's truth (a simulated drive's truth.csv): the report adds the errors "
        "against it; no truth is read unless given",
    )
    p.add_argument(
        "--imu-noise", type=Path, metavar="NOISE_TOML", help="the [imu] values of gnss-ins allan"
    )
    p.add_argument(
        "--windows",
        type=int,
        default=3,
        metavar="WINDOWS",
        help="outages withheld together in one run (default: %(default)s)",
    )
    p.add_argument(
        "--folds",
        type=int,
        default=3,
        metavar="FOLDS",
        help="choosing runs per point, each with its own windows (default: %(default)s)",
    )
    p.add_argument(
        "--report-folds",
        type=int,
        default=1,
        metavar="HELD_OUT",
        help="held-out runs, each with its own windows, that score the start and the result "
        "(default: %(default)s)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=30.0,
        metavar="S",
        help="outage length, s (default: %(default)s)",
    )
    p.add_argument(
        "--params", metavar="A,B,...", help="parameters to tune (default: all; see the README)"
    )
    p.add_argument(
        "--refine-runs",
        type=int,
        default=20,
        metavar="RUNS",
        help="runs of the refinement (default: %(default)s)",
    )
    p.add_argument(
        "--workers", type=int, metavar="WORKERS", help="worker processes (default: all cores)"
    )
    p.add_argument(
        "--engine",
        choices=("local", "dask"),
        default="local",
        help="where runs execute (default: %(default)s)",
    )
    p.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="with --engine dask: an existing scheduler"
    )
    add_calib_options(p, "calibrate the magnetometer once from these circles files")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    add_read_options(
        p,
        config_help="the starting smooth config (smoother, [read], [calib], baseline "
        "sections, as for gnss-ins smooth; default: built-in)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gnss_ins.commands.study import _options
    from gnss_ins.config.smoother import read_smooth_config
    from gnss_ins.errors import ConfigError, OutputError
    from gnss_ins.study.engine import DaskEngine, LocalEngine
    from gnss_ins.tune.run import TuneOptions, run_tune, starting_config, write_tune
    from gnss_ins.tune.space import parameters

    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: give at least 1")
    if args.scheduler and args.engine != "dask":
        raise ConfigError("--scheduler needs --engine dask")
    if args.duration <= 0:
        raise ConfigError(f"--duration {args.duration:g}: give positive seconds")
    if args.output.exists() and not args.overwrite:
        raise OutputError(f"{args.output}: exists; give --overwrite or another path")
    params = parameters(args.params)
    full, written = read_smooth_config(args.config)
    study_opts = _options(args, full)
    source = f"config {args.config}" if args.config else "default"
    start, origins = starting_config(
        tuned_noise_mode(study_opts.smoother, written), source, args.imu_noise
    )
    from dataclasses import replace

    study_opts = replace(study_opts, smoother=start)
    opts = TuneOptions(
        study_opts,
        origins,
        args.windows,
        args.duration,
        params,
        args.refine_runs,
        args.folds,
        args.report_folds,
        args.truth,
    )
    engine = (
        DaskEngine(args.scheduler, args.workers)
        if args.engine == "dask"
        else LocalEngine(args.workers)
    )
    res = run_tune(args.files, opts, engine, Progress(quiet=args.quiet))
    command = ["gnss-ins", *sys.argv[1:]]
    files = write_tune(res, args.output, args.report, command, args.overwrite)
    print(res.text())
    for f in files:
        print(f"  wrote {f}")
    return 0


def tuned_noise_mode(cfg: SmootherConfig, written: Mapping[str, Any]) -> SmootherConfig:
    """tune chooses the σ itself, so its runs use them as written (``[noise] mode =
    "config"``) unless the file (its TOML as ``written``) asks for "auto" in so many words
    (refused by run_tune: the scales would undo every σ it tries); the shipped default,
    "auto", is not asked."""
    from dataclasses import replace

    if written.get("noise", {}).get("mode") == "auto":
        return cfg
    return replace(cfg, noise=replace(cfg.noise, mode="config"))
