"""The ``gnss-ins`` command line: parse arguments, call one library function, report.

Known errors (:class:`~gnss_ins.errors.GnssInsError`) become one line on stderr and exit
status 2; the library itself never prints or exits.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from gnss_ins import __version__
from gnss_ins.config import Config, load_config
from gnss_ins.errors import ConfigError, GnssInsError

EXIT_ERROR = 2


def add_msg_dir_option(p: argparse.ArgumentParser) -> None:
    """``--msg-dir DIR`` (repeatable), shared by every command that reads bags."""
    p.add_argument(
        "--msg-dir",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="folder with <pkg>/msg/*.msg for ROS2 sqlite3 bags (repeatable)",
    )


def _add_read_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, help="TOML config file (default: built-in defaults)")
    add_msg_dir_option(p)
    for role in ("imu", "mag", "gps"):
        p.add_argument(
            f"--{role}-topic",
            metavar="TOPIC",
            help=f"use this topic for the {role} stream when several qualify",
        )
    p.add_argument(
        "--time-order",
        choices=("error", "sort"),
        help="backwards time stamps: fail (default) or sort them (counted)",
    )


def _config(args: argparse.Namespace) -> Config:
    cfg = load_config(args.config)
    if args.time_order:
        cfg = dataclasses.replace(
            cfg, read=dataclasses.replace(cfg.read, time_order=args.time_order)
        )
    return cfg


def _topics(args: argparse.Namespace) -> dict[str, str]:
    return {r: t for r in ("imu", "mag", "gps") if (t := getattr(args, f"{r}_topic"))}


def _cmd_inspect(args: argparse.Namespace) -> int:
    from gnss_ins.inspect import format_text, inspect_inputs

    report = inspect_inputs(args.files, _config(args), args.msg_dir, _topics(args))
    print(json.dumps(report, indent=2) if args.json else format_text(report))
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from gnss_ins.demo import run_demo

    print(run_demo(args.output))
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from gnss_ins.sim.run import simulate_command

    summary = simulate_command(
        args.output,
        scenario=args.scenario,
        config=args.config,
        duration_s=args.duration,
        seed=args.seed,
        fmt=args.format,
        noiseless=args.noiseless,
        overwrite=args.overwrite,
    )
    print(summary)
    return 0


def _cmd_smooth(args: argparse.Namespace) -> int:
    from gnss_ins.smoother.run import parse_outage, run_smooth

    progress = (lambda line: print(f"  {line}", file=sys.stderr)) if not args.quiet else None
    res = run_smooth(
        args.files,
        args.output,
        config=args.smoother_config,
        read_cfg=_config(args),
        msg_dirs=args.msg_dir,
        topics=_topics(args),
        calib=args.calib,
        calib_from=args.calib_from,
        outages=[parse_outage(o) for o in args.gps_outage],
        truth=args.truth,
        baseline=not args.no_baseline,
        overwrite=args.overwrite,
        progress=progress,
    )
    s = res.summary
    print(
        f"smoothed {s['states']} states in {s['iterations']} iterations "
        f"({'converged' if s['converged'] else 'NOT converged'}); x_c {s['x_c_m']:.3f} ± "
        f"{s['x_c_sigma_m']:.3f} m, GNSS latency {s['gnss_latency_s']:.3f} s, antenna arm "
        f"{[round(v, 2) for v in s['gnss_antenna_lever_arm_m']]} m"
    )
    for warning in s.get("warnings", []):
        print(f"warning: {warning}")
    if "eval" in s:
        ev = s["eval"]
        print(
            f"against truth: horizontal RMSE {ev['horizontal']['rmse_m']:.2f} m, heading RMSE "
            f"{ev['heading_rmse_deg']:.2f}°"
        )
    print(f"run folder: {args.output}")
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from gnss_ins.eval.run import run_eval

    print(run_eval(args.run_folder, args.truth, overwrite=args.overwrite))
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from gnss_ins.calib.run import run_calibrate

    result = run_calibrate(
        args.files,
        args.output,
        plots_dir=args.plots,
        config=args.config,
        msg_dirs=args.msg_dir,
        topics=_topics(args),
        time_order=args.time_order,
        overwrite=args.overwrite,
    )
    print(result.summary())
    return 0


def _cmd_baseline(args: argparse.Namespace) -> int:
    from gnss_ins.baseline.run import run_baseline

    run = run_baseline(
        args.files,
        args.output,
        calib=args.calib,
        calib_from=args.calib_from or (),
        config=args.config,
        gps_outages=args.gps_outage,
        msg_dirs=args.msg_dir,
        topics=_topics(args),
        time_order=args.time_order,
        overwrite=args.overwrite,
    )
    print(run.text())
    return 0


def _add_baseline_parsers(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """``calibrate`` and ``baseline``: their --config is a baseline TOML file
    (configs/baseline.toml, a superset of configs/default.toml)."""
    p = sub.add_parser("calibrate", help="magnetometer hard / soft iron from a circles drive")
    p.add_argument("files", nargs="+", type=Path, metavar="CIRCLES_FILE", help="circles drive")
    p.add_argument(
        "-o", "--output", type=Path, required=True, metavar="FILE", help="calib.json to write"
    )
    p.add_argument("--plots", type=Path, metavar="DIR", help="write calibration.png here")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    _add_read_options(p)
    p.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser("baseline", help="complementary filter and dead reckoning of a drive")
    p.add_argument("files", nargs="+", type=Path, metavar="DRIVE_FILE", help="the drive")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--calib", type=Path, metavar="FILE", help="calib.json from calibrate")
    which.add_argument(
        "--calib-from",
        nargs="+",
        type=Path,
        metavar="CIRCLES_FILE",
        help="calibrate from these circles files first (default: from the drive itself)",
    )
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUT", help="the run folder")
    p.add_argument(
        "--gps-outage",
        action="append",
        default=[],
        metavar="START_S:DURATION_S",
        help="withhold the GPS fixes in this window (s from the first message; repeatable)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace a previous run's outputs")
    _add_read_options(p)
    p.set_defaults(func=_cmd_baseline)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gnss-ins",
        description="Read, inspect and smooth low-cost IMU + GNSS car drives.",
    )
    parser.add_argument("--version", action="version", version=f"gnss-ins {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("inspect", help="show the streams, rates, gaps and decisions of recordings")
    p.add_argument(
        "files",
        nargs="+",
        type=Path,
        metavar="FILE",
        help=".bag, .mcap, .db3, rosbag2 folder or .csv",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _add_read_options(p)
    p.set_defaults(func=_cmd_inspect)

    p = sub.add_parser("simulate", help="simulate a drive with known truth")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="DIR",
        help="output folder: drive.bag, truth.csv, truth.json, config.toml",
    )
    p.add_argument(
        "--scenario",
        choices=("circles", "city", "hills"),
        help="built-in scenario (configs/sim/NAME.toml); default circles",
    )
    p.add_argument("--config", type=Path, help="simulator TOML file (overrides --scenario)")
    p.add_argument("--duration", type=float, metavar="S", help="drive length, s")
    p.add_argument("--seed", type=int, help="random seed (layout and every error)")
    p.add_argument("--format", choices=("ros1", "mcap", "sqlite3"), default="ros1")
    p.add_argument(
        "--noiseless",
        action="store_true",
        help="no random errors, biases or outliers (distortions and latency kept)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty output folder")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("smooth", help="batch-optimize a drive in one GTSAM factor graph")
    p.add_argument("files", nargs="+", type=Path, metavar="DRIVE_FILE")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUT", help="run folder")
    p.add_argument("--smoother-config", type=Path, metavar="F", help="smoother TOML file")
    cal = p.add_mutually_exclusive_group()
    cal.add_argument("--calib", type=Path, help="calib.json from gnss-ins calibrate")
    cal.add_argument(
        "--calib-from",
        type=Path,
        nargs="+",
        default=[],
        metavar="CIRCLES_FILE",
        help="calibrate the magnetometer from these circles files first",
    )
    p.add_argument(
        "--no-baseline",
        action="store_true",
        help="do not run the complementary baseline for comparison",
    )
    p.add_argument(
        "--gps-outage",
        action="append",
        default=[],
        metavar="START_S:DURATION_S",
        help="withhold the fixes in this window (repeatable; s from the first IMU sample)",
    )
    p.add_argument(
        "--truth", type=Path, help="truth.csv of a simulated drive: also write eval.json"
    )
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty run folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    _add_read_options(p)
    p.set_defaults(func=_cmd_smooth)

    p = sub.add_parser("eval", help="errors of a run folder against a simulated truth")
    p.add_argument("run_folder", type=Path, metavar="RUN_FOLDER")
    p.add_argument("--truth", type=Path, required=True, help="truth.csv (truth.json beside it)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing eval.json")
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("demo", help="simulate drives and run the tool on them")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="DIR",
        help="empty or new folder for the outputs (default: a new temporary folder)",
    )
    p.set_defaults(func=_cmd_demo)

    _add_baseline_parsers(sub)
    _add_optional_commands(sub)
    return parser


def _add_optional_commands(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Commands whose parsers live with their code (the drivers own pyserial)."""
    from drivers.cli import add_parsers as add_driver_parsers

    add_driver_parsers(sub)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code: int = args.func(args)
    except ConfigError as err:
        print(f"gnss-ins: config error: {err}", file=sys.stderr)
        return EXIT_ERROR
    except GnssInsError as err:
        print(f"gnss-ins: error: {err}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("gnss-ins: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
