"""The recorder: a VN-100 and a GNSS puck into one bag, losing nothing.

:func:`record` is the library function behind ``gnss-ins record``. It

1. checks the output (a new bag, never an existing one) and opens it in its staging folder;
2. opens each device (configuring the VN-100 when asked); a failure here is an error and
   leaves nothing behind;
3. reads each device in its own thread: bytes are stamped at receipt (:mod:`drivers.timing`)
   and framed into lines (:mod:`drivers.framing`) there, so a busy writer never delays a
   stamp;
4. in the calling thread, decodes each line (:mod:`drivers.vn100`, :mod:`drivers.nmea_gps`)
   and writes the samples and raw lines (:class:`~gnss_ins.io.writer.BagStreamWriter`);
   every line is also appended to a plain-text journal in the staging folder (see
   :func:`recover`), flushed a few times a second;
5. when a device disappears, keeps recording the other, retries the lost one every
   ``retry_period_s`` (re-sending its configuration), and reports the outage;
6. stops when ``stop`` is set (the CLI sets it on Ctrl-C and SIGTERM) or after
   ``duration_s``; then stops the readers, writes every line they had read, and closes the
   bag: it holds every sample that was parsed.

Nothing is printed: progress goes to ``on_status`` (a few times a second) and ``on_event``
(device lost, back, warnings); the result is a :class:`RecordSummary`, which
:func:`format_summary` and :func:`format_status` turn into text for the CLI.

Gaps: a step between consecutive samples of a stream longer than ``gap_factor`` (the
reader's, :mod:`gnss_ins.io.assemble`) times the mean of the last 64 steps is a gap (the
mean, unlike the median, is not fooled by lines that arrive in bursts); the time a device
was away is an outage, reported apart.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import queue
import threading
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Literal, Protocol

from drivers import nmea_gps, vn100
from drivers.framing import is_printable
from drivers.nmea_gps import NmeaDecoder, NmeaGps
from drivers.serial_link import STANDARD_BAUD_RATES, SerialDevice, check_baud, check_positive
from drivers.timing import HostClock, TimedLine
from drivers.vn100 import Vn100, Vn100Config, VnymrDecoder
from gnss_ins.config.common import ReadConfig
from gnss_ins.conventions import NS_PER_S
from gnss_ins.errors import DriverError, InputError, OutputError, OutputWriteError
from gnss_ins.io.writer import BagStreamWriter

JOURNAL_NAME = "lines.journal"
"""The journal in the staging folder: ``<stamp_ns> <imu|gps> <line>`` per received line."""
JOURNAL_SYNC_S = 1.0
"""How often the journal is written through to the disk (fsync)."""
RATE_WINDOW_S = 2.0
_RECENT_STEPS = 64
_MIN_STEPS_FOR_GAPS = 8
_LARGEST_GAPS_KEPT = 5
_WARN_AFTER_LINES = 3


@dataclass(frozen=True)
class RecordOptions:
    """What to record, from where, and how (the ``gnss-ins record`` options).

    Attributes:
        output: the bag to create (see :class:`~gnss_ins.io.writer.BagStreamWriter`).
        fmt: "ros1", "mcap" or "sqlite3".
        imu_port, gps_port: serial ports; at least one.
        imu_baud, gps_baud: the ports' baud rates (the devices' defaults: 115200, 4800).
        imu_config: what to set on the VN-100 at each open (nothing by default).
        duration_s: stop after this long (None: until ``stop`` is set).
        retry_period_s: how often to try reopening a lost device.
        read_timeout_s: longest wait of a reader for data (bounds the stop latency).
        gap_factor: a step longer than this many median steps is a gap.
        overwrite: replace an existing ``output`` once the new bag is complete.
    """

    output: Path
    fmt: str = "ros1"
    imu_port: str | None = None
    gps_port: str | None = None
    imu_baud: int = vn100.DEFAULT_BAUD
    gps_baud: int = nmea_gps.DEFAULT_BAUD
    imu_config: Vn100Config = field(default_factory=Vn100Config)
    duration_s: float | None = None
    retry_period_s: float = 1.0
    read_timeout_s: float = 0.1
    gap_factor: float = ReadConfig().gap_factor
    overwrite: bool = False

    def __post_init__(self) -> None:
        """Refuse numbers no device or recording can have (before anything is opened).

        Raises:
            DriverError: a baud rate the device does not talk at, a VN-100 setting it
                does not offer (:meth:`Vn100Config.check`), or a duration, retry
                period, read timeout or gap factor that is not a finite number > 0.
        """
        check_baud("--imu-baud", self.imu_baud, vn100.BAUD_RATES, "the VN-100")
        check_baud("--gps-baud", self.gps_baud, STANDARD_BAUD_RATES, "a serial GNSS receiver")
        self.imu_config.check(self.imu_baud)
        if self.duration_s is not None:
            check_positive("--duration", self.duration_s, "the seconds to record")
        check_positive("retry_period_s", self.retry_period_s, "seconds between reopenings")
        check_positive("read_timeout_s", self.read_timeout_s, "the seconds a read may wait")
        check_positive("gap_factor", self.gap_factor, "how many mean steps make a gap")


@dataclass(frozen=True)
class Gap:
    """A step between two samples: when (s since the start) and how long (s)."""

    start_s: float
    length_s: float


@dataclass(frozen=True)
class Outage:
    """A device away: from ``start_s`` (s since the start) for ``length_s`` (None: to the end)."""

    start_s: float
    length_s: float | None
    reason: str


@dataclass
class StreamSummary:
    """What one device gave (``role`` "imu" or "gps")."""

    role: str
    port: str
    samples: int  # IMU samples, or GNSS fixes
    raw_lines: int  # lines kept in the raw topic
    dropped: dict[str, int]  # lines or pieces dropped, by kind
    stamps_repaired: int  # stamps set 1 ns after the previous one (see drivers.timing)
    gap_count: int
    largest_gaps: list[Gap]
    outages: list[Outage]
    first_stamp_ns: int | None
    last_stamp_ns: int | None
    sentences: dict[str, int] = field(default_factory=dict)  # GNSS: valid sentences by type
    fix_quality: dict[int, int] = field(default_factory=dict)  # GNSS: fixes by GGA quality
    other_vn_types: dict[str, int] = field(default_factory=dict)  # IMU: non-VNYMR VN lines
    vn100_replies: list[str] = field(default_factory=list)  # IMU: answers to our commands
    last_error: str = ""  # why the last reopening failed, when the device is still away
    device_dropped: int = 0  # lines the device itself dropped (known for a replay only)


@dataclass(frozen=True)
class RecordSummary:
    """The result of :func:`record`: the bag (None when nothing arrived) and every count."""

    path: Path | None
    fmt: str
    duration_s: float
    stop_reason: str
    streams: tuple[StreamSummary, ...]
    messages: dict[str, int]  # per topic, as written
    journal: JournalCounts | None = None  # what a recovery read back from the journal

    def stream(self, role: str) -> StreamSummary | None:
        return next((s for s in self.streams if s.role == role), None)


@dataclass(frozen=True)
class StreamStatus:
    """One device right now, for the live status line."""

    role: str
    connected: bool
    samples: int
    rate_hz: float
    dropped: int
    gaps: int
    away_s: float | None  # seconds since the device was lost, None when connected
    bytes_read: int = 0  # received from the device so far (lets a test wait for a drain)
    fix_quality: int | None = None
    num_sats: int | None = None
    hdop: float | None = None


@dataclass(frozen=True)
class RecorderStatus:
    elapsed_s: float
    streams: tuple[StreamStatus, ...]


EventKind = Literal["recording", "lost", "back", "warning"]


@dataclass(frozen=True)
class RecorderEvent:
    """Worth a line of its own: "recording" (all devices open), "lost", "back", "warning"."""

    elapsed_s: float
    role: str
    kind: EventKind
    message: str


StatusCallback = Callable[[RecorderStatus], None]
EventCallback = Callable[[RecorderEvent], None]


class ReplayedDevice(Protocol):
    """A device that replays a recording (:class:`drivers.replay.OriginalStamps`).

    A replay may run faster or slower than the recording did; the recorder then writes the
    recording's own stamps, so that the copy keeps its rates and durations.
    """

    @property
    def dropped(self) -> int:
        """Lines of the recording the device did not send (its output buffer overflowed)."""
        ...

    def original(self, lines: list[TimedLine]) -> list[TimedLine]:
        """The lines with the stamps they have in the recording, strictly increasing."""
        ...

    def stamp_at(self, host_ns: int) -> int:
        """The recording's time (epoch ns) at the host stamp ``host_ns``."""
        ...


