"""One serial port through pyserial, read as time-stamped lines (the only pyserial user).

:class:`SerialLink` opens the port (8N1, raw, exclusive) and reads whatever has arrived,
stamping it at once; :class:`SerialDevice` adds the framing and per-line stamps of
:mod:`drivers.framing` and :mod:`drivers.timing`. A vanished device (USB unplugged, the
other end of a pseudo-terminal closed) is a :class:`~gnss_ins.errors.DriverError` from
:meth:`SerialDevice.read`, which the recorder answers by retrying.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
from collections.abc import Sequence

import serial

from drivers.framing import LineFramer
from drivers.timing import HostClock, LineStamper, TimedLine
from gnss_ins.errors import DriverError

READ_BYTES = 65536
STANDARD_BAUD_RATES = (1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)
"""The rates a serial GNSS receiver is set to (NMEA 0183 says 4800; the BU-353 uses it)."""

_NOT_A_PORT_HINT = (
    "it is not a serial port (a file or another kind of device): give the device's port, "
    "e.g. /dev/ttyUSB0 (ls /dev/ttyUSB* /dev/ttyACM*)"
)
_OPEN_HINT = (
    "check that the device is plugged in (ls /dev/ttyUSB* /dev/ttyACM*), that no other "
    "program holds it, and that you may use it (on Linux: the dialout group)"
)


def check_baud(option: str, baud: int, rates: Sequence[int], device: str) -> None:
    """Refuse a baud rate ``device`` cannot talk at (``option`` names it in the message).

    Raises:
        DriverError: ``baud`` is not one of ``rates``.
    """
    if baud not in rates:
        raise DriverError(
            f"{option} {baud}: {device} talks at {', '.join(map(str, rates))} baud; choose one "
            "of these"
        )


def check_positive(option: str, value: float, what: str) -> None:
    """Refuse a number that is not finite and > 0 (``option`` and ``what`` name it).

    Raises:
        DriverError: ``value`` is NaN, infinite, zero or negative.
    """
    if not (math.isfinite(value) and value > 0):
        raise DriverError(f"{option} {value:g}: give {what}, a finite number > 0")


class SerialLink:
    """A serial port: open, write, read what has arrived, close."""

    def __init__(self, port: str, baud: int) -> None:
        self.port = port
        self.baud = baud
        self._serial: serial.Serial | None = None

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    def open(self) -> None:
        """Open at :attr:`baud`, 8N1, raw, with exclusive access; drop stale input.

        Raises:
            DriverError: the port cannot be opened or configured.
        """
        self.close()
        try:
            self._serial = serial.Serial(
                port=self.port, baudrate=self.baud, timeout=0, write_timeout=1.0, exclusive=True
            )
        except (serial.SerialException, OSError, ValueError) as err:
            hint = _NOT_A_PORT_HINT if "Inappropriate ioctl" in str(err) else _OPEN_HINT
            raise DriverError(
                f"cannot open {self.port} at {self.baud} baud ({err}); {hint}"
            ) from None

    def _port(self) -> serial.Serial:
        if self._serial is None:
            raise DriverError(f"{self.port} is not open; open it first")
        return self._serial

    def set_baud(self, baud: int) -> None:
        """Change the host side's baud rate (the device must already have switched)."""
        try:
            self._port().baudrate = baud
        except (serial.SerialException, OSError, ValueError) as err:
            raise DriverError(f"cannot set {self.port} to {baud} baud ({err})") from None
        self.baud = baud

    def write(self, data: bytes) -> None:
        """Send ``data`` and wait until it has left."""
        try:
            port = self._port()
            port.write(data)
            port.flush()
        except (serial.SerialException, OSError) as err:
            raise DriverError(f"{self.port}: write failed ({err}); the device is gone") from None

    def read(self, timeout_s: float) -> bytes:
        """Whatever has arrived, waiting up to ``timeout_s`` for the first byte (b"" if none).

        Raises:
            DriverError: the device is gone (readable but no data, or an I/O error).
        """
        fd = self._port().fileno()
        try:
            ready, _, _ = select.select([fd], [], [], timeout_s)
            if not ready:
                return b""
            data = os.read(fd, READ_BYTES)
        except OSError as err:
            raise DriverError(f"{self.port}: read failed ({err}); the device is gone") from None
        if not data:
            raise DriverError(f"{self.port}: the device reports data but gives none; it is gone")
        return data

    def close(self) -> None:
        if self._serial is not None:
            serial_port, self._serial = self._serial, None
            # Closing a vanished device fails; it is closed all the same.
            with contextlib.suppress(serial.SerialException, OSError):
                serial_port.close()


class SerialDevice:
    """A serial device that sends lines: a :class:`SerialLink`, framed and stamped.

    Subclasses (the VN-100) override :meth:`open` to configure the device; the base class
    only listens.
    """

    role = "device"

    def __init__(self, port: str, baud: int, clock: HostClock) -> None:
        self.link = SerialLink(port, baud)
        self.clock = clock
        self.framer = LineFramer()
        self.stamper = LineStamper(clock, baud)
        self.bytes_read = 0
        """Bytes received since the device was made (all openings)."""

    @property
    def port(self) -> str:
        return self.link.port

    def open(self) -> list[TimedLine]:
        """Open the port; returns lines received while opening (none here).

        Raises:
            DriverError: the port cannot be opened.
        """
        self.link.open()
        self.framer.reset()
        self.stamper.baud = self.link.baud
        self.stamper.opened(self.clock.monotonic_ns())
        return []

    def read(self, timeout_s: float) -> list[TimedLine]:
        """The complete lines that arrived, each stamped (see :mod:`drivers.timing`).

        Raises:
            DriverError: the device is gone.
        """
        data = self.link.read(timeout_s)
        if not data:
            return []
        read_ns = self.clock.monotonic_ns()
        self.bytes_read += len(data)
        framed = self.framer.feed(data)
        if not framed:
            return []
        stamps = self.stamper.stamps(read_ns, len(data), [f.end for f in framed])
        return [TimedLine(s, f.line) for s, f in zip(stamps, framed, strict=True)]

    def close(self) -> None:
        """Close the port, counting an unfinished last line as truncated."""
        self.framer.flush()
        self.link.close()
