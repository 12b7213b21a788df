"""Sensor emulators on pseudo-terminals: exercise the drivers without hardware.

* :class:`PtyPort` is a "USB serial device": a pty pair whose slave path (or a stable
  symlink to it) a driver opens with pyserial for real. :meth:`PtyPort.unplug` makes the
  device vanish as a USB unplug does, :meth:`PtyPort.replug` brings it back under the same
  link.
* :class:`Vn100Model` answers ``$VNWRG`` / ``$VNRRG`` as the VN-100 User Manual (VectorNav
  UM001 rev. 1.2.8, sections 5.1-5.3, registers 5-7, error codes) says the sensor does, and
  can be told to answer a register wrongly (silence, a garbled reply, another value, an
  error code) to test the driver's handling of each answer. Only output types 0 (off) and
  14 (VNYMR) are emulated; others are refused with error 7.
* :class:`LineEmulator` writes lines to a port at their due times and paced by the wire
  time at the device's baud rate, with the sensor's own output buffer (2048 bytes on the
  VN-100): when the host does not read and the buffer is full, new lines are dropped and
  counted, as a real sensor drops them (there is no flow control on these links).

Lines come from a script of ``(offset_s, bytes)`` items, written exactly as given
(:func:`script_at_rate`, :func:`puck_script` for a GNSS puck's seconds, or the replay of a
recording in :mod:`drivers.replay`), or, with a :class:`Vn100Model`, from a list of
``$VNYMR`` lines repeated at the model's output rate.
"""

from __future__ import annotations

import contextlib
import fcntl
import itertools
import math
import os
import select
import termios
import threading
import time
import tty
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from drivers.framing import LineFramer
from drivers.timing import BITS_PER_BYTE_8N1
from drivers.vn100 import (
    ADOR_OFF,
    ADOR_VNYMR,
    BAUD_RATES,
    OUTPUT_RATES_HZ,
    REG_ADOF,
    REG_ADOR,
    REG_BAUD,
    min_baud_for,
)
from gnss_ins.io.lines import (
    LineStatus,
    SatelliteInView,
    format_gga,
    format_gll,
    format_gsa,
    format_gsv,
    format_rmc,
    format_vtg,
    split_sentence,
    with_checksum,
)

VN100_OUTPUT_BUFFER_BYTES = 2048
"""The VN-100's output buffer (manual, error 11 "output buffer overflow")."""

_STANDARD_BAUDS = (4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)
_SPEEDS = {getattr(termios, f"B{b}"): b for b in _STANDARD_BAUDS if hasattr(termios, f"B{b}")}


class PtyPort:
    """A pseudo-terminal standing in for a serial device (the master end is the device)."""

    def __init__(self, link: Path | str | None = None) -> None:
        """Open the pair; ``link``, when given, is a symlink kept pointing at the slave."""
        self.link = Path(link) if link is not None else None
        self.master_fd = -1
        self._slave_fd = -1
        self.slave_name = ""
        self.generation = 0
        """Incremented by every :meth:`unplug`: a writer's buffered bytes die with the device."""
        self._open_pair()

    def _open_pair(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self.master_fd, self._slave_fd = master, slave
        self.slave_name = os.ttyname(slave)
        self._initial_attrs = termios.tcgetattr(slave)
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + ".new")
            tmp.unlink(missing_ok=True)
            tmp.symlink_to(self.slave_name)
            tmp.replace(self.link)

    @property
    def path(self) -> str:
        """What a driver opens: the symlink when there is one, else the slave device."""
        return str(self.link) if self.link is not None else self.slave_name

    @property
    def plugged(self) -> bool:
        return self.master_fd >= 0

    def unplug(self) -> None:
        """The device vanishes: reads on the host fail, the path no longer opens."""
        for fd in (self.master_fd, self._slave_fd):
            if fd >= 0:
                os.close(fd)
        self.master_fd = self._slave_fd = -1
        self.generation += 1
        if self.link is not None:
            self.link.unlink(missing_ok=True)

    def replug(self) -> None:
        """A new pty under the same link (a device plugged back in)."""
        if self.link is None:
            raise ValueError("replug needs a link path; create the PtyPort with link=...")
        if self.plugged:
            self.unplug()
        self._open_pair()

    def unread_bytes(self) -> int:
        """Bytes written by the device that the host has not read yet."""
        if self._slave_fd < 0:
            return 0
        raw = fcntl.ioctl(self._slave_fd, termios.FIONREAD, b"\0\0\0\0")
        return int.from_bytes(raw, "little")

    def host_configured(self) -> bool:
        """Whether a host has opened and set up the port (its terminal settings changed).

        A heuristic: pyserial (like minicom or screen) reconfigures the terminal on open.
        """
        if self._slave_fd < 0:
            return False
        return bool(termios.tcgetattr(self._slave_fd) != self._initial_attrs)

    def host_baud(self) -> int | None:
        """The baud rate the host set on its end (None when not a standard one)."""
        if self._slave_fd < 0:
            return None
        return _SPEEDS.get(termios.tcgetattr(self._slave_fd)[4])

    def close(self) -> None:
        self.unplug()