# ---------------------------------------------------------------------------------------
# Reader threads.


@dataclass(frozen=True, slots=True)
class _Lines:
    role: str
    lines: list[TimedLine]


@dataclass(frozen=True, slots=True)
class _Lost:
    role: str
    mono_ns: int
    reason: str


@dataclass(frozen=True, slots=True)
class _Back:
    role: str
    mono_ns: int


@dataclass(frozen=True, slots=True)
class _Crashed:
    role: str
    error: BaseException


_Item = _Lines | _Lost | _Back | _Crashed


class _OutputFaultError(Exception):
    """Writing the bag or the journal failed (a full disk): the recording cannot go on."""

    def __init__(self, error: OSError | OutputWriteError) -> None:
        super().__init__(str(error))
        self.error = error


def _reason(error: BaseException) -> str:
    """Why a write failed, in words: the OS's text without ``[Errno 28]``."""
    while isinstance(error, OutputError) and error.__cause__ is not None:
        error = error.__cause__
    if isinstance(error, OSError) and error.strerror:
        return error.strerror[0].lower() + error.strerror[1:]
    return str(error)


class _Reader(threading.Thread):
    """Reads one opened device into the queue; on loss, reopens it every retry period."""

    def __init__(
        self, device: SerialDevice, out: queue.Queue[_Item], options: RecordOptions
    ) -> None:
        super().__init__(daemon=True, name=f"reader {device.role} {device.port}")
        self.device = device
        self.out = out
        self.retry_period_s = options.retry_period_s
        self.read_timeout_s = options.read_timeout_s
        self.stop_event = threading.Event()
        self.connected = True
        self.last_error = ""

    def run(self) -> None:
        dev = self.device
        try:
            while not self.stop_event.is_set():
                if not self.connected:
                    self._reconnect()
                    continue
                try:
                    lines = dev.read(self.read_timeout_s)
                except DriverError as err:
                    dev.close()
                    self.connected = False
                    self.last_error = str(err)
                    self.out.put(_Lost(dev.role, dev.clock.monotonic_ns(), str(err)))
                    continue
                if lines:
                    self.out.put(_Lines(dev.role, lines))
        except BaseException as err:  # a bug: hand it to the recorder, which keeps the bag
            self.out.put(_Crashed(dev.role, err))
        finally:
            if self.connected:
                dev.close()

    def _reconnect(self) -> None:
        dev = self.device
        try:
            pending = dev.open()
        except DriverError as err:
            self.last_error = str(err)
            self.stop_event.wait(self.retry_period_s)
            return
        self.connected = True
        self.out.put(_Back(dev.role, dev.clock.monotonic_ns()))
        if pending:
            self.out.put(_Lines(dev.role, pending))


