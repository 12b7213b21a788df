"""VectorNav VN-100: its ``$VNWRG`` configuration exchange, and ``$VNYMR`` lines to samples.

Protocol facts, from the VN-100 User Manual (VectorNav UM001, rev. 1.2.8, firmware v1.1:
section 5.1 "Commands", 5.2.6-5.2.8 "Serial Baud Rate", "Async Data Output Type" and "Async
Data Output Frequency" registers, 5.3 "System Error Codes", 7.2.3 the YMR register); the
output type number of VNYMR, 14, is also VectorNav's own C library's ``VNASYNC_VNYMR``
(``vn100.h``):

* ``$VNWRG,<register>,<value>*CS\\r\\n`` writes a register; the sensor answers with the same
  header, register and value, or with ``$VNERR,<code>*CS``. ``$VNRRG,<register>*CS`` reads
  one. The checksum is the 8-bit XOR of :mod:`gnss_ins.io.lines`; we always send a real
  one (never ``XX``), so a command corrupted on the wire is refused (error 3), not applied.
* Register 5, serial baud rate: one of :data:`BAUD_RATES`. The sensor sends its reply at the
  old rate, then switches.
* Register 6, async data output type: 0 is off, :data:`ADOR_VNYMR` (14) is ``$VNYMR``.
* Register 7, async data output frequency, Hz: one of :data:`OUTPUT_RATES_HZ`.
* Error codes: :data:`VN_ERRORS`. We read the code as hexadecimal (``0C`` is 12); the
  message always shows the code as received.
* Written registers are volatile: a power cycle restores the saved settings. We never send
  ``$VNWNV`` (write settings), so the sensor's saved configuration is never changed.

:class:`Vn100` configures only when asked (a rate or a baud change) and otherwise sends
nothing. :class:`VnymrDecoder` is pure: any line in, samples or a counted reason out.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from drivers.serial_link import SerialDevice
from drivers.timing import BITS_PER_BYTE_8N1, HostClock, TimedLine
from gnss_ins.conventions import GAUSS_TO_TESLA, frd_to_flu
from gnss_ins.errors import DriverError
from gnss_ins.io.lines import LineStatus, parse_vnymr, split_sentence, with_checksum
from gnss_ins.io.writer import QuatXyzw, Vec3, enu_q_flu_from_vn_ypr

REG_BAUD = 5
REG_ADOR = 6
REG_ADOF = 7
ADOR_OFF = 0
ADOR_VNYMR = 14
BAUD_RATES = (9600, 19200, 38400, 57600, 115200, 128000, 230400, 460800, 921600)
OUTPUT_RATES_HZ = (1, 2, 4, 5, 10, 20, 25, 40, 50, 100, 200)
DEFAULT_BAUD = 115200
VNYMR_LINE_BYTES = 122
"""A ``$VNYMR`` line with its fixed-width fields and ``\\r\\n``."""

VN_ERRORS = {
    1: "hard fault",
    2: "serial buffer overflow",
    3: "invalid checksum",
    4: "invalid command",
    5: "not enough parameters",
    6: "too many parameters",
    7: "invalid parameter",
    8: "invalid register",
    9: "unauthorized access",
    10: "watchdog reset",
    11: "output buffer overflow",
    12: "insufficient baud rate",
    255: "error buffer overflow",
}
_ERROR_HINTS = {
    3: "the command was corrupted on the wire: check the cable and the baud rate",
    7: "the value is out of range for this register",
    8: "this firmware has no such register",
    9: "the register is read-only",
    12: "the baud rate is too low for that output rate: raise it with --imu-set-baud or "
    "lower --imu-rate",
}

VN_KINDS = ("bad_checksum", "no_checksum", "malformed", "other_type", "not_vn")
"""Why a line from the IMU port gave no sample: checksum wrong or absent, fields unusable,
another VN message (a command reply, or another output type), or not VN-100 output at all."""


def min_baud_for(rate_hz: int) -> int:
    """Bits per second that ``$VNYMR`` at ``rate_hz`` needs (8N1)."""
    return rate_hz * VNYMR_LINE_BYTES * BITS_PER_BYTE_8N1


@dataclass(frozen=True)
class Vn100Config:
    """What to set on the sensor when the port opens; all None: send nothing, only listen.

    Attributes:
        rate_hz: set the output type to ``$VNYMR`` (register 6) and its rate (register 7).
        set_baud: switch the sensor, then the port, to this baud rate (register 5).
    """

    rate_hz: int | None = None
    set_baud: int | None = None

    @property
    def asks(self) -> bool:
        return self.rate_hz is not None or self.set_baud is not None

    def check(self, port_baud: int) -> None:
        """Refuse values the sensor would refuse, before anything is sent.

        Raises:
            DriverError: a rate or baud rate the VN-100 does not offer, or a rate the link
                cannot carry at its baud rate.
        """
        if self.rate_hz is not None and self.rate_hz not in OUTPUT_RATES_HZ:
            raise DriverError(
                f"--imu-rate {self.rate_hz}: the VN-100 outputs at "
                f"{', '.join(map(str, OUTPUT_RATES_HZ))} Hz; choose one of these"
            )
        if self.set_baud is not None and self.set_baud not in BAUD_RATES:
            raise DriverError(
                f"--imu-set-baud {self.set_baud}: the VN-100 talks at "
                f"{', '.join(map(str, BAUD_RATES))} baud; choose one of these"
            )
        baud = self.set_baud or port_baud
        if self.rate_hz is not None and min_baud_for(self.rate_hz) > baud:
            fast = next(b for b in BAUD_RATES if b >= min_baud_for(self.rate_hz))
            raise DriverError(
                f"--imu-rate {self.rate_hz} needs at least {min_baud_for(self.rate_hz)} baud "
                f"for $VNYMR ({VNYMR_LINE_BYTES} bytes a line) but the link runs at {baud}; "
                f"add --imu-set-baud {fast}"
            )


# ---------------------------------------------------------------------------------------
# The command exchange (pure parts).


def register_command(command: str, register: int, values: tuple[str, ...] = ()) -> bytes:
    """``$VNWRG,07,40*CS\\r\\n`` (or ``VNRRG``), with its checksum."""
    body = ",".join([command, f"{register:02d}", *values])
    return (with_checksum(body) + "\r\n").encode("ascii")


def error_text(code_field: str) -> str:
    """``"12 (insufficient baud rate)"`` from the code field of ``$VNERR``."""
    try:
        code = int(code_field, 16)
    except ValueError:
        return f"{code_field!r} (not a number)"
    name = VN_ERRORS.get(code)
    return f"{code} ({name})" if name else f"{code_field!r} (unknown code; see the VN-100 manual)"


@dataclass(frozen=True)
class Reply:
    """What the sensor answered to a register command.

    kind: "ok" (same header, register and values), "error" (``$VNERR``), "mismatch" (the
    register with other values: not taken as asked), "garbled" (a reply that fails its
    checksum or cannot be read).
    """

    kind: Literal["ok", "error", "mismatch", "garbled"]
    text: str
    error_code: int | None = None
    code_field: str = ""  # the code as received, for messages


def _same_value(got: str, want: str) -> bool:
    try:
        return float(got) == float(want)
    except ValueError:
        return got.strip() == want.strip()


def classify_reply(
    line: bytes, command: str, register: int, values: tuple[str, ...] | None
) -> Reply | None:
    """Whether ``line`` answers a pending ``command`` on ``register``; None when it does not.

    Args:
        line: one received sentence.
        command: "VNWRG" or "VNRRG".
        register: the register commanded.
        values: the values written (checked against the echo), or None for a read.
    """
    fields, status = split_sentence(line)
    if status in (LineStatus.EMPTY, LineStatus.MALFORMED) or not fields:
        return None
    text = line.decode("ascii", errors="replace")
    if fields[0] == "VNERR":
        if status is LineStatus.BAD_CHECKSUM or len(fields) < 2:
            return Reply("garbled", text)
        try:
            code = int(fields[1], 16)
        except ValueError:
            return Reply("garbled", text)
        return Reply("error", text, code, fields[1])
    if fields[0] != command:
        return None
    try:
        got_register = int(fields[1]) if len(fields) > 1 else -1
    except ValueError:
        return Reply("garbled", text)
    if got_register != register:
        return None  # the answer to something else
    if status is LineStatus.BAD_CHECKSUM:
        return Reply("garbled", text)
    if values is not None and (
        len(fields) - 2 != len(values)
        or not all(_same_value(g, w) for g, w in zip(fields[2:], values, strict=False))
    ):
        return Reply("mismatch", text)
    return Reply("ok", text)


class NoReplyError(DriverError):
    """No usable answer within the timeout (the sensor may talk at another baud rate)."""


# ---------------------------------------------------------------------------------------
# Samples.


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One ``$VNYMR`` line as an IMU sample, body FLU (see :mod:`gnss_ins.conventions`).

    Attributes:
        stamp_ns: host stamp at receipt, ns since the epoch.
        accel_mps2: specific force, m/s² (at rest z ≈ +9.8).
        gyro_radps: angular rate, rad/s.
        ypr_deg: the sensor's yaw, pitch, roll as it states them (FRD relative to NED, yaw
            from magnetic north).
        enu_q_flu: the same attitude as the quaternion (x, y, z, w) of ``enu_R_flu``.
        raw: the line as received.
    """

    stamp_ns: int
    accel_mps2: Vec3
    gyro_radps: Vec3
    ypr_deg: Vec3
    enu_q_flu: QuatXyzw
    raw: str