# ---------------------------------------------------------------------------------------
# The VN-100's command interface.

Override = Literal["silent", "garbled", "wrong_value"] | int
"""How :class:`Vn100Model` mis-answers a register: no answer, a reply with a bad checksum,
an echo with another value, or ``$VNERR`` with this code."""


@dataclass
class Vn100Model:
    """Registers 5, 6, 7 of a VN-100 and its answers to commands (see the module docstring).

    ``overrides`` maps a register to a wrong answer; ``commands`` records every command
    received, as text.
    """

    baud: int = 115200
    ador: int = ADOR_VNYMR
    adof_hz: float = 40.0
    overrides: dict[int, Override] = field(default_factory=dict)
    commands: list[str] = field(default_factory=list)

    @property
    def rate_hz(self) -> float:
        return self.adof_hz if self.ador == ADOR_VNYMR else 0.0

    def handle(self, line: bytes) -> list[bytes]:
        """The sensor's answer (zero or one line, with ``\\r\\n``) to one received line."""
        text = line.decode("ascii", errors="replace")
        self.commands.append(text)
        fields, status = split_sentence(line)
        if status is LineStatus.BAD_CHECKSUM:
            return [_err(3)]
        if status not in (LineStatus.OK, LineStatus.NO_CHECKSUM) or not fields:
            return [_err(4)]
        head, args = fields[0], fields[1:]
        if head not in ("VNWRG", "VNRRG"):
            return [_err(4)]
        if not args:
            return [_err(5)]
        try:
            register = int(args[0])
        except ValueError:
            return [_err(7)]
        if register not in (REG_BAUD, REG_ADOR, REG_ADOF):
            return [_err(8)]
        override = self.overrides.get(register)
        if override == "silent":
            return []
        if head == "VNRRG":
            if len(args) > 1:
                return [_err(6)]
            return [_reply("VNRRG", register, self._value(register), override)]
        if len(args) < 2:
            return [_err(5)]
        if len(args) > 3:  # value, and the optional serial port number
            return [_err(6)]
        if isinstance(override, int):
            return [_err(override)]
        error = self._write(register, args[1])
        if error:
            return [_err(error)]
        return [_reply("VNWRG", register, args[1], override)]

    def _value(self, register: int) -> str:
        if register == REG_BAUD:
            return str(self.baud)
        if register == REG_ADOR:
            return str(self.ador)
        return f"{self.adof_hz:g}"

    def _write(self, register: int, text: str) -> int:
        """Apply a write; the error code, or 0."""
        try:
            value = int(text)
        except ValueError:
            return 7
        if register == REG_BAUD:
            if value not in BAUD_RATES:
                return 7
            self.baud = value
        elif register == REG_ADOR:
            if value not in (ADOR_OFF, ADOR_VNYMR):
                return 7
            self.ador = value
        else:
            if value not in OUTPUT_RATES_HZ:
                return 7
            if min_baud_for(value) > self.baud:
                return 12
            self.adof_hz = float(value)
        return 0


def _err(code: int) -> bytes:
    return (with_checksum(f"VNERR,{code:02X}") + "\r\n").encode("ascii")


def _reply(head: str, register: int, value: str, override: Override | None) -> bytes:
    if override == "wrong_value":
        value = "0" if value != "0" else "1"
    line = with_checksum(f"{head},{register:02d},{value}")
    if override == "garbled":
        line = line[:-2] + ("00" if line[-2:] != "00" else "01")
    return (line + "\r\n").encode("ascii")