# ---------------------------------------------------------------------------------------
# Per-stream bookkeeping (recorder thread only).


class _Stream:
    def __init__(self, role: str, device: SerialDevice, gap_factor: float) -> None:
        self.role = role
        self.device = device
        self.gap_factor = gap_factor
        self.samples = 0
        self.raw_lines = 0
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self.steps_ns: deque[int] = deque(maxlen=_RECENT_STEPS)
        self.steps_sum_ns = 0
        self.recent_ns: deque[int] = deque()
        self.gap_count = 0
        self.gaps: list[Gap] = []
        self.outages: list[Outage] = []
        self.lost_mono_ns: int | None = None
        self.lost_reason = ""
        self.after_outage = False
        self.warned: set[str] = set()

    def sample(self, stamp_ns: int, t0_ns: int) -> None:
        self.samples += 1
        if self.first_ns is None:
            self.first_ns = stamp_ns
        last, self.last_ns = self.last_ns, stamp_ns
        self.recent_ns.append(stamp_ns)
        while self.recent_ns and self.recent_ns[0] < stamp_ns - RATE_WINDOW_S * NS_PER_S:
            self.recent_ns.popleft()
        if last is None:
            return
        step = stamp_ns - last
        if self.after_outage:  # the step across an outage is the outage, not a gap
            self.after_outage = False
            return
        steps = self.steps_ns
        if len(steps) >= _MIN_STEPS_FOR_GAPS and step > self.gap_factor * (
            self.steps_sum_ns / len(steps)
        ):
            self.gap_count += 1
            self.gaps.append(Gap((last - t0_ns) / NS_PER_S, step / NS_PER_S))
            self.gaps.sort(key=lambda g: -g.length_s)
            del self.gaps[_LARGEST_GAPS_KEPT:]
        if len(steps) == steps.maxlen:
            self.steps_sum_ns -= steps[0]
        steps.append(step)
        self.steps_sum_ns += step

    def rate_hz(self, now_ns: int) -> float:
        recent = [t for t in self.recent_ns if t >= now_ns - RATE_WINDOW_S * NS_PER_S]
        if len(recent) < 2:
            return 0.0
        return (len(recent) - 1) / max((recent[-1] - recent[0]) / NS_PER_S, 1e-9)


# ---------------------------------------------------------------------------------------
# The recorder.


