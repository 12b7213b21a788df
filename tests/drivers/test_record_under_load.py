"""Issue 21: the recorder on a busy machine, and the replay's advice on what lost lines.

The test makes its own CPU stress: busy processes, as many as four times the cores, each
bounded in time (they end by themselves after ``STRESS_S`` and are killed when the test is
done). Under such load the recorder may not read the port in time and the replayed device
then drops lines, as a real sensor's full output buffer does: every line must be either in
the bag, once and in order, or counted and reported as dropped, with its cause.

Measured (2 cores shared by 4 sessions, 16 busy processes, drive1's first 60 s at 20x):
2275 of 2401 IMU lines kept, 126 dropped by the device and reported ("the recorder did not
read them in time"), none lost unreported; at 1x (drive1's first 5.6 s, 225 lines): all
kept, with 8 and with 16 busy processes.
"""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import cast

import pytest

from drivers.cli import replay_drop_warnings
from drivers.replay import Replay
from tests.drivers.test_cli_record import Proc
from tests.drivers.test_recorder import raw, read_topics
from tests.realcopy import copy_ros1

STRESS_S = 90.0  # the longest a busy process lives (the test kills them before)


@contextlib.contextmanager
def busy() -> Iterator[int]:
    """CPU stress: 4 busy processes per core, each ending by itself after STRESS_S."""
    n = 4 * (os.cpu_count() or 2)
    code = f"import time\nend = time.monotonic() + {STRESS_S}\nwhile time.monotonic() < end: pass"
    procs = [subprocess.Popen([sys.executable, "-c", code]) for _ in range(n)]
    try:
        yield n
    finally:
        for p in procs:
            p.kill()
        for p in procs:
            p.wait(timeout=30)


@pytest.fixture
def drive1_minute(real_dir: Path, tmp_path: Path) -> tuple[Path, list[str]]:
    """drive1's first 60 s (2401 IMU lines), and the recording's $VNYMR lines."""
    from gnss_ins.io.load import load_recording

    first: list[int] = []

    def cut(_c: object, t: int, data: bytes, _r: object) -> tuple[int, bytes] | None:
        if not first:
            first.append(t)
        return (t, data) if t - first[0] < 60e9 else None

    src = real_dir / "freecode23-2024-03-24" / "drive1" / "drive1.bag"
    bag = copy_ros1(src, tmp_path / "minute.bag", cut)
    rec = load_recording([bag])
    assert rec.imu is not None
    return bag, [line.strip() for line in rec.imu.raw]


@pytest.mark.real
def test_under_cpu_stress_every_line_is_kept_or_counted(
    drive1_minute: tuple[Path, list[str]], tmp_path: Path
) -> None:
    bag, lines = drive1_minute
    out = tmp_path / "copy.bag"
    proc = Proc("record", "--replay", str(bag), "-o", str(out), "--speed", "20")
    proc.wait_line(r"gnss-ins record: recording IMU")  # the stress while the lines play
    with busy():
        code, stdout = proc.finish()
    assert code == 0, proc.err
    m = re.search(r"imu: (\d+) of (\d+) lines sent(?:, (\d+) dropped by the device)?", stdout)
    assert m is not None, stdout
    sent, total, dropped = int(m[1]), int(m[2]), int(m[3] or 0)
    assert total == len(lines) == 2401 and sent + dropped == total
    kept = raw(read_topics(out), "imu")
    assert len(kept) == sent  # every line the device sent is in the bag ...
    it = iter(lines)
    assert all(k.strip() in it for k in kept)  # ... once, in the recording's order
    err = "".join(proc.err) + "".join(proc.lines.queue)
    if dropped:  # every loss reported, with its cause (here the host, not the wire)
        assert f"the replay dropped {dropped} of {total} IMU lines because the recorder" in err


def test_the_baud_advice_knows_the_speed_and_the_cause() -> None:
    """At 20x it advised 57600 baud for a stream that needs 48707 x 20 bit/s on the pty,
    and it blamed the baud rate for lines the host did not read in time."""
    line = b"$VNYMR," + b"0" * 110 + b"\r\n"  # 119 bytes at 40 Hz: 47 600 baud
    script = SimpleNamespace(imu=[(k / 40.0, line) for k in range(400)], gps=[], duration_s=10.0)
    emu = SimpleNamespace(dropped=30, dropped_wire=20)
    replay = cast(Replay, SimpleNamespace(emulators={"imu": emu}, script=script, speed=20.0))
    wire, host = replay_drop_warnings(replay, "imu", 400, 9600, 4800)
    assert wire == (
        "the replay dropped 20 of 400 IMU lines on the wire: they need 47600 baud (952000 "
        "bit/s at 20x, the port paced at 192000) and --imu-baud is 9600; give --imu-baud 57600"
    )
    assert host.startswith("the replay dropped 10 of 400 IMU lines because the recorder did not")
    assert "952000 bit/s at 20x" in host and "give a lower --speed" in host
    emu.dropped, emu.dropped_wire = 5, 0  # the host alone: no baud advice
    (only,) = replay_drop_warnings(replay, "imu", 400, 115200, 4800)
    assert "because the recorder did not read them in time" in only and "--imu-baud" not in only