@dataclass(frozen=True, slots=True)
class MagSample:
    """The magnetometer of the same line: body FLU, tesla (uncalibrated)."""

    stamp_ns: int
    field_t: Vec3
    raw: str


def _vec(row: NDArray[np.float64]) -> Vec3:
    return float(row[0]), float(row[1]), float(row[2])


class VnymrDecoder:
    """Lines from the IMU port -> (IMU, magnetometer) samples; every other line counted.

    Strict: a line without a checksum is not trusted (a cut line can look complete), so it
    is counted as ``no_checksum`` and skipped like a bad one.
    """

    def __init__(self) -> None:
        self.counts: dict[str, int] = dict.fromkeys(VN_KINDS, 0)
        self.other_types: Counter[str] = Counter()
        """Headers of well-formed VN lines that are not ``VNYMR`` (``VNERR``, ``VNQMR``...)."""
        self.samples = 0

    def decode(self, stamp_ns: int, line: bytes) -> tuple[ImuSample, MagSample] | None:
        """The samples of one line, or None (the reason is counted in :attr:`counts`)."""
        parsed, status = parse_vnymr(line)
        if parsed is not None and status is LineStatus.OK:
            frd = np.array([parsed.accel_mps2, parsed.gyro_radps, parsed.mag_gauss])
            flu = frd_to_flu(frd)
            raw = line.decode("ascii")
            ypr = (parsed.yaw_deg, parsed.pitch_deg, parsed.roll_deg)
            self.samples += 1
            return (
                ImuSample(
                    stamp_ns,
                    _vec(flu[0]),
                    _vec(flu[1]),
                    ypr,
                    enu_q_flu_from_vn_ypr(*ypr),
                    raw,
                ),
                MagSample(stamp_ns, _vec(flu[2] * GAUSS_TO_TESLA), raw),
            )
        if status is LineStatus.WRONG_TYPE:
            fields, status = split_sentence(line)
            if status is LineStatus.BAD_CHECKSUM:
                self.counts["bad_checksum"] += 1
            elif fields[0].startswith("VN"):
                self.counts["other_type"] += 1
                self.other_types[fields[0]] += 1
            else:
                self.counts["not_vn"] += 1
        elif status is LineStatus.BAD_CHECKSUM:
            self.counts["bad_checksum"] += 1
        elif status is LineStatus.NO_CHECKSUM:
            self.counts["no_checksum"] += 1
        else:
            self.counts["malformed"] += 1
        return None