class _Recorder:
    def __init__(
        self,
        options: RecordOptions,
        writer: BagStreamWriter,
        clock: HostClock,
        on_event: EventCallback | None,
        replayed: Mapping[str, ReplayedDevice] | None = None,
    ) -> None:
        self.options = options
        self.writer = writer
        self.clock = clock
        self.on_event = on_event
        self.replayed = dict(replayed or {})
        self.streams: dict[str, _Stream] = {}
        self.vn = VnymrDecoder()
        self.nmea = NmeaDecoder()
        self.journal: IO[str] | None = None
        self.journal_lines = 0
        self._journal_synced_ns = clock.monotonic_ns()
        self.t0_ns: int | None = None  # the first stamp: gaps are reported in seconds since it

    def open_journal(self) -> None:
        """Start the journal in the writer's staging folder (see :func:`recover`).

        Raises:
            OutputError: the journal cannot be created.
        """
        path = self.writer.staging_dir / JOURNAL_NAME
        try:
            self.journal = path.open("w", encoding="ascii")
        except OSError as err:
            raise OutputError(f"cannot start the journal {path} ({err.strerror})") from err

    def flush_journal(self) -> None:
        """Hand the journal to the OS; once a second, to the disk too (a power loss then
        costs a second of lines, not the OS's write-back delay of up to 30 s)."""
        if self.journal is not None:
            try:
                self.journal.flush()
                now = self.clock.monotonic_ns()
                if now - self._journal_synced_ns >= JOURNAL_SYNC_S * NS_PER_S:
                    os.fsync(self.journal.fileno())
                    self._journal_synced_ns = now
            except OSError as err:
                raise _OutputFaultError(err) from err

    def close_journal(self) -> None:
        journal, self.journal = self.journal, None
        if journal is not None:
            try:
                journal.flush()
                os.fsync(journal.fileno())
                journal.close()
            except OSError as err:
                self.journal = journal  # still to be saved by give_up
                raise _OutputFaultError(err) from err

    def give_up(
        self, error: BaseException, lost: int, *, finishing: bool = False
    ) -> OutputWriteError:
        """After a write failure (while recording, or ``finishing`` the bag): remove the
        unfinished bag, save the journal, and say how to get the bag back (the error to
        raise)."""
        writer, journal, self.journal = self.writer, self.journal, None
        writer.abandon()  # unfinished, no index: its room is worth more to the journal
        saved = journal is None
        if journal is not None:
            try:
                journal.close()  # flushes what is buffered
                saved = True
            except OSError:
                with contextlib.suppress(OSError):
                    journal.close()
        why = _reason(error)
        elapsed_s = self.clock.elapsed_s()
        failure = (
            f"recorded {elapsed_s:.1f} s but cannot finish {writer.path} ({why})"
            if finishing
            else f"recording stopped after {elapsed_s:.1f} s: cannot write {writer.path} ({why})"
        )
        lost_text = f"; {lost} lines read after it were lost" if lost else ""
        if self.journal_lines == 0:
            writer.abort()
            return OutputWriteError(
                f"{failure}; nothing was recorded{lost_text}: free some room, or record to "
                "another folder"
            )
        held = (
            f"the {self.journal_lines} lines received until then are"
            if saved
            else "the lines received until shortly before are"
        )
        return OutputWriteError(
            f"{failure}{lost_text}; {held} in "
            f"{writer.staging_dir / JOURNAL_NAME}: free some room, then rebuild the bag with "
            f"gnss-ins record --recover {writer.staging_dir} -o {writer.path}"
        )

    def event(self, role: str, kind: EventKind, msg: str) -> None:
        if self.on_event is not None:
            self.on_event(RecorderEvent(self.clock.elapsed_s(), role, kind, msg))

    def handle(self, item: _Item) -> None:
        """Decode and write one reader item.

        Raises:
            _OutputFaultError: writing the bag or the journal failed.
            DriverError: a reader crashed.
        """
        if isinstance(item, _Lines):
            try:
                self._lines(item)
            except (OSError, OutputWriteError) as err:
                raise _OutputFaultError(err) from err
        elif isinstance(item, _Lost):
            st = self.streams[item.role]
            st.lost_mono_ns, st.lost_reason = item.mono_ns, item.reason
            self.event(item.role, "lost", f"{st.device.port} lost ({item.reason}); retrying")
        elif isinstance(item, _Back):
            st = self.streams[item.role]
            if st.lost_mono_ns is not None:
                start = self.clock.elapsed_s(st.lost_mono_ns)
                length = (item.mono_ns - st.lost_mono_ns) / NS_PER_S
                st.outages.append(Outage(start, length, st.lost_reason))
                st.lost_mono_ns = None
                st.after_outage = True
                self.event(item.role, "back", f"{st.device.port} back after {length:.1f} s")
        else:
            raise DriverError(
                f"the {item.role} reader failed unexpectedly ({item.error!r}); the bag was "
                "closed with everything read so far"
            ) from item.error

    def _lines(self, item: _Lines) -> None:
        lines = item.lines
        if (replayed := self.replayed.get(item.role)) is not None:
            lines = replayed.original(lines)
        if lines and self.t0_ns is None:
            self.t0_ns = lines[0].stamp_ns
        if item.role == "imu":
            self._imu_lines(lines)
        else:
            self._gps_lines(lines)

    def _journal(self, role: str, lines: list[TimedLine]) -> None:
        if self.journal is not None:
            self.journal.writelines(
                f"{t.stamp_ns} {role} {t.line.decode('ascii')}\n" for t in lines
            )
            self.journal_lines += len(lines)

    def _imu_lines(self, lines: list[TimedLine]) -> None:
        self._journal("imu", lines)
        st, w, t0 = self.streams["imu"], self.writer, self.t0_ns or 0
        for timed in lines:
            out = self.vn.decode(timed.stamp_ns, timed.line)
            if out is None:
                continue
            imu, mag = out
            w.write_imu(imu.stamp_ns, imu.accel_mps2, imu.gyro_radps, imu.enu_q_flu)
            w.write_mag(mag.stamp_ns, mag.field_t)
            w.write_raw("imu", imu.stamp_ns, imu.raw)
            st.raw_lines += 1
            st.sample(imu.stamp_ns, t0)
        if self.vn.counts["not_vn"] >= _WARN_AFTER_LINES and "swap" not in st.warned:
            st.warned.add("swap")
            self.event(
                "imu",
                "warning",
                f"{st.device.port} sends lines that are not VN-100 output: is it the GNSS "
                "receiver (are --imu and --gps swapped)?",
            )
        if self.vn.counts["other_type"] >= _WARN_AFTER_LINES and "type" not in st.warned:
            st.warned.add("type")
            types = ", ".join(f"${h}" for h, _ in self.vn.other_types.most_common(3))
            self.event(
                "imu",
                "warning",
                f"{st.device.port} sends {types} rather than $VNYMR; pass --imu-rate HZ to "
                "set the output type",
            )

    def _gps_lines(self, lines: list[TimedLine]) -> None:
        self._journal("gps", lines)
        st, w, t0 = self.streams["gps"], self.writer, self.t0_ns or 0
        for timed in lines:
            r = self.nmea.decode(timed.stamp_ns, timed.line)
            if r.raw is not None:
                w.write_raw("gps", timed.stamp_ns, r.raw)
                st.raw_lines += 1
            if (fix := r.fix) is not None:
                w.write_fix(
                    fix.stamp_ns,
                    fix.lat_deg,
                    fix.lon_deg,
                    fix.alt_m,
                    fix.fix_quality,
                    fix.hdop,
                    fix.vdop,
                )
                st.sample(fix.stamp_ns, t0)
            if (vel := r.velocity) is not None:
                w.write_velocity(vel.stamp_ns, vel.east_mps, vel.north_mps)
            if r.utc_ns is not None:
                w.write_time_reference(timed.stamp_ns, r.utc_ns)
        if self.nmea.counts["vn100_line"] >= _WARN_AFTER_LINES and "swap" not in st.warned:
            st.warned.add("swap")
            self.event(
                "gps",
                "warning",
                f"{st.device.port} sends VN-100 lines: are --imu and --gps swapped?",
            )

    def dropped(self, role: str) -> dict[str, int]:
        dev = self.streams[role].device
        decoder_counts = self.vn.counts if role == "imu" else self.nmea.counts
        out = {k: v for k, v in dev.framer.counts.items() if v}
        out.update({k: v for k, v in decoder_counts.items() if v})
        return out

    def status(self) -> RecorderStatus:
        host_now_ns = self.clock.epoch_ns(self.clock.monotonic_ns())
        out = []
        for role, st in self.streams.items():
            replayed = self.replayed.get(role)
            now_ns = replayed.stamp_at(host_now_ns) if replayed is not None else host_now_ns
            away = (
                (self.clock.monotonic_ns() - st.lost_mono_ns) / NS_PER_S
                if st.lost_mono_ns is not None
                else None
            )
            gga = self.nmea.last_gga if role == "gps" else None
            out.append(
                StreamStatus(
                    role=role,
                    connected=st.lost_mono_ns is None,
                    samples=st.samples,
                    rate_hz=st.rate_hz(now_ns),
                    dropped=sum(self.dropped(role).values()),
                    gaps=st.gap_count,
                    away_s=away,
                    bytes_read=st.device.bytes_read,
                    fix_quality=gga.fix_quality if gga else None,
                    num_sats=gga.num_sats if gga else None,
                    hdop=gga.hdop if gga else None,
                )
            )
        return RecorderStatus(self.clock.elapsed_s(), tuple(out))

    def summary(
        self,
        path: Path | None,
        stop_reason: str,
        readers: list[_Reader],
        *,
        duration_from_stamps: bool = False,
    ) -> RecordSummary:
        """The summary; its duration is the host's time since the start, or the time the
        stamps span (a replay at another speed, a recovery) when ``duration_from_stamps``."""
        end_mono = self.clock.monotonic_ns()
        duration_s = (end_mono - self.clock.mono0_ns) / NS_PER_S
        if duration_from_stamps:
            firsts = [st.first_ns for st in self.streams.values() if st.first_ns is not None]
            lasts = [st.last_ns for st in self.streams.values() if st.last_ns is not None]
            duration_s = (max(lasts) - min(firsts)) / NS_PER_S if firsts else 0.0
        streams = []
        for role, st in self.streams.items():
            outages = list(st.outages)
            if st.lost_mono_ns is not None:
                outages.append(Outage(self.clock.elapsed_s(st.lost_mono_ns), None, st.lost_reason))
            reader = next((r for r in readers if r.device is st.device), None)
            still_away = reader is not None and not reader.connected
            imu = role == "imu"
            streams.append(
                StreamSummary(
                    role=role,
                    port=st.device.port,
                    samples=st.samples,
                    raw_lines=st.raw_lines,
                    dropped=self.dropped(role),
                    stamps_repaired=st.device.stamper.repaired,
                    gap_count=st.gap_count,
                    largest_gaps=list(st.gaps),
                    outages=outages,
                    first_stamp_ns=st.first_ns,
                    last_stamp_ns=st.last_ns,
                    sentences={} if imu else dict(sorted(self.nmea.sentences.items())),
                    fix_quality={} if imu else dict(sorted(self.nmea.fix_quality.items())),
                    other_vn_types=dict(self.vn.other_types) if imu else {},
                    vn100_replies=list(getattr(st.device, "replies", [])) if imu else [],
                    last_error=reader.last_error if reader is not None and still_away else "",
                    device_dropped=replayed.dropped
                    if (replayed := self.replayed.get(role)) is not None
                    else 0,
                )
            )
        return RecordSummary(
            path=path,
            fmt=self.options.fmt,
            duration_s=duration_s,
            stop_reason=stop_reason,
            streams=tuple(streams),
            messages=dict(self.writer.counts),
        )


