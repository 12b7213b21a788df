"""`gnss-ins record` and `gnss-ins replay` as processes: signals, recovery, replay, errors."""

from __future__ import annotations

import io
import queue
import re
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from drivers.cli import _StatusLine
from drivers.emulator import LineEmulator, PtyPort, Vn100Model, script_at_rate
from drivers.recorder import RecordOptions
from gnss_ins.cli import main
from gnss_ins.io.sample import make_sample_recording
from gnss_ins.io.writer import write_bag
from tests.drivers.conftest import WAIT_S, RealLines, burst
from tests.drivers.test_recorder import MakeHarness, raw, read_topics

STATUS_IMU = re.compile(r"IMU\s+[\d.]+ Hz (\d+)")


class Proc:
    """A ``gnss-ins`` subprocess whose stderr lines are collected as they come."""

    def __init__(self, *args: str) -> None:
        self.p = subprocess.Popen(
            [sys.executable, "-m", "gnss_ins.cli", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.err: list[str] = []
        self.out: list[str] = []
        self.pumps = [
            threading.Thread(target=self._pump, daemon=True),
            threading.Thread(target=self._pump_out, daemon=True),
        ]
        for t in self.pumps:
            t.start()

    def _pump(self) -> None:
        assert self.p.stderr is not None
        for line in self.p.stderr:
            self.lines.put(line)

    def _pump_out(self) -> None:
        assert self.p.stdout is not None
        self.out.extend(self.p.stdout)

    def wait_line(self, pattern: str) -> re.Match[str]:
        while True:
            try:
                line = self.lines.get(timeout=WAIT_S)
            except queue.Empty:
                self.p.kill()
                raise AssertionError(f"no stderr line matching {pattern!r}: {self.err}") from None
            self.err.append(line)
            if m := re.search(pattern, line):
                return m

    def finish(self) -> tuple[int, str]:
        """Wait for the exit; stdout whole (stderr lines stay readable by wait_line)."""
        self.p.wait(timeout=WAIT_S)
        for t in self.pumps:
            t.join(WAIT_S)
        return self.p.returncode, "".join(self.out)


@pytest.fixture
def streaming(
    tmp_path: Path, real_lines: RealLines
) -> Iterator[tuple[LineEmulator, LineEmulator, list[str]]]:
    """A VN-100 streaming real lines at 40 Hz until stopped, and a puck at 2 bursts/s."""
    vn = [line.encode() for line in real_lines.vnymr[:200]]
    ei = LineEmulator(
        PtyPort(tmp_path / "imu"), model=Vn100Model(), stream_lines=vn, autostart=False
    )
    gps_lines = [s for g in real_lines.gga[:4] for s in burst(g)]
    eg = LineEmulator(
        PtyPort(tmp_path / "gps"), script_at_rate(gps_lines, 6.0), baud=4800, autostart=False
    )
    for e in (ei, eg):
        e.start()
    yield ei, eg, gps_lines
    for e in (ei, eg):
        e.stop()
        e.join(5.0)
        e.port.close()


def start_recording(ei: LineEmulator, eg: LineEmulator, out: Path, *extra: str) -> tuple[Proc, int]:
    proc = Proc(
        "record",
        "--imu",
        ei.port.path,
        "--gps",
        eg.port.path,
        "-o",
        str(out),
        "--status",
        "on",
        *extra,
    )
    proc.wait_line(r"gnss-ins record: recording IMU .* Ctrl-C to stop")
    ei.begin()
    eg.begin()
    while True:  # until the status shows a second of IMU data
        seen = int(proc.wait_line(STATUS_IMU.pattern).group(1))
        if seen >= 40:
            return proc, seen


def sent_lines(emu: LineEmulator) -> list[str]:
    return [b.decode().strip() for b in emu.sent]


@pytest.mark.parametrize(
    ("sig", "fmt", "name"),
    [("SIGINT", "ros1", "d.bag"), ("SIGTERM", "mcap", "d"), ("SIGHUP", "sqlite3", "h")],
)
def test_a_signal_closes_a_complete_bag(
    tmp_path: Path,
    streaming: tuple[LineEmulator, LineEmulator, list[str]],
    sig: str,
    fmt: str,
    name: str,
) -> None:
    ei, eg, gps_lines = streaming
    out = tmp_path / name
    proc, seen = start_recording(ei, eg, out, "--format", fmt)
    proc.p.send_signal(getattr(signal, sig))
    code, stdout = proc.finish()
    assert code == 0, proc.err
    topics = read_topics(out)
    imu = raw(topics, "imu")
    # Every line read before the signal is in the bag, in order, once: a prefix of what
    # the sensor sent (it kept sending after the signal).
    assert len(imu) >= seen and imu == sent_lines(ei)[: len(imu)]
    gps = raw(topics, "gps")
    assert gps == gps_lines[: len(gps)]
    assert re.search(rf"imu {re.escape(ei.port.path)}: {len(imu)} samples", stdout)
    assert f"wrote {out} ({fmt})" in stdout


def test_a_killed_recording_is_recovered_from_its_journal(
    tmp_path: Path, streaming: tuple[LineEmulator, LineEmulator, list[str]]
) -> None:
    ei, eg, gps_lines = streaming
    out = tmp_path / "k.bag"
    proc, seen = start_recording(ei, eg, out)
    proc.p.kill()
    proc.finish()
    assert not out.exists()  # never a half-written bag at the target
    (partial,) = tmp_path.glob(".k.bag.*.partial")
    recovered = tmp_path / "recovered.bag"
    assert main(["record", "--recover", str(partial), "-o", str(recovered)]) == 0
    topics = read_topics(recovered)
    imu = raw(topics, "imu")
    assert len(imu) >= seen and imu == sent_lines(ei)[: len(imu)]
    assert raw(topics, "gps") == gps_lines[: len(raw(topics, "gps"))]
    assert len(topics["/imu/data"]) == len(imu)


def test_recover_needs_a_journal(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["record", "--recover", str(tmp_path), "-o", str(tmp_path / "r.bag")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no lines.journal in it" in err


@pytest.fixture(scope="module")
def sample_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str], list[str]]:
    rec = make_sample_recording(3.0, seed=4)
    path = tmp_path_factory.mktemp("sample") / "sample.bag"
    write_bag(rec, path)
    assert rec.imu is not None and rec.gnss is not None
    return path, list(rec.imu.raw), list(rec.gnss.raw)


def test_record_replay_records_every_line_of_a_recording(
    tmp_path: Path, sample_bag: tuple[Path, list[str], list[str]]
) -> None:
    path, imu_lines, gps_lines = sample_bag
    out = tmp_path / "again.bag"
    proc = Proc("record", "--replay", str(path), "-o", str(out), "--speed", "3")
    code, stdout = proc.finish()
    assert code == 0, stdout
    topics = read_topics(out)
    assert raw(topics, "imu") == imu_lines and raw(topics, "gps") == gps_lines
    assert "stop requested" in stdout and "dropped: none" in stdout


def test_replay_command_feeds_a_recorder(
    tmp_path: Path, sample_bag: tuple[Path, list[str], list[str]], harness: MakeHarness
) -> None:
    path, imu_lines, gps_lines = sample_bag
    links = tmp_path / "imu", tmp_path / "gps"
    proc = Proc(
        "replay",
        str(path),
        "--imu-link",
        str(links[0]),
        "--gps-link",
        str(links[1]),
        "--speed",
        "3",
    )
    proc.wait_line(r"waiting for a program to open every port")
    out = tmp_path / "fed.bag"
    h = harness(RecordOptions(out, imu_port=str(links[0]), gps_port=str(links[1])))
    h.wait_event("recording")
    code, stdout = proc.finish()  # the replay ends once the recorder has read everything
    assert code == 0 and f"imu: {links[0]}" in stdout
    h.wait_samples(imu=len(imu_lines), gps=len(gps_lines))
    h.finish()
    topics = read_topics(out)
    assert raw(topics, "imu") == imu_lines and raw(topics, "gps") == gps_lines
    assert not links[0].exists()  # the replay removed its links


def one_error_line(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    assert main(list(args)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("gnss-ins: error: "), err
    return err


def test_cli_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    existing = tmp_path / "x.bag"
    existing.write_bytes(b"")
    err = one_error_line(capsys, "record", "--imu", "/dev/null", "-o", str(existing))
    assert "exists already" in err
    err = one_error_line(capsys, "record", "-o", str(tmp_path / "y.bag"))
    assert "exactly one of these" in err
    err = one_error_line(
        capsys, "record", "--imu", "a", "--replay", "b", "-o", str(tmp_path / "y.bag")
    )
    assert "exactly one of these" in err
    err = one_error_line(
        capsys, "record", "--imu", str(tmp_path / "ttyUSB7"), "-o", str(tmp_path / "y.bag")
    )
    assert "cannot open" in err and "ttyUSB7" in err
    err = one_error_line(
        capsys, "record", "--imu", "p", "--imu-rate", "30", "-o", str(tmp_path / "y.bag")
    )
    assert "--imu-rate 30: the VN-100 outputs at" in err
    err = one_error_line(
        capsys, "record", "--replay", "b.bag", "--imu-rate", "40", "-o", str(tmp_path / "y.bag")
    )
    assert "a replay does not answer commands" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.bag"]


def test_nothing_received_prints_the_summary_and_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    port = PtyPort(tmp_path / "gps")
    try:
        code = main(
            ["record", "--gps", port.path, "-o", str(tmp_path / "n.bag"), "--duration", "0.3"]
        )
    finally:
        port.close()
    out, err = capsys.readouterr()
    assert code == 2 and "no bag written" in out and "no valid line was recorded" in err


class FakeTty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_status_line_redraws_in_place_on_a_terminal() -> None:
    tty = FakeTty()
    s = _StatusLine(tty, "auto")
    s.show("one")
    s.show("two")
    s.message("event")
    assert tty.getvalue() == "\rone\x1b[K\rtwo\x1b[K\r\x1b[Kevent\n"
    plain = io.StringIO()
    _StatusLine(plain, "auto").show("hidden")  # not a terminal, not asked: nothing
    assert plain.getvalue() == ""


def test_status_and_summary_text() -> None:
    from drivers.recorder import (
        Gap,
        Outage,
        RecorderStatus,
        RecordSummary,
        StreamStatus,
        StreamSummary,
        format_status,
        format_summary,
    )

    status = RecorderStatus(
        83.0,
        (
            StreamStatus("imu", True, 3320, 40.0, 2, 0, None),
            StreamStatus(
                "gps", True, 83, 1.0, 0, 1, None, fix_quality=0, num_sats=3, hdop=float("nan")
            ),
        ),
    )
    assert format_status(status) == (
        "00:01:23  IMU  40.0 Hz 3320 | dropped 2 gaps 0  "
        "GPS   1.0 Hz 83 fix none 3 sats | dropped 0 gaps 1"
    )
    lost = RecorderStatus(5.0, (StreamStatus("gps", False, 4, 0.0, 0, 0, 3.4),))
    assert format_status(lost) == "00:00:05  GPS LOST 3 s, retrying | dropped 0 gaps 0"
    imu = StreamSummary(
        "imu",
        "/dev/ttyUSB0",
        40,
        40,
        {"bad_checksum": 1},
        0,
        1,
        [Gap(12.0, 0.3)],
        [Outage(20.0, 1.5, "read failed")],
        1,
        2,
        vn100_replies=["$VNWRG,07,40*59"],
    )
    gps = StreamSummary(
        "gps",
        "/dev/ttyUSB1",
        2,
        6,
        {},
        0,
        0,
        [],
        [Outage(30.0, None, "gone")],
        1,
        2,
        sentences={"GGA": 2},
        fix_quality={1: 1, 2: 1},
        last_error="cannot open",
    )
    text = format_summary(
        RecordSummary(Path("d.bag"), "ros1", 61.0, "stop requested", (imu, gps), {"/imu/raw": 40})
    )
    assert text.splitlines() == [
        "wrote d.bag (ros1): 00:01:01 recorded, stop requested",
        "  imu /dev/ttyUSB0: 40 samples (IMU + magnetometer), 40 raw lines",
        "    dropped: bad_checksum 1",
        "    VN-100 replies: $VNWRG,07,40*59",
        "    gaps: 1 (largest: 0.300 s at 00:00:12)",
        "    device lost at 00:00:20 for 1.5 s: read failed",
        "  gps /dev/ttyUSB1: 2 fixes, 6 raw lines",
        "    dropped: none",
        "    sentences: GGA 2",
        "    fix quality: GPS 1, DGPS 1",
        "    gaps: 0",
        "    device lost at 00:00:30 until the end: gone",
        "    last retry: cannot open",
        "  messages: /imu/raw 40",
    ]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--replay", "b.bag", "--speed", "inf"], "--speed inf: give the time scale"),
        (["--replay", "b.bag", "--speed", "0"], "--speed 0: give the time scale"),
        (["--replay", "b.bag", "--speed", "-5"], "--speed -5: give the time scale"),
        (["--replay", "b.bag", "--speed", "nan"], "--speed nan: give the time scale"),
        (["--replay", "b.bag", "--imu-baud", "123"], "--imu-baud 123: the VN-100 talks at"),
        (["--replay", "b.bag", "--gps-baud", "0"], "--gps-baud 0: a serial GNSS receiver"),
        (["--imu", "p", "--imu-baud", "0"], "--imu-baud 0: the VN-100 talks at 9600, 19200"),
        (["--imu", "p", "--duration", "0"], "--duration 0: give the seconds to record"),
        (["--imu", "p", "--duration", "-1"], "--duration -1: give the seconds to record"),
        (["--imu", "p", "--duration", "inf"], "--duration inf: give the seconds to record"),
        (["--imu", "p", "--imu-rate", "0"], "--imu-rate 0: the VN-100 outputs at 1, 2, 4"),
        (["--imu", "p", "--imu-rate", "300"], "--imu-rate 300: the VN-100 outputs at"),
        (["--imu", "p", "--imu-set-baud", "5"], "--imu-set-baud 5: the VN-100 talks at"),
        (["--gps", "p", "--imu-rate", "40"], "configure the VN-100: give --imu PORT too"),
        (["--gps", "p", "--speed", "2"], "--speed and --msg-dir belong to --replay"),
    ],
)
def test_record_numbers_no_device_or_recording_has_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], expected: str
) -> None:
    """Checked before a file is read or a port opened: b.bag and p do not even exist."""
    err = one_error_line(capsys, "record", *args, "-o", str(tmp_path / "y.bag"))
    assert expected in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--speed", "inf"], "--speed inf: give the time scale"),
        (["--speed", "1e9"], "--speed 1e+09: at most 1000"),
        (["--imu-baud", "0"], "--imu-baud 0: the VN-100 talks at"),
        (["--gps-baud", "12"], "--gps-baud 12: a serial GNSS receiver talks at"),
    ],
)
def test_replay_numbers_are_one_line(
    capsys: pytest.CaptureFixture[str], args: list[str], expected: str
) -> None:
    assert expected in one_error_line(capsys, "replay", "b.bag", *args)