# ---------------------------------------------------------------------------------------
# Writing lines.


def script_at_rate(
    lines: Iterable[str | bytes], rate_hz: float, start_s: float = 0.0
) -> list[tuple[float, bytes]]:
    """``(offset_s, line + CRLF)`` items, one every ``1 / rate_hz`` s from ``start_s``."""
    return [(start_s + k / rate_hz, crlf(line)) for k, line in enumerate(lines)]


PUCK_SENTENCES = ("GGA", "GSA", "GSV", "RMC")
"""What a BU-353S4 sends each second by default (SiRF Star IV); GLL and VTG are the others
it can be set to send."""

PUCK_SKY = (
    SatelliteInView(2, 45.0, 123.0, 40.0),
    SatelliteInView(5, 30.0, 45.0, 35.0),
    SatelliteInView(12, 60.0, 270.0, 42.0),
    SatelliteInView(13, 10.0, 300.0, 20.0),
    SatelliteInView(15, 25.0, 180.0, 31.0),
    SatelliteInView(29, 5.0, 10.0, math.nan),  # in view, not tracked
)


@dataclass(frozen=True)
class PuckSecond:
    """One second of a GNSS puck's output: its fix and motion (WGS-84, metres, m/s)."""

    utc_s_of_day: float
    lat_deg: float
    lon_deg: float
    alt_m: float = 10.0
    speed_mps: float = 0.0
    course_deg: float = 0.0
    date_ymd: tuple[int, int, int] = (2024, 3, 24)


def puck_lines(
    second: PuckSecond,
    sentences: Sequence[str] = PUCK_SENTENCES,
    sky: Sequence[SatelliteInView] = PUCK_SKY,
) -> list[str]:
    """The sentences a puck sends in one second, in the order given, each with checksum."""
    tracked = tuple(s.prn for s in sky if not math.isnan(s.snr_dbhz))
    p = second
    make = {
        "GGA": lambda: [
            format_gga(p.utc_s_of_day, p.lat_deg, p.lon_deg, 1, len(tracked), 1.2, p.alt_m)
        ],
        "GLL": lambda: [format_gll(p.utc_s_of_day, p.lat_deg, p.lon_deg)],
        "GSA": lambda: [format_gsa(3, tracked, 2.1, 1.2, 1.7)],
        "GSV": lambda: format_gsv(sky),
        "RMC": lambda: [
            format_rmc(p.utc_s_of_day, p.date_ymd, p.lat_deg, p.lon_deg, p.speed_mps, p.course_deg)
        ],
        "VTG": lambda: [format_vtg(p.speed_mps, p.course_deg)],
    }
    unknown = [k for k in sentences if k not in make]
    if unknown:
        raise ValueError(f"puck sentences {unknown} unknown; known: {', '.join(make)}")
    return [line for kind in sentences for line in make[kind]()]


def puck_script(
    seconds: Iterable[PuckSecond],
    sentences: Sequence[str] = PUCK_SENTENCES,
    rate_hz: float = 1.0,
) -> list[tuple[float, bytes]]:
    """A puck's script: each second's sentences (:func:`puck_lines`) as one burst."""
    return [
        (k / rate_hz, crlf(line))
        for k, second in enumerate(seconds)
        for line in puck_lines(second, sentences)
    ]


def crlf(line: str | bytes) -> bytes:
    """A line as the device sends it: ASCII bytes ending in ``\\r\\n``."""
    data = line.encode("ascii") if isinstance(line, str) else line
    return data if data.endswith(b"\r\n") else data + b"\r\n"