def _devices(options: RecordOptions, clock: HostClock) -> list[SerialDevice]:
    devices: list[SerialDevice] = []
    if options.imu_port:
        devices.append(Vn100(options.imu_port, clock, options.imu_baud, options.imu_config))
    if options.gps_port:
        devices.append(NmeaGps(options.gps_port, clock, options.gps_baud))
    if not devices:
        raise InputError("nothing to record: give --imu PORT and/or --gps PORT")
    if options.imu_config.asks and not options.imu_port:
        raise InputError("--imu-rate and --imu-set-baud configure the VN-100: give --imu PORT too")
    if options.imu_port and options.imu_port == options.gps_port:
        raise InputError(f"--imu and --gps are the same port {options.imu_port}; give two ports")
    return devices


def record(
    options: RecordOptions,
    stop: threading.Event,
    *,
    on_status: StatusCallback | None = None,
    on_event: EventCallback | None = None,
    status_period_s: float = 0.25,
    clock: HostClock | None = None,
    replayed: Mapping[str, ReplayedDevice] | None = None,
) -> RecordSummary:
    """Record until ``stop`` is set or ``options.duration_s`` has passed (module docstring).

    Args:
        replayed: for a replay (:mod:`drivers.replay`), per role, the device that plays the
            recording: its lines get the recording's stamps, and its drops are counted.

    Returns:
        The summary; its ``path`` is None when no valid line arrived (no bag is left).

    Raises:
        OutputError: the output exists, or its folder does not or cannot be written
            (checked first); or writing failed while recording (a full disk): recording
            stops, the unfinished bag is removed, and the message names the journal to
            give to ``gnss-ins record --recover`` (see :func:`recover`).
        DriverError: a device cannot be opened or configured at the start (nothing is
            written), or a reader failed unexpectedly (the bag is closed first).
        InputError: no port given, or the same port twice.
    """
    clock = clock or HostClock()
    writer = BagStreamWriter(options.output, options.fmt, overwrite=options.overwrite)
    rec = _Recorder(options, writer, clock, on_event, replayed)
    opened: list[SerialDevice] = []
    try:
        devices = _devices(options, clock)
        pending: list[_Lines] = []
        for dev in devices:
            lines = dev.open()
            opened.append(dev)
            rec.streams[dev.role] = _Stream(dev.role, dev, options.gap_factor)
            if lines:
                pending.append(_Lines(dev.role, lines))
        rec.open_journal()
    except BaseException:
        for dev in opened:
            dev.close()
        writer.abort()
        raise

    q: queue.Queue[_Item] = queue.Queue()
    for item in pending:
        q.put(item)
    readers = [_Reader(dev, q, options) for dev in devices]
    for r in readers:
        r.start()
    ports = ", ".join(f"{d.role.upper()} {d.port} at {d.link.baud} baud" for d in devices)
    rec.event("all", "recording", f"recording {ports} to {options.output} ({options.fmt})")

    stop_reason = "stop requested"
    fault: _OutputFaultError | None = None
    failed = False
    try:
        stop_reason = _loop(rec, q, stop, options, on_status, status_period_s)
    except _OutputFaultError as err:
        fault = err
    except BaseException:
        failed = True
        raise
    finally:
        for r in readers:
            r.stop_event.set()
        for r in readers:
            r.join()
        path = _finish(rec, q, fault, failed)
    return rec.summary(path, stop_reason, readers, duration_from_stamps=bool(replayed))