def test_record_replay_counts_the_lines_the_device_dropped(
    tmp_path: Path, sample_bag: tuple[Path, list[str], list[str]]
) -> None:
    """At 9600 baud the 40 Hz $VNYMR lines (48 800 baud) overflow the sensor's buffer."""
    path, imu_lines, gps_lines = sample_bag
    out = tmp_path / "slow.bag"
    proc = Proc("record", "--replay", str(path), "-o", str(out), "--imu-baud", "9600")
    code, stdout = proc.finish()
    assert code == 0, stdout
    imu = raw(read_topics(out), "imu")
    sent = len(imu)
    dropped = len(imu_lines) - sent
    assert 0 < sent < len(imu_lines) // 2
    assert all(line in imu_lines for line in imu)  # a subsequence of the recording's lines
    assert f"dropped by the device: {dropped} lines (its output buffer overflowed)" in stdout
    assert f"imu: {sent} of {len(imu_lines)} lines sent, {dropped} dropped by the device" in (
        stdout
    )
    assert f"gps: {len(gps_lines)} of {len(gps_lines)} lines sent" in stdout
    proc.wait_line(  # (all on the wire at this baud rate; the host keeps up at 1x)
        rf"warning: the replay dropped {dropped} of {len(imu_lines)} IMU lines on the wire: "
        r"they need \d+ baud and --imu-baud is 9600; give --imu-baud 57600"
    )


