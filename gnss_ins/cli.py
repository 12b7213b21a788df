"""The ``gnss-ins`` command line: collect each command's parser, run it, report errors.

Each command has one home (:mod:`gnss_ins.commands`, and :mod:`drivers.cli` for the serial
commands) with ``add_parser(sub)``; this module lists them in workflow order. Known errors
(:class:`~gnss_ins.errors.GnssInsError`) become one line on stderr and exit status 2; the
library itself never prints or exits.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from gnss_ins import __version__
from gnss_ins.commands import (
    allan,
    baseline,
    calibrate,
    demo,
    eval,
    export,
    inspect,
    simulate,
    smooth,
    study,
)
from gnss_ins.commands.options import HelpFormatter, SubParsers
from gnss_ins.errors import ConfigError, GnssInsError

EXIT_ERROR = 2


def _command_adders() -> list[Callable[[SubParsers], None]]:
    """Every command's ``add_parser``, in the order of a user's workflow."""
    from drivers import cli as driver_cli  # imports nothing from here: no cycle

    return [
        inspect.add_parser,
        calibrate.add_parser,
        baseline.add_parser,
        smooth.add_parser,
        eval.add_parser,
        study.add_parser,
        export.add_parser,
        simulate.add_parser,
        allan.add_parser,
        driver_cli.add_record_parser,
        driver_cli.add_replay_parser,
        demo.add_parser,
    ]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gnss-ins",
        description="Read, inspect and smooth low-cost IMU + GNSS car drives. Commands in "
        "the order of a workflow; `gnss-ins COMMAND --help` for each.",
    )
    parser.add_argument("--version", action="version", version=f"gnss-ins {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _command_adders():
        add(sub)
    for command in sub.choices.values():  # every command's help shows its defaults
        command.formatter_class = HelpFormatter
    return parser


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