def _finish(
    rec: _Recorder, q: queue.Queue[_Item], fault: _OutputFaultError | None, failed: bool
) -> Path | None:
    """Write what the readers left in the queue, close the journal and the bag.

    ``failed``: an exception is on its way out; keep what can still be kept, quietly.

    Raises:
        OutputError: writing failed (``fault``, or now): see :func:`record`.
    """
    writer = rec.writer
    try:
        while fault is None:
            try:
                queued = q.get_nowait()
            except queue.Empty:
                break
            if failed:
                with contextlib.suppress(Exception):  # keep what can still be kept
                    rec.handle(queued)
            else:
                rec.handle(queued)
        if fault is None:
            rec.close_journal()
    except _OutputFaultError as err:
        fault = err
    if fault is not None:
        if failed:
            writer.abandon()
            return None
        raise rec.give_up(fault.error, lost=_queued_lines(q)) from fault.error
    if not writer.counts:
        writer.abort()  # nothing arrived: leave nothing behind
        return None
    try:
        return writer.close()
    except OutputWriteError as err:  # not finished (a full disk); other errors keep the bag
        if failed:
            return None
        raise rec.give_up(err, lost=0, finishing=True) from err


def _queued_lines(q: queue.Queue[_Item]) -> int:
    lost = 0
    while True:
        try:
            item = q.get_nowait()
        except queue.Empty:
            return lost
        if isinstance(item, _Lines):
            lost += len(item.lines)


