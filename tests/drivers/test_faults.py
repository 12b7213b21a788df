"""Output faults while recording, and journals damaged as a power loss damages them.

A full disk is made two ways: a real one (a tmpfs of 8 KB, when the tests may mount one), and
a write of the bag library that fails with the error a full disk gives (``ENOSPC``; sqlite3's
"database or disk is full"), which runs everywhere. Either way the recording stops with one
error naming the journal to recover from, and the recovery gives back every journaled line.
"""

from __future__ import annotations

import errno
import re
import sqlite3
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import pytest
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import Writer as Ros2Writer

from drivers.emulator import LineEmulator, script_at_rate
from drivers.recorder import JOURNAL_NAME, RecordOptions, recover
from gnss_ins.cli import main
from gnss_ins.errors import DriverError, OutputError
from gnss_ins.io.sample import make_sample_recording
from gnss_ins.io.writer import write_bag
from tests.drivers.conftest import WAIT_S, MountDisk, RealLines
from tests.drivers.test_recorder import MakeHarness, emulator, raw, read_topics

RECOVER = re.compile(r"gnss-ins record --recover (\S+) -o (\S+)$")


def _fail_after(monkeypatch: pytest.MonkeyPatch, cls: Any, n: int, error: Exception) -> None:
    """``cls.write`` succeeds ``n`` times, then raises ``error`` (what a full disk does)."""
    original = cls.write
    calls = [0]

    def write(self: Any, *args: Any) -> None:
        calls[0] += 1
        if calls[0] > n:
            raise error
        original(self, *args)

    monkeypatch.setattr(cls, "write", write)


def _wait_failed(h: Any) -> BaseException:
    assert h.thread is not None
    h.thread.join(WAIT_S)
    assert not h.thread.is_alive(), "the recorder did not stop after the write fault"
    assert h.error is not None
    return h.error  # type: ignore[no-any-return]


@pytest.mark.parametrize(
    ("fmt", "name", "writer", "error", "why"),
    [
        ("ros1", "x.bag", Ros1Writer, OSError(errno.ENOSPC, "No space left on device"), "no "),
        ("sqlite3", "x", Ros2Writer, sqlite3.OperationalError("database or disk is full"), "da"),
    ],
)
def test_a_full_disk_stops_the_recording_and_names_the_journal_to_recover(
    tmp_path: Path,
    real_lines: RealLines,
    harness: MakeHarness,
    emulators: list[LineEmulator],
    monkeypatch: pytest.MonkeyPatch,
    fmt: str,
    name: str,
    writer: Any,
    error: Exception,
    why: str,
) -> None:
    lines = real_lines.vnymr[:80]
    ei = emulator(emulators, tmp_path, "imu", script_at_rate(lines, 40.0), 115200)
    _fail_after(monkeypatch, writer, 3 * 20, error)  # 20 samples (imu, mag, raw), then full
    out = tmp_path / name
    h = harness(RecordOptions(out, fmt, imu_port=ei.port.path))
    h.wait_event("recording")
    ei.begin()
    err = _wait_failed(h)
    assert isinstance(err, OutputError)
    text = str(err)
    assert "\n" not in text
    assert re.match(
        rf"recording stopped after [\d.]+ s: cannot write {re.escape(str(out))} \({why}", text
    )
    m = RECOVER.search(text)
    assert m is not None and m.group(2) == str(out), text
    staging = Path(m.group(1))
    held = re.search(r"the (\d+) lines received until then are in (\S+):", text)
    assert held is not None and held.group(2) == str(staging / JOURNAL_NAME)
    assert not out.exists()
    assert [p.name for p in staging.iterdir()] == [JOURNAL_NAME]  # the unfinished bag is gone

    monkeypatch.undo()
    summary = recover(staging, tmp_path / "back.bag")
    got = raw(read_topics(tmp_path / "back.bag"), "imu")
    assert len(got) == int(held.group(1)) >= 20 and got == list(lines[: len(got)])
    assert summary.journal is not None and summary.journal.lines == len(got)


