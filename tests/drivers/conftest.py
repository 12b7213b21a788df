"""Fixtures for the driver tests: real sensor lines, NMEA bursts, and a recording harness.

The lines come from a real recording (``freecode23-2024-03-24/circles``: a VN-100 at 40 Hz
and a BU-353 at 1 Hz), read through the project's reader; GSA and RMC sentences, which
that recording did not keep, are made consistent with each real GGA.
"""

from __future__ import annotations

import os
import queue
import shutil
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from drivers.emulator import LineEmulator
from drivers.recorder import (
    RecorderEvent,
    RecorderStatus,
    RecordOptions,
    RecordSummary,
    record,
)
from gnss_ins.io.lines import format_gsa, format_rmc, parse_gga
from gnss_ins.io.load import load_recording

CIRCLES = "freecode23-2024-03-24/circles"
DATE = (2024, 3, 24)  # the recording's day (UTC)
WAIT_S = 30.0  # generous: a loaded 2-core machine must not fail a test by timing


@dataclass(frozen=True)
class RealLines:
    vnymr: tuple[str, ...]
    gga: tuple[str, ...]


@pytest.fixture(scope="session")
def real_lines(real_dir: Path) -> RealLines:
    rec = load_recording(
        [real_dir / CIRCLES / "circle_imu.bag", real_dir / CIRCLES / "circle_gps.bag"]
    )
    assert rec.imu is not None and rec.gnss is not None
    return RealLines(rec.imu.raw[:400], rec.gnss.raw[:20])


def burst(gga: str) -> list[str]:
    """The puck's second: the real GGA, then a GSA and an RMC consistent with it."""
    parsed, _ = parse_gga(gga)
    assert parsed is not None
    gsa = format_gsa(3, (2, 5, 12, 13, 15), 3.1, parsed.hdop, 2.6)
    rmc = format_rmc(parsed.utc_s_of_day, DATE, parsed.lat_deg, parsed.lon_deg, 4.2, 87.5)
    return [gga, gsa, rmc]


@dataclass
class Harness:
    """``record`` in a thread, with its events in a queue."""

    options: RecordOptions
    stop: threading.Event = field(default_factory=threading.Event)
    events: queue.Queue[RecorderEvent] = field(default_factory=queue.Queue)
    seen: list[RecorderEvent] = field(default_factory=list)
    summary: RecordSummary | None = None
    error: BaseException | None = None
    thread: threading.Thread | None = None
    status: RecorderStatus | None = None

    def start(self) -> Harness:
        def run() -> None:
            try:
                self.summary = record(
                    self.options,
                    self.stop,
                    on_event=self.events.put,
                    on_status=self._on_status,
                    status_period_s=0.02,
                )
            except BaseException as err:  # handed to the test thread
                self.error = err

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()
        return self

    def wait_event(self, kind: str, role: str | None = None) -> RecorderEvent:
        for e in self.seen:
            if e.kind == kind and (role is None or e.role == role):
                self.seen.remove(e)
                return e
        while True:
            try:
                e = self.events.get(timeout=WAIT_S)
            except queue.Empty:
                raise AssertionError(f"no {kind} event within {WAIT_S} s") from None
            if e.kind == kind and (role is None or e.role == role):
                return e
            self.seen.append(e)

    def _on_status(self, status: RecorderStatus) -> None:
        self.status = status

    def wait_drained(self, **roles: list[LineEmulator]) -> None:
        """Wait until the emulators' scripts are written and the recorder has read every
        byte they wrote (exact: byte counts on both sides, no timing involved)."""
        deadline = time.monotonic() + WAIT_S
        for emus in roles.values():
            for emu in emus:
                assert emu.script_done.wait(WAIT_S), f"{emu.port.path}: script not done"
        while time.monotonic() < deadline:
            if self.error is not None:
                raise self.error
            read = {s.role: s.bytes_read for s in self.status.streams} if self.status else {}
            if all(
                all(e.pending_bytes == 0 for e in emus)
                and read.get(role) == sum(e.bytes_written for e in emus)
                for role, emus in roles.items()
            ):
                return
            time.sleep(0.01)
        raise AssertionError(f"the recorder did not read everything within {WAIT_S} s: {read}")

    def wait_samples(self, **counts: int) -> None:
        """Wait until the recorder has made this many samples (IMU) or fixes (GPS)."""
        deadline = time.monotonic() + WAIT_S
        got: dict[str, int] = {}
        while time.monotonic() < deadline:
            if self.error is not None:
                raise self.error
            got = {s.role: s.samples for s in self.status.streams} if self.status else {}
            if all(got.get(role) == n for role, n in counts.items()):
                return
            time.sleep(0.01)
        raise AssertionError(f"expected {counts} samples within {WAIT_S} s, got {got}")

    def finish(self) -> RecordSummary:
        self.stop.set()
        assert self.thread is not None
        self.thread.join(WAIT_S)
        assert not self.thread.is_alive(), "the recorder did not stop"
        if self.error is not None:
            raise self.error
        assert self.summary is not None
        return self.summary


@pytest.fixture
def harness() -> Iterator[Callable[[RecordOptions], Harness]]:
    made: list[Harness] = []

    def make(options: RecordOptions) -> Harness:
        h = Harness(options).start()
        made.append(h)
        return h

    yield make
    for h in made:
        h.stop.set()
        if h.thread is not None:
            h.thread.join(WAIT_S)


@pytest.fixture
def emulators() -> Iterator[list[LineEmulator]]:
    """Emulators to stop (and their ports to close) after the test."""
    made: list[LineEmulator] = []
    yield made
    for e in made:
        e.stop()
    for e in made:
        e.join(5.0)
        e.port.close()


MountDisk = Callable[[str, str], Path]


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[MountDisk]:
    """``mount(name, options)``: a tmpfs at ``tmp_path / name`` (``size=8k``, ``ro``...): a
    real full or read-only disk. Skips where mounting is not permitted (not root)."""
    mounted: list[Path] = []

    def mount(name: str, options: str) -> Path:
        where = tmp_path / name
        where.mkdir()
        if os.geteuid() != 0 or shutil.which("mount") is None:
            pytest.skip("mounting a small tmpfs needs root and mount(8)")
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)],
            capture_output=True,
            text=True,
            check=False,
        )
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
        mounted.append(where)
        return where

    yield mount
    for where in mounted:
        subprocess.run(["umount", str(where)], check=True)