def _loop(
    rec: _Recorder,
    q: queue.Queue[_Item],
    stop: threading.Event,
    options: RecordOptions,
    on_status: StatusCallback | None,
    status_period_s: float,
) -> str:
    clock = rec.clock
    start = next_status = clock.elapsed_s()  # the duration counts from here, once configured
    end = start + options.duration_s if options.duration_s is not None else None
    while True:
        elapsed = clock.elapsed_s()
        if stop.is_set():
            return "stop requested"
        if end is not None and elapsed >= end:
            return "duration reached"
        if elapsed >= next_status:
            rec.flush_journal()
            if on_status is not None:
                on_status(rec.status())
            next_status = elapsed + status_period_s
        wait = next_status - elapsed
        if end is not None:
            wait = min(wait, end - elapsed)
        try:
            item = q.get(timeout=max(wait, 0.0))
        except queue.Empty:
            continue
        rec.handle(item)
        for _ in range(256):  # a burst: handle what is queued before looking at the clock
            try:
                rec.handle(q.get_nowait())
            except queue.Empty:
                break


# ---------------------------------------------------------------------------------------
# Text for the CLI.


def _hms(seconds: float) -> str:
    s = max(int(seconds), 0)
    return f"{s // 3600:02d}:{s % 3600 // 60:02d}:{s % 60:02d}"


_FIX_NAMES = {0: "none", 1: "GPS", 2: "DGPS", 4: "RTK", 5: "RTK float", 6: "DR"}


def format_status(status: RecorderStatus) -> str:
    """The one-line live status: elapsed time, per stream rate, fix, drops, gaps."""
    parts = [_hms(status.elapsed_s)]
    for s in status.streams:
        if not s.connected:
            head = f"{s.role.upper()} LOST {s.away_s or 0:.0f} s, retrying"
        else:
            head = f"{s.role.upper()} {s.rate_hz:5.1f} Hz {s.samples}"
        if s.role == "gps" and s.fix_quality is not None:
            head += f" fix {_FIX_NAMES.get(s.fix_quality, s.fix_quality)}"
            if s.num_sats is not None and s.num_sats >= 0:
                head += f" {s.num_sats} sats"
            if s.hdop is not None and s.hdop == s.hdop:
                head += f" HDOP {s.hdop:.1f}"
        elif s.role == "gps" and s.connected:
            head += " no fix yet"
        head += f" | dropped {s.dropped} gaps {s.gaps}"
        parts.append(head)
    return "  ".join(parts)


def _counts(d: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in d.items()) if d else "none"


def format_summary(summary: RecordSummary) -> str:
    """The end-of-recording summary: counts per stream, drops by kind, gaps, outages."""
    where = f"wrote {summary.path} ({summary.fmt})" if summary.path else "no bag written"
    lines = [f"{where}: {_hms(summary.duration_s)} recorded, {summary.stop_reason}"]
    for s in summary.streams:
        what = "samples (IMU + magnetometer)" if s.role == "imu" else "fixes"
        lines.append(f"  {s.role} {s.port}: {s.samples} {what}, {s.raw_lines} raw lines")
        lines.append(f"    dropped: {_counts(s.dropped)}")
        if s.device_dropped:
            lines.append(
                f"    dropped by the device: {s.device_dropped} lines (its output buffer "
                "overflowed)"
            )
        if s.stamps_repaired:
            lines.append(f"    stamps repaired (1 ns after the previous): {s.stamps_repaired}")
        if s.role == "gps":
            lines.append(f"    sentences: {_counts(s.sentences)}")
            quality = {_FIX_NAMES.get(q, str(q)): n for q, n in s.fix_quality.items()}
            lines.append(f"    fix quality: {_counts(quality)}")
        if s.other_vn_types:
            lines.append(f"    other VN lines: {_counts(s.other_vn_types)}")
        if s.vn100_replies:
            lines.append(f"    VN-100 replies: {', '.join(s.vn100_replies)}")
        gaps = ", ".join(f"{g.length_s:.3f} s at {_hms(g.start_s)}" for g in s.largest_gaps)
        lines.append(f"    gaps: {s.gap_count}" + (f" (largest: {gaps})" if gaps else ""))
        for o in s.outages:
            length = f"for {o.length_s:.1f} s" if o.length_s is not None else "until the end"
            lines.append(f"    device lost at {_hms(o.start_s)} {length}: {o.reason}")
        if s.last_error:
            lines.append(f"    last retry: {s.last_error}")
    if summary.messages:
        lines.append(f"  messages: {_counts(summary.messages)}")
    if (j := summary.journal) is not None:
        text = f"  journal: {j.lines} lines recovered"
        skipped = []
        if j.damaged:
            skipped.append(f"{j.damaged} damaged lines")
        if j.nul_bytes:
            skipped.append(f"{j.nul_bytes} NUL bytes (what a power loss leaves)")
        if j.cut_last_line:
            skipped.append("the last line, cut short")
        lines.append(text + (f"; skipped {', '.join(skipped)}" if skipped else ""))
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# Recovery from the journal.


@dataclass(frozen=True)
class JournalCounts:
    """What :func:`recover` read back from a journal."""

    lines: int  # valid lines, decoded again
    damaged: int  # lines or pieces of lines skipped: not a journal line, or a stamp out of order
    nul_bytes: int  # NUL bytes skipped (what a power loss leaves where data was not written)
    cut_last_line: bool  # the last line had no line end (cut by the kill): skipped


