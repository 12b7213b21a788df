"""The ``gnss-ins`` command line: collect each command's parser, run it, report errors.

Each command has one home (:mod:`gnss_ins.commands`, and :mod:`drivers.cli` for the serial
commands) with ``add_parser(sub)``; this module lists them in workflow order. Known errors
(:class:`~gnss_ins.errors.GnssInsError`) become one line on stderr and exit status 2; the
library itself never prints or exits.

Standard output is guarded as Unix tools guard it: a reader that went away
(``gnss-ins simulate … | head``) ends the command quietly with the status of a process killed
by SIGPIPE (141), and a stdout that cannot be written (``> /dev/full``: ENOSPC, EIO) is one
line on stderr and exit status 2. Either way what was still buffered for stdout is dropped,
so Python's own flush at exit has nothing left to complain about.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any, TextIO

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
    tune,
)
from gnss_ins.commands.options import HelpFormatter, SubParsers
from gnss_ins.errors import ConfigError, GnssInsError

EXIT_ERROR = 2
EXIT_BROKEN_PIPE = 128 + 13
"""What a shell reports for a process killed by SIGPIPE (``simulate … | head``)."""


class _StdoutWriteError(Exception):
    """Writing standard output failed (raised by :class:`_GuardedStdout` only)."""

    def __init__(self, error: OSError) -> None:
        super().__init__(str(error))
        self.error = error


class _GuardedStdout:
    """``sys.stdout`` whose write and flush errors are told apart from every other OSError."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError as err:
            raise _StdoutWriteError(err) from err

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as err:
            raise _StdoutWriteError(err) from err

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def _drop_stdout() -> None:
    """Point the stdout descriptor at /dev/null: the buffered rest is dropped, not re-raised."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real descriptor (a test's capture): nothing to drop
        pass
    finally:
        os.close(devnull)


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
        tune.add_parser,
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
    real_stdout = sys.stdout
    sys.stdout = _GuardedStdout(real_stdout)
    try:
        try:
            code = _run(argv)
        except SystemExit:  # argparse's --help, --version and usage errors: flushed here too
            sys.stdout.flush()
            raise
        sys.stdout.flush()  # a closed pipe or a full disk shows here, not at interpreter exit
        return code
    except _StdoutWriteError as failed:
        _drop_stdout()
        if isinstance(failed.error, BrokenPipeError):
            return EXIT_BROKEN_PIPE  # the reader has gone (| head): quiet, as Unix tools are
        print(
            f"gnss-ins: error: cannot write to standard output ({failed.error.strerror}); "
            "what it shows is incomplete: send it to a file on a disk with room, or to a pipe",
            file=sys.stderr,
        )
        return EXIT_ERROR
    finally:
        sys.stdout = real_stdout


def _run(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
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