# ---------------------------------------------------------------------------------------
# The device.


class Vn100(SerialDevice):
    """A VN-100 on a serial port: listens, and configures on every open when asked to.

    When the port reopens after a loss, the configuration is sent again (a power cycle
    restores the sensor's saved settings). With ``set_baud``, a sensor that does not answer
    at the port's baud rate is looked for at ``set_baud`` (it keeps a baud rate set earlier
    until it loses power).
    """

    role = "imu"

    def __init__(
        self,
        port: str,
        clock: HostClock,
        baud: int = DEFAULT_BAUD,
        config: Vn100Config | None = None,
        reply_timeout_s: float = 1.0,
        attempts: int = 2,
    ) -> None:
        self.config = config or Vn100Config()
        self.config.check(baud)
        super().__init__(port, baud, clock)
        self.initial_baud = baud
        self.reply_timeout_s = reply_timeout_s
        self.attempts = attempts
        self.replies: list[str] = []
        """Every reply the sensor gave to our commands, in order (for the report)."""

    def open(self) -> list[TimedLine]:
        """Open the port and apply :attr:`config`; returns the lines received meanwhile.

        Raises:
            DriverError: the port cannot be opened, or the sensor refused or did not answer
                a command (the message names the command, the answer and the fix).
        """
        self.link.baud = self.initial_baud
        super().open()
        pending: list[TimedLine] = []
        if not self.config.asks:
            return pending
        try:
            self._configure(pending)
        except DriverError:
            self.link.close()
            raise
        return pending

    def _configure(self, pending: list[TimedLine]) -> None:
        new_baud = self.config.set_baud
        if new_baud is not None and new_baud != self.link.baud:
            try:
                self.write_register(REG_BAUD, (str(new_baud),), pending)
            except NoReplyError:
                self._switch_host_baud(new_baud)
                self.read_register(REG_BAUD, (str(new_baud),), pending)
            else:
                self._switch_host_baud(new_baud)
        if self.config.rate_hz is not None:
            self.write_register(REG_ADOR, (str(ADOR_VNYMR),), pending)
            self.write_register(REG_ADOF, (str(self.config.rate_hz),), pending)

    def _switch_host_baud(self, baud: int) -> None:
        self.link.set_baud(baud)
        self.framer.flush()  # bytes of a line cut by the switch are counted, not parsed
        self.stamper.baud = baud

    def write_register(
        self, register: int, values: tuple[str, ...], pending: list[TimedLine]
    ) -> None:
        """``$VNWRG`` and check the echo (async lines meanwhile go to ``pending``).

        Raises:
            DriverError: ``$VNERR`` (named), an echo with other values, or no valid reply
                after :attr:`attempts` tries (an invalid-checksum error is retried too).
        """
        self._exchange("VNWRG", register, values, values, pending)

    def read_register(
        self, register: int, expect: tuple[str, ...] | None, pending: list[TimedLine]
    ) -> None:
        """``$VNRRG`` and, when ``expect`` is given, check the value read."""
        self._exchange("VNRRG", register, (), expect, pending)

    def _exchange(
        self,
        command: str,
        register: int,
        values: tuple[str, ...],
        expect: tuple[str, ...] | None,
        pending: list[TimedLine],
    ) -> None:
        cmd = register_command(command, register, values)
        shown = cmd.decode("ascii").strip()
        problem = "nothing"
        for attempt in range(1, self.attempts + 1):
            self.link.write(cmd)
            reply = self._await_reply(command, register, expect, pending)
            if reply is not None:
                self.replies.append(reply.text)
            if reply is None:
                problem = "no answer"
                continue
            if reply.kind == "ok":
                return
            if reply.kind == "garbled":
                problem = f"a garbled answer {reply.text!r}"
                continue
            if reply.kind == "error":
                code = reply.error_code
                if code == 3 and attempt < self.attempts:
                    problem = f"{reply.text} (invalid checksum)"
                    continue
                hint = _ERROR_HINTS.get(code if code is not None else -1, "")
                raise DriverError(
                    f"the VN-100 on {self.port} refused {shown} with error "
                    f"{error_text(reply.code_field)}" + (f": {hint}" if hint else "")
                )
            raise DriverError(
                f"the VN-100 on {self.port} answered {reply.text!r} to {shown}: it did not "
                "take the value; check the firmware's register layout (VN-100 manual)"
            )
        raise NoReplyError(
            f"no valid reply to {shown} from {self.port} at {self.link.baud} baud within "
            f"{self.reply_timeout_s:g} s ({self.attempts} tries; last: {problem}); check that "
            "the device is a VN-100 and its baud rate (--imu-baud); without --imu-rate and "
            "--imu-set-baud the driver sends nothing and only listens"
        )

    def _await_reply(
        self,
        command: str,
        register: int,
        expect: tuple[str, ...] | None,
        pending: list[TimedLine],
    ) -> Reply | None:
        deadline = self.clock.monotonic_ns() + round(self.reply_timeout_s * 1e9)
        while (left_ns := deadline - self.clock.monotonic_ns()) > 0:
            lines = self.read(left_ns / 1e9)
            for k, timed in enumerate(lines):
                reply = classify_reply(timed.line, command, register, expect)
                if reply is not None:
                    pending.extend(lines[k + 1 :])
                    return reply
                pending.append(timed)
        return None
