"""Replay a recording's raw lines into pseudo-terminals, at the original rate.

``gnss-ins replay drive.bag`` (and ``gnss-ins record --replay drive.bag``) let anyone
exercise the drivers without hardware: the IMU's ``$VNYMR`` lines and the GNSS receiver's
sentences go out on two emulated serial devices (:mod:`drivers.emulator`), each at its
recorded receive time (scaled by ``speed``), paced by the wire time at the device's baud
rate.

Where the lines come from (:func:`replay_script`), for each input file:

* a raw-line topic (our own bags' ``/imu/raw`` and ``/gps/raw``: every sentence the receiver
  sent, RMC and GSA included), else
* the raw string field of the lab's composite messages or the raw column of a CSV,
  unwrapped (bytes or list repr); a line that lost its checksum gets one back (the sensor
  always sends one), counted in the notes;
* a role with no raw line at all is rebuilt from the samples (``$VNYMR`` from the IMU,
  magnetometer and attitude series, GGA from the fixes), also said in the notes.

Stamps are the files' receive times (bag receive time, CSV logging time), which keep the
original rate and gaps; lines are put in time order.

A recorder fed by a replay (``gnss-ins record --replay``) writes each line with its stamp in
the recording (:class:`OriginalStamps`), not the time it arrived: a replay at ``--speed 5``
gives a copy with the recording's rates and durations, not one five times shorter.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from drivers import vn100
from drivers.emulator import LineEmulator, PtyPort, crlf
from drivers.serial_link import STANDARD_BAUD_RATES, check_baud, check_positive
from drivers.timing import TimedLine
from gnss_ins.conventions import GAUSS_TO_TESLA, NS_PER_S, flu_to_frd
from gnss_ins.errors import DriverError, InputError
from gnss_ins.io.lines import format_gga, format_vnymr, split_sentence, unwrap_raw, with_checksum
from gnss_ins.io.load import load_recording, read_streams
from gnss_ins.io.native import NativeGps, NativeImu, NativeRawLines, NativeStream
from gnss_ins.recording import Recording

Script = list[tuple[float, bytes]]


@dataclass
class ReplayScript:
    """Each role's lines as ``(offset_s, line + CRLF)`` from the first stamp of either role,
    ``start_ns`` (epoch ns)."""

    imu: Script = field(default_factory=list)
    gps: Script = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    start_ns: int = 0

    @property
    def duration_s(self) -> float:
        ends = [s[-1][0] for s in (self.imu, self.gps) if s]
        return max(ends) if ends else 0.0


def _with_checksum_back(line: str, counts: dict[str, int]) -> str:
    _, status = split_sentence(line)
    if "*" not in line and line.startswith("$") and status.usable:
        counts["checksum_added"] += 1
        return with_checksum(line[1:])
    return line


def _raw_lines(
    stamps: Sequence[int], raws: Sequence[str], prefix: tuple[str, ...], counts: dict[str, int]
) -> list[tuple[int, str]]:
    out = []
    for stamp, raw in zip(stamps, raws, strict=True):
        text = unwrap_raw(raw)
        if not text.startswith(prefix):
            counts["empty_or_foreign"] += 1
            continue
        out.append((int(stamp), _with_checksum_back(text, counts)))
    return out


def _raw_from_streams(
    streams: Sequence[NativeStream], role: str, counts: dict[str, int]
) -> list[tuple[int, str]]:
    prefix = ("$VN",) if role == "imu" else ("$GP", "$GN", "$GL", "$GA", "$BD", "$P")
    for s in streams:  # a raw-line topic holds every line: best
        if isinstance(s, NativeRawLines) and any(
            unwrap_raw(x).startswith(prefix) for x in s.lines[:20]
        ):
            return _raw_lines(s.recv_ns.tolist(), s.lines, prefix, counts)
    for s in streams:
        if role == "imu" and isinstance(s, NativeImu) and s.raw:
            return _raw_lines(s.recv_ns.tolist(), s.raw, prefix, counts)
        if role == "gps" and isinstance(s, NativeGps) and s.raw:
            return _raw_lines(s.recv_ns.tolist(), s.raw, prefix, counts)
    return []


def _vec(row: NDArray[np.float64]) -> tuple[float, float, float]:
    return float(row[0]), float(row[1]), float(row[2])


def _gga_without_nan(line: str) -> str:
    body = line[1:].split("*")[0].replace(",nan,", ",,")
    return with_checksum(body)


def _rebuilt(rec: Recording, role: str) -> list[tuple[int, str]]:
    """Lines made from the samples when a recording kept no raw line for ``role``."""
    out: list[tuple[int, str]] = []
    if role == "imu" and rec.imu is not None:
        imu = rec.imu
        mag_at = {int(t): i for i, t in enumerate(rec.mag.stamp_ns)} if rec.mag else {}
        att = rec.attitude
        att_at = {int(t): i for i, t in enumerate(att.stamp_ns)} if att is not None else {}
        accel, gyro = flu_to_frd(imu.accel_mps2), flu_to_frd(imu.gyro_radps)
        mag_g = flu_to_frd(rec.mag.field_t) / GAUSS_TO_TESLA if rec.mag else None
        for i, stamp in enumerate(imu.stamp_ns.tolist()):
            j = mag_at.get(stamp)
            m = _vec(mag_g[j]) if mag_g is not None and j is not None else (0.0, 0.0, 0.0)
            k = att_at.get(stamp)
            ypr = (
                (float(att.yaw_deg[k]), float(att.pitch_deg[k]), float(att.roll_deg[k]))
                if att is not None and k is not None
                else (0.0, 0.0, 0.0)
            )
            out.append((stamp, format_vnymr(ypr, m, _vec(accel[i]), _vec(gyro[i]))))
    if role == "gps" and rec.gnss is not None:
        g = rec.gnss
        for i, stamp in enumerate(g.stamp_ns.tolist()):
            quality = int(g.fix_quality[i])
            line = format_gga(
                (stamp / NS_PER_S) % 86_400.0,
                float(g.lat_deg[i]),
                float(g.lon_deg[i]),
                quality if quality >= 0 else 1,
                max(int(g.num_sats[i]), 0),
                float(g.hdop[i]),
                float(g.alt_m[i]) if math.isfinite(g.alt_m[i]) else 0.0,
            )
            out.append((stamp, _gga_without_nan(line)))
    return out


def replay_script(paths: Sequence[Path | str], msg_dirs: Sequence[Path | str] = ()) -> ReplayScript:
    """The lines to replay from one recording (one or more files of the same drive).

    Raises:
        InputError (and the reader's other errors): unreadable input, or no IMU and no
            GNSS stream in it.
    """
    if not paths:
        raise InputError("nothing to replay; give a bag or CSV file")
    dirs = [Path(d) for d in msg_dirs]
    counts = {"checksum_added": 0, "empty_or_foreign": 0}
    lines: dict[str, list[tuple[int, str]]] = {"imu": [], "gps": []}
    notes: list[str] = []
    streams: list[NativeStream] = []
    for p in paths:
        found, _ = read_streams(Path(p), dirs)
        streams.extend(found)
    for role in ("imu", "gps"):
        lines[role] = _raw_from_streams(streams, role, counts)
    present = {
        "imu": any(isinstance(s, NativeImu) for s in streams),
        "gps": any(isinstance(s, NativeGps) for s in streams),
    }
    missing = [r for r in ("imu", "gps") if not lines[r] and present[r]]
    if missing:
        rec = load_recording(paths, msg_dirs=dirs, require=())
        for role in missing:
            lines[role] = _rebuilt(rec, role)
            if lines[role]:
                notes.append(
                    f"{role}: the recording keeps no raw lines; {len(lines[role])} were "
                    "rebuilt from the samples"
                )
    if not lines["imu"] and not lines["gps"]:
        raise InputError(f"{', '.join(map(str, paths))}: no IMU or GNSS lines to replay")
    if counts["checksum_added"]:
        notes.append(f"{counts['checksum_added']} raw lines had lost their checksum; added")
    if counts["empty_or_foreign"]:
        notes.append(f"{counts['empty_or_foreign']} raw fields were empty or not sensor lines")
    ordered = {role: sorted(ls, key=lambda x: x[0]) for role, ls in lines.items()}
    t0 = min(ls[0][0] for ls in ordered.values() if ls)

    def items(role: str) -> Script:
        return [((t - t0) / NS_PER_S, crlf(x.encode("ascii", "replace"))) for t, x in ordered[role]]

    return ReplayScript(imu=items("imu"), gps=items("gps"), notes=notes, start_ns=t0)


def check_replay_options(speed: float, imu_baud: int, gps_baud: int) -> None:
    """Refuse a time scale or baud rates no replay can play at (before a file is read).

    Raises:
        DriverError: ``speed`` is not a finite number in (0, :data:`MAX_SPEED`], or a baud
            rate is not one the
            device talks at.
    """
    check_positive("--speed", speed, "the time scale (2 plays twice as fast)")
    if speed > MAX_SPEED:
        raise DriverError(
            f"--speed {speed:g}: at most {MAX_SPEED:g} (a recorder cannot read faster; the "
            "lines it misses would only be dropped)"
        )
    check_baud("--imu-baud", imu_baud, vn100.BAUD_RATES, "the VN-100")
    check_baud("--gps-baud", gps_baud, STANDARD_BAUD_RATES, "a serial GNSS receiver")


MAX_SPEED = 1000.0
"""The fastest replay: 40 Hz of ``$VNYMR`` at 1000x is 40 000 lines/s, beyond any reader."""

_MATCH_AHEAD = 64
"""How far past the last matched line a received line is looked for among the sent ones."""


class OriginalStamps:
    """The recording's stamps for the lines a replayed device sent (a recorder's
    :class:`~drivers.recorder.ReplayedDevice`).

    Each received line is matched, in order, with the lines the emulator sent (it logs their
    script offsets before their bytes go out, so a line read is always logged): its stamp is
    then ``start_ns`` plus its offset. A line that matches none (a line the framer cut or
    joined) gets the host time since the last matched line, scaled by ``speed``; such lines
    are counted in :attr:`unmatched`. Stamps are made strictly increasing (ties in the
    recording become 1 ns apart).
    """

    def __init__(self, emulator: LineEmulator, start_ns: int, speed: float) -> None:
        self.emulator = emulator
        self.start_ns = start_ns
        self.speed = speed
        self.unmatched = 0
        self._next = 0
        self._last_host_ns: int | None = None
        self._last_original_ns = start_ns
        self._last_out_ns = start_ns - 1

    @property
    def dropped(self) -> int:
        return self.emulator.dropped

    def stamp_at(self, host_ns: int) -> int:
        if self._last_host_ns is None:
            return self.start_ns
        return self._last_original_ns + round((host_ns - self._last_host_ns) * self.speed)

    def original(self, lines: list[TimedLine]) -> list[TimedLine]:
        out = []
        for timed in lines:
            offset_s = self._match(timed.line)
            if offset_s is None:
                self.unmatched += 1
                stamp = self.stamp_at(timed.stamp_ns)
            else:
                stamp = self.start_ns + round(offset_s * NS_PER_S)
                self._last_host_ns, self._last_original_ns = timed.stamp_ns, stamp
            stamp = max(stamp, self._last_out_ns + 1)
            self._last_out_ns = stamp
            out.append(TimedLine(stamp, timed.line))
        return out

    def _match(self, line: bytes) -> float | None:
        sent, offsets = self.emulator.sent, self.emulator.sent_offsets_s
        for j in range(self._next, min(len(offsets), self._next + _MATCH_AHEAD)):
            if sent[j].rstrip(b"\r\n") == line:
                self._next = j + 1
                return offsets[j]
        return None


def check_link(option: str, link: Path) -> None:
    """Refuse a link path the replay would destroy or cannot make.

    The replay makes ``link`` a symlink to its pseudo-terminal and removes it at the end; an
    existing file there (or a symlink to something else than a pseudo-terminal, which a
    replay that was killed leaves) is never replaced.

    Raises:
        DriverError: ``link`` exists and is not a stale replay link, or its folder is
            missing.
    """
    if link.is_symlink():
        if str(link.readlink()).startswith("/dev/pts/"):
            return  # left by a replay that was killed: ours to replace
        raise DriverError(
            f"{option} {link}: a symlink to {link.readlink()} is there already; the replay "
            "never replaces it: choose another path"
        )
    if link.exists():
        raise DriverError(
            f"{option} {link}: exists already; the replay makes a symlink there and never "
            "replaces a file: choose another path"
        )
    if not link.parent.is_dir():
        raise DriverError(f"{option} {link}: the folder {link.parent} does not exist")


class Replay:
    """Two emulated devices playing a :class:`ReplayScript` (only the roles it has)."""

    def __init__(
        self,
        script: ReplayScript,
        *,
        imu_link: Path | None = None,
        gps_link: Path | None = None,
        speed: float = 1.0,
        imu_baud: int = 115200,
        gps_baud: int = 4800,
    ) -> None:
        check_replay_options(speed, imu_baud, gps_baud)
        for option, link in (("--imu-link", imu_link), ("--gps-link", gps_link)):
            if link is not None:
                check_link(option, Path(link))
        self.script = script
        self.speed = speed
        self.ports: dict[str, PtyPort] = {}
        self.emulators: dict[str, LineEmulator] = {}
        for role, items, link, baud in (
            ("imu", script.imu, imu_link, imu_baud),
            ("gps", script.gps, gps_link, gps_baud),
        ):
            if not items:
                continue
            try:
                port = PtyPort(link)
            except OSError as err:
                for opened in self.ports.values():
                    opened.close()
                raise DriverError(
                    f"cannot make the {role} port {link or ''} ({err.strerror}); choose a "
                    "link path in a folder you may write to"
                ) from err
            self.ports[role] = port
            # Time runs ``speed`` times faster, wire time too: pace at ``baud * speed``.
            self.emulators[role] = LineEmulator(
                port, items, baud=round(baud * speed), speed=speed, autostart=False
            )
        for emu in self.emulators.values():
            emu.start()

    @property
    def paths(self) -> dict[str, str]:
        return {role: port.path for role, port in self.ports.items()}

    @property
    def play_s(self) -> float:
        """How long the replay plays, host seconds."""
        return self.script.duration_s / self.speed

    def original_stamps(self) -> dict[str, OriginalStamps]:
        """Per role, what a recorder needs to give the lines their recording's stamps."""
        return {
            role: OriginalStamps(emu, self.script.start_ns, self.speed)
            for role, emu in self.emulators.items()
        }

    def script_lines(self) -> dict[str, int]:
        """Per role, the lines of the recording."""
        return {"imu": len(self.script.imu), "gps": len(self.script.gps)}

    def hosts_connected(self) -> bool:
        """Whether a program has opened and configured every port (pyserial does)."""
        return all(p.host_configured() for p in self.ports.values())

    def begin(self) -> None:
        for emu in self.emulators.values():
            emu.begin()

    def wait_done(self, timeout_s: float) -> bool:
        """Wait until every line was written and read by the host (False on timeout)."""
        deadline = time.monotonic() + timeout_s
        return all(
            emu.wait_done(max(deadline - time.monotonic(), 0.0)) for emu in self.emulators.values()
        )

    def counts(self) -> dict[str, tuple[int, int]]:
        """Per role: (lines sent, lines dropped because the host did not read)."""
        return {r: (len(e.sent), e.dropped) for r, e in self.emulators.items()}

    def close(self) -> None:
        for emu in self.emulators.values():
            emu.stop()
        for emu in self.emulators.values():
            emu.join(timeout=5.0)
        for port in self.ports.values():
            port.close()

    def __enter__(self) -> Replay:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