class LineEmulator(threading.Thread):
    """Write a device's lines to a :class:`PtyPort` on time (see the module docstring).

    Args:
        port: where to write.
        script: ``(offset_s, bytes)`` items in time order, each written whole and exactly
            as given (end lines with :func:`crlf`; leave it off to cut a line); offsets are
            from :meth:`begin` (or from the thread's start when ``autostart``).
        model: a VN-100: answer its commands and, after the script, stream ``stream_lines``
            (cycled) at its output rate until stopped, or ``stream_count`` of them.
        baud: the device's baud rate, for pacing (None: no pacing). With a model, the
            model's baud rate is used, and lines are garbled while the host's baud rate
            differs from it.
        buffer_bytes: the device's output buffer; lines that do not fit are dropped.
        speed: time scale of the script (2.0 plays twice as fast).
        autostart: start writing when the thread starts, else wait for :meth:`begin`.
        pacing: False writes each line when due, as fast as the pty takes it (no wire time).
    """

    def __init__(
        self,
        port: PtyPort,
        script: Sequence[tuple[float, bytes]] = (),
        *,
        model: Vn100Model | None = None,
        stream_lines: Sequence[bytes] = (),
        stream_count: int | None = None,
        baud: int | None = None,
        buffer_bytes: int = VN100_OUTPUT_BUFFER_BYTES,
        speed: float = 1.0,
        autostart: bool = True,
        pacing: bool = True,
    ) -> None:
        super().__init__(daemon=True, name=f"emulator {port.path}")
        self.port = port
        self.script = list(script)
        self.model = model
        self.stream_lines = [crlf(s) for s in stream_lines]
        self.stream_count = stream_count
        self.baud = baud
        self.buffer_bytes = buffer_bytes
        self.speed = speed
        self.pacing = pacing
        self.sent: list[bytes] = []
        """Every line fully handed to the port, in order (dropped ones excluded)."""
        self.sent_offsets_s: list[float] = []
        """The script offset of each line of :attr:`sent` (appended before its bytes go out)."""
        self.dropped = 0
        """Lines lost: the device buffer overflowed (see :meth:`_admit`) or the host did not
        read (the pty's buffer and then the device's filled up)."""
        self.dropped_wire = 0
        self.garbled = 0
        self.bytes_written = 0
        """Bytes the port accepted (compare with the host's count to know it read them)."""
        self.script_done = threading.Event()
        self._stop_event = threading.Event()
        self._go = threading.Event()
        if autostart:
            self._go.set()
        self._out = bytearray()
        self._framer = LineFramer()
        self._t0 = 0.0
        self._last_write = 0.0
        self._wire_free = 0.0
        self._lock = threading.Lock()
        self._requests: list[tuple[str, threading.Event]] = []
        self._generation = port.generation

    @property
    def pending_bytes(self) -> int:
        """Bytes in the device's buffer not yet accepted by the port."""
        return len(self._out)

    def begin(self) -> None:
        """Start the script now (when created with ``autostart=False``)."""
        self._go.set()

    def unplug(self, timeout_s: float = 10.0) -> None:
        """Unplug the port from the emulator's own thread (it owns the descriptors)."""
        self._request("unplug", timeout_s)

    def replug(self, timeout_s: float = 10.0) -> None:
        """Plug the port back in (same link), from the emulator's thread."""
        self._request("replug", timeout_s)

    def _request(self, what: str, timeout_s: float) -> None:
        if not self.is_alive():
            getattr(self.port, what)()
            return
        done = threading.Event()
        with self._lock:
            self._requests.append((what, done))
        if not done.wait(timeout_s):
            raise TimeoutError(f"the emulator of {self.port.path} did not {what} in {timeout_s} s")

    def _do_requests(self) -> None:
        with self._lock:
            requests, self._requests = self._requests, []
        for what, done in requests:
            getattr(self.port, what)()
            done.set()

    def stop(self) -> None:
        self._stop_event.set()
        self._go.set()

    def wait_done(self, timeout_s: float = 30.0, settle_s: float = 0.1) -> bool:
        """Wait until the script is written and the host has read it (False on timeout).

        A pty hands bytes to the host's side asynchronously, so "nothing unread" must hold
        for ``settle_s`` after the last write. A host in the same process can be exact
        instead: compare its byte count with :attr:`bytes_written`.
        """
        deadline = time.monotonic() + timeout_s
        if not self.script_done.wait(timeout_s):
            return False
        quiet_since: float | None = None
        while (now := time.monotonic()) < deadline:
            if self._out or self.port.unread_bytes() or now - self._last_write < settle_s:
                quiet_since = None
            elif quiet_since is None:
                quiet_since = now
            elif now - quiet_since >= settle_s:
                return True
            time.sleep(0.01)
        return False

    def _items(self) -> Iterator[tuple[float, bytes | None]]:
        """The script, then (with a model) the stream at the model's rate.

        ``None`` for the line means "nothing to send yet, look again then": the model's
        output is off, and commands are still served meanwhile.
        """
        yield from self.script
        if self.model is None or not self.stream_lines:
            return
        t = self.script[-1][0] if self.script else 0.0
        source = itertools.cycle(self.stream_lines)
        sent = 0
        while self.stream_count is None or sent < self.stream_count:
            rate = self.model.rate_hz
            if rate <= 0.0:
                t = (time.monotonic() - self._t0) * self.speed + 0.01
                yield t, None
                continue
            t += 1.0 / rate
            sent += 1
            yield t, next(source)

    def _wire_baud(self) -> int | None:
        if not self.pacing:
            return None
        return self.model.baud if self.model is not None else self.baud

    def run(self) -> None:
        while not self._go.is_set():  # before the script: answer commands all the same
            self._do_requests()
            self._housekeeping()
            if self.port.plugged:
                self._serve_commands(0.02)
                self._pump()
            else:
                self._go.wait(0.02)
        self._t0 = time.monotonic()
        self._wire_free = self._t0
        items = self._items()
        nxt = self._admit(items)
        while not self._stop_event.is_set():
            self._do_requests()
            self._housekeeping()
            now = time.monotonic()
            wait = max(0.0, min((nxt[0] if nxt else now + 0.05) - now, 0.05))
            if self.port.plugged:
                self._serve_commands(wait)
                self._pump()
            elif self._stop_event.wait(wait):
                break
            if nxt is not None and time.monotonic() >= nxt[0]:
                if nxt[1] is not None:
                    self._emit(nxt[1], nxt[2])
                nxt = self._admit(items)

    def _housekeeping(self) -> None:
        if self.port.generation != self._generation:
            self._generation = self.port.generation
            self._out.clear()  # the unplugged device's buffer is gone with it
            self._framer.reset()

    def _admit(
        self, items: Iterator[tuple[float, bytes | None]]
    ) -> tuple[float, bytes | None, float] | None:
        """The next line, when its last byte is on the wire, and its script offset; drop
        what cannot fit.

        A line due while the wire is still busy waits in the device's output buffer; when
        that buffer would overflow, the line is dropped (``dropped_wire``), as the sensor
        does when asked for more than its baud rate carries.
        """
        for offset_s, payload in items:
            due = self._t0 + offset_s / self.speed
            if payload is None:
                return due, None, offset_s
            data = payload
            baud = self._wire_baud()
            if not baud:
                return due, data, offset_s
            start = max(due, self._wire_free)
            waiting_bytes = (start - due) * baud / BITS_PER_BYTE_8N1
            if waiting_bytes + len(data) > self.buffer_bytes:
                self.dropped += 1
                self.dropped_wire += 1
                continue
            self._wire_free = start + len(data) * BITS_PER_BYTE_8N1 / baud
            return self._wire_free, data, offset_s
        self.script_done.set()
        return None

    def _serve_commands(self, wait_s: float) -> None:
        fd = self.port.master_fd
        try:
            ready, _, _ = select.select([fd], [], [], wait_s)
            data = os.read(fd, 4096) if ready else b""
        except OSError:
            return  # unplugged meanwhile
        if not data or self.model is None:
            return
        if self._baud_mismatch():
            return  # the sensor cannot make sense of bytes at the wrong baud rate
        for framed in self._framer.feed(data):
            for reply in self.model.handle(framed.line):
                self._out += reply  # replies go out between lines, never inside one

    def _baud_mismatch(self) -> bool:
        if self.model is None:
            return False
        host = self.port.host_baud()
        return host is not None and host != self.model.baud

    def _emit(self, data: bytes, offset_s: float) -> None:
        if not self.port.plugged:
            self.dropped += 1
            return
        if len(self._out) + len(data) > self.buffer_bytes:
            self.dropped += 1
            return
        if self._baud_mismatch():
            self.garbled += 1
            data = bytes((b * 7 + 0x80) & 0xFF for b in data)  # what a baud mismatch reads as
        else:
            self.sent.append(data)
            self.sent_offsets_s.append(offset_s)
        self._out += data
        self._pump()

    def _pump(self) -> None:
        if not self._out or not self.port.plugged:
            return
        with contextlib.suppress(BlockingIOError, OSError):
            written = os.write(self.port.master_fd, self._out)
            del self._out[:written]
            self.bytes_written += written
            self._last_write = time.monotonic()