def _stamps(path: Path) -> dict[str, list[tuple[int, int]]]:
    """Per topic: (bag receive time, header stamp) of every message, ns."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[tuple[int, int]]] = {}
    with AnyReader([path]) as reader:
        for conn, t, data in reader.messages():
            stamp = reader.deserialize(data, conn.msgtype).header.stamp
            out.setdefault(conn.topic, []).append((t, stamp.sec * 10**9 + stamp.nanosec))
    return out


def test_a_faster_replay_keeps_the_recordings_time_stamps(
    tmp_path: Path, sample_bag: tuple[Path, list[str], list[str]]
) -> None:
    """--speed 5 plays in a fifth of the time; the copy's stamps are the recording's own."""
    path, _, _ = sample_bag
    out = tmp_path / "fast.bag"
    code, stdout = Proc("record", "--replay", str(path), "-o", str(out), "--speed", "5").finish()
    assert code == 0, stdout
    original, copy = _stamps(path), _stamps(out)
    assert set(copy) == set(original)
    for topic, stamps in original.items():
        assert copy[topic] == stamps, topic
    assert "replay at 5x: played 0.6 s; the bag keeps the recording's time stamps (3.0 s)" in (
        stdout
    )
    assert "00:00:02 recorded" in stdout  # the stamps' span (2.975 s), not the 0.6 s it took


def test_recover_reports_the_time_the_journal_spans(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], real_lines: RealLines
) -> None:
    staging = tmp_path / "j"
    staging.mkdir()
    t0 = 1_711_300_000_000_000_000
    (staging / "lines.journal").write_text(
        "".join(f"{t0 + k * 25_000_000} imu {x}\n" for k, x in enumerate(real_lines.vnymr[:400]))
    )
    assert main(["record", "--recover", str(staging), "-o", str(tmp_path / "r.bag")]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"wrote {tmp_path / 'r.bag'} (ros1): 00:00:09 recorded, recovered")
    assert "journal: 400 lines recovered\n" in out + "\n"


def test_record_overwrites_only_when_asked(
    tmp_path: Path,
    sample_bag: tuple[Path, list[str], list[str]],
    capsys: pytest.CaptureFixture[str],
) -> None:
    path, imu_lines, _ = sample_bag
    out = tmp_path / "o.bag"
    out.write_bytes(b"old")
    err = one_error_line(capsys, "record", "--replay", str(path), "-o", str(out))
    assert f"{out} exists already; choose another name, or pass --overwrite to replace it" in err
    code, stdout = Proc("record", "--replay", str(path), "-o", str(out), "--overwrite").finish()
    assert code == 0, stdout
    assert raw(read_topics(out), "imu") == imu_lines


def test_replay_on_sigterm_says_what_it_closes(
    tmp_path: Path, sample_bag: tuple[Path, list[str], list[str]]
) -> None:
    """The replay writes no bag: SIGTERM closes its ports, and it says so."""
    path, _, _ = sample_bag
    proc = Proc("replay", str(path), "--imu-link", str(tmp_path / "imu"))
    proc.wait_line(r"waiting for a program to open every port")
    proc.p.send_signal(signal.SIGTERM)
    code, _ = proc.finish()
    proc.wait_line(r"gnss-ins: SIGTERM: stopping, closing the ports$")
    assert code == 0 and not any("bag" in line for line in proc.err)


class BrokenStderr(io.StringIO):
    def write(self, text: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    def isatty(self) -> bool:
        return True


def test_a_closed_stderr_does_not_stop_a_recording() -> None:
    """``record … 2>&1 | head``: the status line goes quiet; the recording goes on."""
    s = _StatusLine(BrokenStderr(), "on")
    s.show("one")  # raises nothing: the status and messages are switched off
    s.message("event")
    s.clear()
    assert not s.enabled


def test_replay_links_never_replace_a_file(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    sample_bag: tuple[Path, list[str], list[str]],
) -> None:
    path, _, _ = sample_bag
    kept = tmp_path / "notes.txt"
    kept.write_text("mine")
    err = one_error_line(capsys, "replay", str(path), "--imu-link", str(kept))
    assert f"--imu-link {kept}: exists already; the replay makes a symlink there" in err
    assert kept.read_text() == "mine"
    err = one_error_line(capsys, "replay", str(path), "--gps-link", str(tmp_path / "no" / "gps"))
    assert f"--gps-link {tmp_path / 'no' / 'gps'}: the folder {tmp_path / 'no'} does not" in err
    mine = tmp_path / "ttyUSB0"
    mine.symlink_to(kept)
    err = one_error_line(capsys, "replay", str(path), "--imu-link", str(mine))
    assert f"a symlink to {kept} is there already" in err and mine.is_symlink()


def test_a_port_that_is_a_file_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a_file = tmp_path / "imu.txt"
    a_file.write_text("x")
    err = one_error_line(capsys, "record", "--imu", str(a_file), "-o", str(tmp_path / "x.bag"))
    assert "it is not a serial port (a file or another kind of device)" in err