def test_a_bag_that_cannot_be_finished_leaves_a_complete_journal(
    tmp_path: Path,
    real_lines: RealLines,
    harness: MakeHarness,
    emulators: list[LineEmulator],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The disk fills while the index is written at the end: every line is in the journal."""
    lines = real_lines.vnymr[:40]
    ei = emulator(emulators, tmp_path, "imu", script_at_rate(lines, 40.0), 115200)

    def close(self: Any) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Ros1Writer, "close", close)
    out = tmp_path / "end.bag"
    h = harness(RecordOptions(out, imu_port=ei.port.path))
    h.wait_event("recording")
    ei.begin()
    h.wait_drained(imu=[ei])
    finish = r"^recorded [\d.]+ s but cannot finish .*end\.bag \(no space left on device\)"
    with pytest.raises(OutputError, match=finish) as info:
        h.finish()
    m = RECOVER.search(str(info.value))
    assert m is not None and "the 40 lines received until then" in str(info.value)
    monkeypatch.undo()
    recover(Path(m.group(1)), tmp_path / "back.bag")
    assert raw(read_topics(tmp_path / "back.bag"), "imu") == list(lines)


@pytest.fixture(scope="module")
def sample_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    rec = make_sample_recording(3.0, seed=4)
    path = tmp_path_factory.mktemp("sample") / "sample.bag"
    write_bag(rec, path)
    assert rec.imu is not None
    return path, list(rec.imu.raw)


def gnss_ins(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gnss_ins.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_a_real_full_disk_is_one_line_naming_recover(
    tmp_path: Path, small_disk: MountDisk, sample_bag: tuple[Path, list[str]]
) -> None:
    """8 KB of tmpfs: the journal (17 KB) and the bag fill it; journal.close() fails too."""
    disk = small_disk("full", "size=8k")
    bag, imu_lines = sample_bag
    out = disk / "x.bag"
    done = gnss_ins("record", "--replay", str(bag), "-o", str(out), "--speed", "3")
    assert done.returncode == 2, done.stderr
    last = done.stderr.splitlines()[-1]
    assert "Traceback" not in done.stderr and last.startswith("gnss-ins: error: recording stopped")
    assert "(no space left on device)" in last
    m = RECOVER.search(last)
    assert m is not None and m.group(2) == str(out)
    assert not out.exists()

    back = tmp_path / "back.bag"  # on a disk with room
    done = gnss_ins("record", "--recover", m.group(1), "-o", str(back))
    assert done.returncode == 0, done.stderr
    topics = read_topics(back)
    got = raw(topics, "imu")
    assert 0 < len(got) < len(imu_lines) and got == imu_lines[: len(got)]
    recovered = re.search(r"journal: (\d+) lines recovered", done.stdout)
    assert recovered is not None
    assert int(recovered.group(1)) == len(got) + len(raw(topics, "gps"))


@pytest.mark.parametrize("where", ["record", "recover"])
def test_a_read_only_folder_is_one_line(
    tmp_path: Path, small_disk: MountDisk, sample_bag: tuple[Path, list[str]], where: str
) -> None:
    ro = small_disk("ro", "ro,size=64k")
    bag, _ = sample_bag
    if where == "record":
        done = gnss_ins("record", "--replay", str(bag), "-o", str(ro / "x.bag"))
    else:
        (tmp_path / "j").mkdir()
        (tmp_path / "j" / JOURNAL_NAME).write_text("1 imu $VNYMR\n")
        done = gnss_ins("record", "--recover", str(tmp_path / "j"), "-o", str(ro / "x.bag"))
    assert done.returncode == 2
    assert done.stderr == (
        f"gnss-ins: error: cannot write in {ro} (read-only file system); choose a folder you "
        "may write to that has room\n"
    )


def test_outputs_that_cannot_be_bags_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a_file = tmp_path / "notes.txt"
    a_file.write_text("x")
    cases = [
        (["-o", str(a_file / "x.bag")], f"{a_file} is not a folder, so"),
        (["-o", str(a_file / "sub" / "x.bag")], f"{a_file} is not a folder, so"),
        (["-o", "/dev/null/x.bag"], "/dev/null is not a folder, so"),
        (["-o", "/dev/null"], "a ros1 bag must be a file ending in .bag, got /dev/null"),
        (["-o", "/dev/null", "--format", "mcap"], "/dev/null exists already; choose another"),
        (
            ["-o", "/dev/null", "--format", "mcap", "--overwrite"],
            "/dev/null is not a file (a device or a pipe?)",
        ),
        (["-o", str(tmp_path), "--format", "mcap", "--overwrite"], "but not a ROS2 bag"),
    ]
    for extra, expected in cases:
        assert main(["record", "--gps", "/dev/ttyNONE", *extra]) == 2, extra
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("gnss-ins: error: "), (extra, err)
        assert expected in err, (extra, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_an_unwritable_folder_is_one_line(tmp_path: Path) -> None:
    import os

    if os.geteuid() == 0:
        pytest.skip("root may write anywhere: EACCES cannot be made by permissions")
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    done = gnss_ins("record", "--gps", "/dev/ttyNONE", "-o", str(locked / "x.bag"))
    assert done.returncode == 2
    assert done.stderr == (
        f"gnss-ins: error: cannot write in {locked} (permission denied); choose a folder you "
        "may write to that has room\n"
    )


def _journal(real_lines: RealLines, n: int) -> tuple[list[bytes], list[str]]:
    """A recorder's journal of ``n`` real IMU lines at 40 Hz (lines with their ``\\n``)."""
    t0 = 1_711_300_000_000_000_000
    lines = list(real_lines.vnymr[:n])
    return [f"{t0 + k * 25_000_000} imu {x}\n".encode() for k, x in enumerate(lines)], lines


@pytest.mark.parametrize("how", ["overwritten", "inserted"])
def test_a_power_loss_in_the_journal_loses_only_the_lines_it_hit(
    tmp_path: Path, real_lines: RealLines, how: str
) -> None:
    """4 KB of NUL bytes in the middle of the journal, over lines or between two of them."""
    entries, lines = _journal(real_lines, 200)
    data = b"".join(entries)
    ends = [sum(len(e) for e in entries[: k + 1]) for k in range(len(entries))]
    if how == "overwritten":
        start = ends[99] - 40  # inside line 100 (index 99), 4096 bytes on
        damaged = bytearray(data)
        damaged[start : start + 4096] = bytes(4096)
        hit = [
            k for k in range(200) if ends[k] > start and ends[k] - len(entries[k]) < start + 4096
        ]
        expected = [x for k, x in enumerate(lines) if k not in hit]
        skipped = 2  # the line cut by the run, and the end of the last line it reached
    else:
        start = ends[99]  # between lines 100 and 101
        damaged = bytearray(data[:start] + bytes(4096) + data[start:])
        expected, hit, skipped = lines, [], 0
    staging = tmp_path / ".d.bag.abc.partial"
    staging.mkdir()
    (staging / JOURNAL_NAME).write_bytes(bytes(damaged))

    summary = recover(staging, tmp_path / "d.bag")
    assert raw(read_topics(tmp_path / "d.bag"), "imu") == expected
    assert summary.journal is not None
    assert summary.journal.lines == len(expected) and summary.journal.nul_bytes == 4096
    assert summary.journal.damaged == skipped
    if how == "overwritten":
        assert len(hit) == 29  # 4096 bytes over journal lines of 140-145 bytes


def test_damaged_journal_lines_are_skipped_and_counted(
    tmp_path: Path, real_lines: RealLines
) -> None:
    entries, lines = _journal(real_lines, 10)
    bad = [
        b"not a journal line\n",
        entries[4][7:],  # a line whose beginning was lost: its stamp is cut, out of order
        b"1711300000100000000 imu \n",  # no sensor line
    ]
    staging = tmp_path / "j"
    staging.mkdir()
    (staging / JOURNAL_NAME).write_bytes(
        b"".join(entries[:5] + bad + entries[5:]) + entries[9][:30]  # the last line, cut
    )
    summary = recover(staging, tmp_path / "j.bag")
    assert raw(read_topics(tmp_path / "j.bag"), "imu") == lines
    j = summary.journal
    assert j is not None and (j.lines, j.damaged, j.nul_bytes, j.cut_last_line) == (10, 3, 0, True)
    assert summary.duration_s == pytest.approx(9 * 0.025)


def test_record_options_are_checked_before_anything_is_opened(tmp_path: Path) -> None:
    with pytest.raises(DriverError, match=r"--duration 0: give the seconds to record"):
        RecordOptions(tmp_path / "x.bag", gps_port="p", duration_s=0.0)
    assert list(tmp_path.iterdir()) == []


def test_an_output_that_appears_while_recording_keeps_the_complete_bag(
    tmp_path: Path, real_lines: RealLines, harness: MakeHarness, emulators: list[LineEmulator]
) -> None:
    """Not a write fault: the finished bag is kept in the staging folder, never removed."""
    lines = real_lines.vnymr[:40]
    ei = emulator(emulators, tmp_path, "imu", script_at_rate(lines, 40.0), 115200)
    out = tmp_path / "late.bag"
    h = harness(RecordOptions(out, imu_port=ei.port.path))
    h.wait_event("recording")
    ei.begin()
    h.wait_drained(imu=[ei])
    out.write_text("someone else's")
    with pytest.raises(
        OutputError, match=r"appeared while recording .* the complete bag is (\S+):"
    ):
        h.finish()
    assert out.read_text() == "someone else's"
    (staging,) = tmp_path.glob(".late.bag.*.partial")
    assert raw(read_topics(staging / "late.bag"), "imu") == list(lines)


def test_the_journal_is_written_through_to_the_disk(
    tmp_path: Path,
    real_lines: RealLines,
    harness: MakeHarness,
    emulators: list[LineEmulator],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """fsync'ed at the end (and once a second): a power loss cannot take what was closed."""
    import os

    import drivers.recorder

    synced: list[str] = []
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        real_fsync(fd)

    monkeypatch.setattr(drivers.recorder.os, "fsync", fsync)
    ei = emulator(emulators, tmp_path, "imu", script_at_rate(real_lines.vnymr[:20], 40.0), 115200)
    h = harness(RecordOptions(tmp_path / "s.bag", imu_port=ei.port.path))
    h.wait_event("recording")
    ei.begin()
    h.wait_drained(imu=[ei])
    h.finish()
    assert synced and all(p.endswith(f".partial/{JOURNAL_NAME}") for p in synced)


def test_the_recording_of_a_slow_replay_waits_for_all_of_it() -> None:
    """At --speed 0.1 a 100 s recording plays for 1000 s: the wait is the playing time."""
    from drivers.cli import _stop_after_replay

    waited: list[float] = []

    class SlowReplay:
        def __init__(self) -> None:
            self.speed, self.play_s = 0.1, 1000.0
            self.emulators: dict[str, Any] = {}

        def wait_done(self, timeout_s: float) -> bool:
            waited.append(timeout_s)
            return True

    stop = threading.Event()
    _stop_after_replay(SlowReplay(), stop, [])  # type: ignore[arg-type]  # the parts it uses
    assert stop.is_set() and waited == [2 * 1000.0 + 60.0]
