"""The driver commands of ``gnss-ins``: ``record`` and ``replay`` (collected by gnss_ins.cli).

This is the CLI layer: it parses arguments, installs the Ctrl-C / SIGTERM handlers, draws the
live status line on stderr, prints the summary, and calls one library function each
(:func:`drivers.recorder.record`, :func:`drivers.recorder.recover`,
:class:`drivers.replay.Replay`). Known errors become one line and exit status 2 in
:func:`gnss_ins.cli.main`.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import signal
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, TextIO

from gnss_ins.commands.options import SubParsers, add_msg_dir_option
from gnss_ins.errors import InputError

if TYPE_CHECKING:  # the drivers import pyserial and pyproj: only when a command runs
    from drivers.recorder import RecorderStatus
    from drivers.replay import OriginalStamps, Replay


EXIT_NOTHING_RECORDED = 2
_NON_TTY_STATUS_PERIOD_S = 1.0


def add_record_parser(sub: SubParsers) -> None:
    """Add ``record`` to the ``gnss-ins`` parser."""
    p = sub.add_parser(
        "record",
        help="record a VN-100 and a GNSS puck to a bag (no ROS needed)",
        description=(
            "Record a VN-100 IMU and/or an NMEA GNSS receiver to a new bag until Ctrl-C, "
            "SIGTERM or --duration. Writes sensor_msgs/Imu, MagneticField, NavSatFix and the "
            "raw lines; never overwrites a file. A lost device is retried every second."
        ),
    )
    src = p.add_argument_group("devices (or --replay / --recover)")
    src.add_argument("--imu", metavar="PORT", help="VN-100 serial port, e.g. /dev/ttyUSB0")
    src.add_argument("--gps", metavar="PORT", help="GNSS receiver serial port, e.g. /dev/ttyUSB1")
    src.add_argument(
        "--replay",
        nargs="+",
        type=Path,
        metavar="RECORDING",
        help="record from a replay of these recordings (bag/CSV) through pseudo-terminals, "
        "at their original rate, instead of from devices; stops at the end",
    )
    src.add_argument(
        "--recover",
        type=Path,
        metavar="DIR",
        help="rebuild the bag from the hidden .partial folder a killed recording left",
    )
    p.add_argument(
        "-o", "--output", type=Path, required=True, metavar="BAG", help="the bag to create"
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing output once the new bag is complete",
    )
    p.add_argument(
        "--format",
        choices=("ros1", "mcap", "sqlite3"),
        default="ros1",
        help="ros1: a .bag file (default); mcap, sqlite3: a ROS2 bag folder",
    )
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (> 0)")
    p.add_argument(
        "--imu-rate",
        type=int,
        metavar="HZ",
        help="set the VN-100 to output $VNYMR at HZ (1-200); without it nothing is sent",
    )
    p.add_argument("--imu-baud", type=int, default=115200, metavar="BAUD", help="default 115200")
    p.add_argument(
        "--imu-set-baud",
        type=int,
        metavar="BAUD",
        help="switch the VN-100 (register 5) and the port to BAUD after connecting",
    )
    p.add_argument("--gps-baud", type=int, default=4800, metavar="BAUD", help="default 4800")
    p.add_argument(
        "--status",
        choices=("auto", "on", "off"),
        default="auto",
        help="live status on stderr: auto = when stderr is a terminal (default)",
    )
    p.add_argument(
        "--speed",
        type=float,
        metavar="FACTOR",
        help="with --replay: time scale (2 plays twice as fast; the bag keeps the recording's "
        "time stamps)",
    )
    p.add_argument(
        "--msg-dir",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="with --replay: folder with <pkg>/msg/*.msg for ROS2 sqlite3 bags (repeatable)",
    )
    p.set_defaults(func=_cmd_record)


def add_replay_parser(sub: SubParsers) -> None:
    """Add ``replay`` to the ``gnss-ins`` parser."""
    p = sub.add_parser(
        "replay",
        help="play a recording's raw lines on two pseudo-terminals, as the devices would",
        description=(
            "Stream a recording's $VNYMR and NMEA lines into two pseudo-terminals at the "
            "original rate, so `gnss-ins record` (or any driver) can be run without hardware. "
            "Starts when both ports have been opened, unless --no-wait."
        ),
    )
    p.add_argument(
        "files", nargs="+", type=Path, metavar="RECORDING", help="bag(s) or CSV file(s) to play"
    )
    p.add_argument("--imu-link", type=Path, metavar="PATH", help="symlink to the IMU port")
    p.add_argument("--gps-link", type=Path, metavar="PATH", help="symlink to the GNSS port")
    p.add_argument(
        "--speed", type=float, default=1.0, metavar="FACTOR", help="time scale (2 = twice as fast)"
    )
    p.add_argument("--imu-baud", type=int, default=115200, metavar="BAUD", help="wire pacing")
    p.add_argument("--gps-baud", type=int, default=4800, metavar="BAUD", help="wire pacing")
    p.add_argument("--no-wait", action="store_true", help="start at once")
    add_msg_dir_option(p)
    p.set_defaults(func=_cmd_replay)


# ---------------------------------------------------------------------------------------


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""Ctrl-C, kill, and the terminal going away (an SSH session dropped): each closes the bag."""