def recover(
    staging_dir: Path, output: Path, fmt: str = "ros1", *, overwrite: bool = False
) -> RecordSummary:
    """Rebuild a bag from the journal of a recording that could not close its bag.

    A recording keeps, in its hidden staging folder beside the bag
    (``.<name>.<random>.partial``), a journal of every line received with its stamp. A
    ``kill -9``, a power loss or a full disk leaves that folder behind (the bag in it, if
    any, has no index and is unreadable); this decodes the journal again, as the recorder
    did, into a new bag. Lines the journal lost in the last fraction of a second, and the
    framing counts (partial, binary...), cannot be recovered.

    Damage is skipped and counted (:class:`JournalCounts`): a line that is not
    ``<stamp_ns> <imu|gps> <line>``; runs of NUL bytes, which a power loss leaves where the
    file system had not written the data yet (the piece of a line before such a run is cut;
    the piece after it is kept only when it is a whole journal line); and a stamp that does
    not follow the previous one of its role (the recorder's stamps increase strictly), which
    is what a line whose beginning was lost looks like. The summary's duration is the time
    the recovered stamps span.

    Raises:
        InputError: no journal in ``staging_dir``.
        OutputError: as :class:`BagStreamWriter`.
    """
    journal = Path(staging_dir) / JOURNAL_NAME
    if not journal.is_file():
        raise InputError(
            f"{staging_dir}: no {JOURNAL_NAME} in it; give the .partial folder that a killed "
            "recording left beside its bag"
        )
    clock = HostClock()
    writer = BagStreamWriter(output, fmt, overwrite=overwrite)
    rec = _Recorder(RecordOptions(output, fmt), writer, clock, None)
    devices: dict[str, SerialDevice] = {
        "imu": Vn100("(journal)", clock),
        "gps": NmeaGps("(journal)", clock),
    }
    reading = _JournalReader()
    try:
        with journal.open("rb") as f:
            for text in f:
                for stamp, role, line in reading.lines(text):
                    if role not in rec.streams:
                        rec.streams[role] = _Stream(role, devices[role], ReadConfig().gap_factor)
                    rec.handle(_Lines(role, [TimedLine(stamp, line)]))
    except _OutputFaultError as err:
        writer.abort()
        raise OutputWriteError(f"cannot write {output} ({_reason(err.error)})") from err.error
    except OSError as err:
        writer.abort()
        raise InputError(f"cannot read {journal} ({err.strerror})") from err
    except BaseException:
        writer.abort()
        raise
    counts = reading.counts()
    path: Path | None = None
    if writer.counts:
        path = writer.close()
    else:
        writer.abort()
    summary = rec.summary(path, "recovered from the journal", [], duration_from_stamps=True)
    return dataclasses.replace(summary, journal=counts)


class _JournalReader:
    """Journal lines to ``(stamp_ns, role, line)``, skipping and counting damage (see
    :func:`recover`)."""

    # A stamp this far behind the latest of the other role is a line whose beginning was lost
    # (the roles' lines reach the journal in the order they were handled, seconds apart at
    # most).
    _ACROSS_ROLES_NS = 60 * NS_PER_S

    def __init__(self) -> None:
        self.valid = 0
        self.damaged = 0
        self.nul_bytes = 0
        self.cut_last_line = False
        self._last_ns: dict[str, int] = {}

    def counts(self) -> JournalCounts:
        return JournalCounts(self.valid, self.damaged, self.nul_bytes, self.cut_last_line)

    def lines(self, text: bytes) -> list[tuple[int, str, bytes]]:
        if not text.endswith(b"\n"):
            self.cut_last_line = True  # only the last line can lack its end: cut by the kill
            return []
        body = text[:-1]
        whole = True
        if b"\0" in body:
            self.nul_bytes += body.count(b"\0")
            if body[: body.index(b"\0")]:
                self.damaged += 1  # the line the NUL run cut
            body = body[body.rindex(b"\0") + 1 :]
            whole = False  # what follows the run may be the end of a line
            if not body:
                return []
        parsed = _journal_line(body)
        if parsed is None or not self._in_order(parsed[0], parsed[1], whole):
            self.damaged += 1
            return []
        self.valid += 1
        self._last_ns[parsed[1]] = parsed[0]
        return [parsed]

    def _in_order(self, stamp_ns: int, role: str, whole: bool) -> bool:
        last = self._last_ns.get(role)
        if last is not None and stamp_ns <= last:
            return False
        latest = max(self._last_ns.values(), default=None)
        if latest is None:
            return whole  # nothing to check a piece after damage against: not trusted
        return stamp_ns >= latest - self._ACROSS_ROLES_NS


def _journal_line(text: bytes) -> tuple[int, str, bytes] | None:
    stamp, _, rest = text.partition(b" ")
    role, _, line = rest.partition(b" ")
    if not stamp.isdigit() or role not in (b"imu", b"gps") or not is_printable(line) or not line:
        return None
    return int(stamp), role.decode("ascii"), line