@contextlib.contextmanager
def _stop_on_signals(stop: threading.Event, err: TextIO, doing: str) -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP set ``stop`` (the command then ends properly) instead of
    killing.

    ``doing``: what stopping means, for the message ("closing the bag").
    """

    def handler(signum: int, frame: FrameType | None) -> None:
        if not stop.is_set():
            with contextlib.suppress(OSError):  # a closed stderr must not keep us running
                err.write(f"\ngnss-ins: {signal.Signals(signum).name}: stopping, {doing}\n")
                err.flush()
        stop.set()

    previous = {s: signal.signal(s, handler) for s in _STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


class _StatusLine:
    """The live status: redrawn in place on a terminal, else a line a second when asked.

    A stderr that can no longer be written (``record … 2>&1 | head`` once head has gone)
    switches the status and the messages off: the recording goes on.
    """

    def __init__(self, stream: TextIO, mode: str) -> None:
        self.stream = stream
        self.tty = stream.isatty()
        self.enabled = mode == "on" or (mode == "auto" and self.tty)
        self.broken = False
        self.shown = False
        self.last_line_s = 0.0

    def _write(self, text: str) -> None:
        if self.broken:
            return
        try:
            self.stream.write(text)
            self.stream.flush()
        except OSError:
            self.broken, self.enabled = True, False

    def show(self, text: str) -> None:
        if not self.enabled:
            return
        if self.tty:
            self._write(f"\r{text}\x1b[K")
            self.shown = True
        else:
            now = time.monotonic()
            if now - self.last_line_s < _NON_TTY_STATUS_PERIOD_S:
                return
            self.last_line_s = now
            self._write(text + "\n")

    def clear(self) -> None:
        if self.shown:
            self._write("\r\x1b[K")
            self.shown = False

    def message(self, text: str) -> None:
        self.clear()
        self._write(text + "\n")


def _cmd_record(args: argparse.Namespace) -> int:
    from drivers.recorder import (
        RecorderEvent,
        RecordOptions,
        format_status,
        format_summary,
        record,
        recover,
    )
    from drivers.replay import check_replay_options
    from drivers.vn100 import Vn100Config

    sources = [bool(args.imu or args.gps), bool(args.replay), args.recover is not None]
    if sum(sources) != 1:
        raise InputError(
            "give the devices (--imu PORT and/or --gps PORT), or --replay FILE, or "
            "--recover DIR: exactly one of these"
        )
    if args.recover is not None:
        summary = recover(args.recover, args.output, args.format, overwrite=args.overwrite)
        print(format_summary(summary))
        return 0 if summary.path is not None else EXIT_NOTHING_RECORDED
    if not args.replay and (args.speed is not None or args.msg_dir):
        raise InputError(
            "--speed and --msg-dir belong to --replay; leave them out when recording devices"
        )
    if args.replay and (args.imu_rate is not None or args.imu_set_baud is not None):
        raise InputError(
            "--imu-rate and --imu-set-baud configure a real VN-100; a replay does not answer "
            "commands: leave them out with --replay"
        )
    # Every number is checked here, before a file is read or a port opened.
    options = RecordOptions(
        output=args.output,
        fmt=args.format,
        imu_port=args.imu,
        gps_port=args.gps,
        imu_baud=args.imu_baud,
        gps_baud=args.gps_baud,
        imu_config=Vn100Config(rate_hz=args.imu_rate, set_baud=args.imu_set_baud),
        duration_s=args.duration,
        overwrite=args.overwrite,
    )
    speed = 1.0 if args.speed is None else args.speed
    if args.replay:
        check_replay_options(speed, args.imu_baud, args.gps_baud)

    err = sys.stderr
    status = _StatusLine(err, args.status)
    replay = None
    if args.replay:
        from drivers.replay import Replay, replay_script

        script = replay_script(args.replay, args.msg_dir)
        for note in script.notes:
            status.message(f"gnss-ins record: replay: {note}")
        replay = Replay(script, speed=speed, imu_baud=args.imu_baud, gps_baud=args.gps_baud)
    stop = threading.Event()

    def on_event(event: RecorderEvent) -> None:
        if event.kind == "recording":
            how = "Ctrl-C to stop" if replay is None else "until the replay ends"
            status.message(f"gnss-ins record: {event.message}; {how}")
            if replay is not None:
                replay.begin()
                watch = (replay, stop, latest)
                threading.Thread(target=_stop_after_replay, args=watch, daemon=True).start()
        else:
            status.message(f"gnss-ins record: {event.role}: {event.message}")

    latest: list[RecorderStatus] = []

    def on_status(s: RecorderStatus) -> None:
        latest[:] = [s]
        status.show(format_status(s))

    try:
        replayed = None
        if replay is not None:
            ports = replay.paths
            options = dataclasses.replace(
                options, imu_port=ports.get("imu"), gps_port=ports.get("gps")
            )
            replayed = replay.original_stamps()
        with _stop_on_signals(stop, err, "closing the bag"):
            summary = record(
                options, stop, on_status=on_status, on_event=on_event, replayed=replayed
            )
    finally:
        status.clear()
        if replay is not None:
            replay.close()
    print(format_summary(summary))
    if replay is not None and replayed is not None:
        _report_replay(replay, replayed, args)
    if summary.path is None:
        print(
            f"gnss-ins: error: no valid line was recorded in {summary.duration_s:.1f} s, so no "
            "bag was written; check the ports, the baud rates and the drops above",
            file=err,
        )
        return EXIT_NOTHING_RECORDED
    return 0


def _report_replay(
    replay: Replay, replayed: dict[str, OriginalStamps], args: argparse.Namespace
) -> None:
    """What the replay did: its speed, the stamps kept, and the lines its devices dropped."""
    print(
        f"  replay at {replay.speed:g}x: played {replay.play_s:.1f} s; the bag keeps the "
        f"recording's time stamps ({replay.script.duration_s:.1f} s)"
    )
    for role, total in replay.script_lines().items():
        stamps = replayed.get(role)
        if stamps is None:
            continue
        sent = len(stamps.emulator.sent)
        line = f"    {role}: {sent} of {total} lines sent"
        if stamps.dropped:
            line += f", {stamps.dropped} dropped by the device (its output buffer overflowed)"
        if stamps.unmatched:
            line += f"; {stamps.unmatched} lines not matched: stamped from the host clock"
        print(line)
        if stamps.dropped:
            for text in replay_drop_warnings(replay, role, total, args.imu_baud, args.gps_baud):
                print(f"gnss-ins record: warning: {text}", file=sys.stderr)


def replay_drop_warnings(
    replay: Replay, role: str, total: int, imu_baud: int, gps_baud: int
) -> list[str]:
    """Why a replayed device dropped lines, and what would keep them.

    Two causes, counted apart by the emulator: the *wire* (the baud rate carries fewer bits
    than the lines need: the sensor's own buffer overflows, whatever the speed) and the
    *host* (the recorder did not read the port in time: a busy machine, or a replay too
    fast). At ``--speed S`` the port is paced at S × the baud and the lines need S × their
    recording's rate; a higher baud rate only helps the first.
    """
    from drivers.timing import BITS_PER_BYTE_8N1
    from drivers.vn100 import BAUD_RATES

    emu = replay.emulators[role]
    items = replay.script.imu if role == "imu" else replay.script.gps
    need = sum(len(b) for _, b in items) * BITS_PER_BYTE_8N1 / replay.script.duration_s
    baud = imu_baud if role == "imu" else gps_baud
    speed = replay.speed
    at = f" ({need * speed:.0f} bit/s at {speed:g}x, the port paced at {baud * speed:.0f})"
    out = []
    wire, host = emu.dropped_wire, emu.dropped - emu.dropped_wire
    if wire:
        faster = next((b for b in BAUD_RATES if b >= need), None) if role == "imu" else None
        advice = f"; give --imu-baud {faster}" if faster else ""
        out.append(
            f"the replay dropped {wire} of {total} {role.upper()} lines on the wire: they "
            f"need {need:.0f} baud{at if speed != 1 else ''} and --{role}-baud is "
            f"{baud}{advice}"
        )
    if host:
        out.append(
            f"the replay dropped {host} of {total} {role.upper()} lines because the recorder "
            f"did not read them in time ({need * speed:.0f} bit/s at {speed:g}x; the "
            "machine may be busy): give a lower --speed, or record on a quieter machine"
        )
    return out


def _stop_after_replay(replay: Replay, stop: threading.Event, latest: list[RecorderStatus]) -> None:
    """Stop the recording once the recorder has read every byte the replay wrote."""
    replay.wait_done(replay.play_s * 2 + 60.0)
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and not stop.is_set():
        read = {s.role: s.bytes_read for s in latest[0].streams} if latest else {}
        written = {role: e.bytes_written for role, e in replay.emulators.items()}
        if all(read.get(role) == n for role, n in written.items()):
            break
        time.sleep(0.02)
    stop.set()


def _cmd_replay(args: argparse.Namespace) -> int:
    from drivers.replay import Replay, check_replay_options, replay_script

    check_replay_options(args.speed, args.imu_baud, args.gps_baud)
    script = replay_script(args.files, args.msg_dir)
    err = sys.stderr
    for note in script.notes:
        print(f"gnss-ins replay: {note}", file=err)
    stop = threading.Event()
    with (
        _stop_on_signals(stop, err, "closing the ports"),
        Replay(
            script,
            imu_link=args.imu_link,
            gps_link=args.gps_link,
            speed=args.speed,
            imu_baud=args.imu_baud,
            gps_baud=args.gps_baud,
        ) as replay,
    ):
        for role, path in replay.paths.items():
            print(f"{role}: {path}", flush=True)
        if not args.no_wait:
            print("gnss-ins replay: waiting for a program to open every port", file=err)
            while not replay.hosts_connected() and not stop.wait(0.1):
                pass
        if not stop.is_set():
            replay.begin()
            print(
                f"gnss-ins replay: playing {replay.play_s:.1f} s; Ctrl-C to stop",
                file=err,
            )
            done = threading.Thread(
                target=replay.wait_done, args=(replay.play_s * 2 + 60,), daemon=True
            )
            done.start()
            while done.is_alive() and not stop.wait(0.2):
                pass
        for role, (sent, dropped) in replay.counts().items():
            print(f"gnss-ins replay: {role}: {sent} lines sent, {dropped} dropped", file=err)
    return 0
