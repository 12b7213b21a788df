"""The recorder through real pseudo-terminals: every valid line once, in order, bad ones counted.

The emulators write real lines (``real_lines``) at the sensors' rates; the recorder opens
the ports with pyserial for real. Tests wait for events and for the host to have read every
byte, never for a time, and count lines exactly.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from rosbags.highlevel import AnyReader

from drivers.emulator import LineEmulator, PtyPort, Vn100Model, crlf, script_at_rate
from drivers.recorder import RecordOptions, record
from drivers.vn100 import Vn100Config
from gnss_ins.errors import DriverError, InputError, OutputError
from gnss_ins.io.lines import with_checksum
from gnss_ins.io.load import load_recording
from gnss_ins.io.writer import GPS_TIME_TOPIC, GPS_VEL_TOPIC
from tests.drivers.conftest import Harness, RealLines, burst

MakeHarness = Callable[[RecordOptions], Harness]


def read_topics(path: Path) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    with AnyReader([path]) as reader:
        for conn, _, data in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(data, conn.msgtype))
    return out


def raw(topics: dict[str, list[Any]], role: str) -> list[str]:
    return [m.line for m in topics.get(f"/{role}/raw", [])]


def emulator(
    made: list[LineEmulator],
    tmp_path: Path,
    name: str,
    script: list[tuple[float, bytes]],
    baud: int,
) -> LineEmulator:
    emu = LineEmulator(PtyPort(tmp_path / name), script, baud=baud, autostart=False)
    emu.start()
    made.append(emu)
    return emu


def test_every_valid_line_once_in_order_and_bad_lines_counted_exactly(
    tmp_path: Path,
    real_lines: RealLines,
    harness: MakeHarness,
    emulators: list[LineEmulator],
) -> None:
    vn = list(real_lines.vnymr[:120])  # 3 s at 40 Hz
    bad_cs = vn[7][:-2] + ("00" if vn[7][-2:] != "00" else "01")
    imu_items: list[bytes] = [b"0.000857,+00.000568*6A\r\n"]  # joined mid-line
    imu_valid: list[str] = []
    for k, line in enumerate(vn):
        if k == 10:
            imu_items.append(crlf(bad_cs))
        elif k == 20:
            imu_items.append(b"$VNYMR,-015.739,+000.6")  # cut: the next line follows at once
        elif k == 30:
            imu_items.append(b"\x00\xff\xfe\x81\x90\x1b[2J\r\n")
        elif k == 40:
            imu_items.append(crlf(line.split("*")[0]))  # no checksum
        elif k == 50:
            imu_items.append(crlf(with_checksum("VNYMR,+001.0,+002.0")))  # too few fields
        elif k == 60:
            imu_items.append(crlf("$VNYMR," + "1" * 600))  # over-long
        elif k == 70:
            imu_items.append(crlf(with_checksum("VNQMR,+0.1,+0.2,+0.3,+0.9")))  # other type
        imu_items.append(crlf(line))
        imu_valid.append(line)
    imu_script = [(k / 40.0, item) for k, item in enumerate(imu_items)]

    gps_items: list[bytes] = [b"4.000,4220.2261,N\r\n"]  # joined mid-sentence
    gps_valid: list[str] = []
    for k, gga in enumerate(real_lines.gga[:3]):
        sentences = burst(gga)
        if k == 1:
            no_fix = with_checksum("GPGGA,175944.500,,,,,0,00,,,M,,M,,")
            gsv = with_checksum("GPGSV,1,1,02,02,45,123,40,05,30,045,35")
            rmc_v = with_checksum("GPRMC,175944.500,V,,,,,,,240324,,,N")
            sentences += [no_fix, gsv, rmc_v]
            gps_items.append(crlf(gga[:-2] + "00"))  # bad checksum
            gps_items.append(b"\xfe\xff\x00\r\n")
        gps_items += [crlf(s) for s in sentences]
        gps_valid += sentences
    gps_script = [(0.2 + 1.0 * (k // 6), item) for k, item in enumerate(gps_items)]

    ei = emulator(emulators, tmp_path, "imu", imu_script, 115200)
    eg = emulator(emulators, tmp_path, "gps", gps_script, 4800)
    out = tmp_path / "drive.bag"
    h = harness(RecordOptions(out, imu_port=ei.port.path, gps_port=eg.port.path))
    h.wait_event("recording")
    ei.begin()
    eg.begin()
    h.wait_drained(imu=[ei], gps=[eg])
    summary = h.finish()

    assert ei.dropped == eg.dropped == 0  # the emulators' own check: the host kept up
    topics = read_topics(out)
    assert raw(topics, "imu") == imu_valid
    assert raw(topics, "gps") == gps_valid
    assert len(topics["/imu/data"]) == len(topics["/imu/mag"]) == len(imu_valid)
    assert len(topics["/gps/fix"]) == 3  # the no-fix GGA is raw only
    assert len(topics[GPS_VEL_TOPIC]) == len(topics[GPS_TIME_TOPIC]) == 3

    imu, gps = summary.stream("imu"), summary.stream("gps")
    assert imu is not None and gps is not None
    assert imu.dropped == {
        "partial_first_line": 1,
        "bad_checksum": 1,
        "truncated": 1,
        "binary": 1,
        "no_checksum": 1,
        "malformed": 1,
        "overlong": 1,
        "other_type": 1,
    }
    assert imu.other_vn_types == {"VNQMR": 1}
    assert gps.dropped == {
        "partial_first_line": 1,
        "bad_checksum": 1,
        "binary": 1,
        "no_fix": 1,
        "rmc_not_valid": 1,
    }
    assert gps.sentences == {"GGA": 4, "GSA": 3, "GSV": 1, "RMC": 4}
    assert (imu.samples, imu.raw_lines, gps.samples, gps.raw_lines) == (120, 120, 3, 12)
    assert imu.outages == gps.outages == []
    assert summary.path == out and summary.stop_reason == "stop requested"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no staging

    # The project's reader reads it back with the standard topics and the raw lines.
    back = load_recording([out])
    assert back.imu is not None and back.gnss is not None and back.mag is not None
    assert list(back.imu.raw) == imu_valid
    with_fix = [g for g in gps_valid if g.startswith("$GPGGA") and ",,,,,0," not in g]
    assert list(back.gnss.raw) == with_fix and len(with_fix) == 3
    report = back.report.stream("imu")
    assert report is not None and report.counts == {"raw_ok": 120}
    gps_report = back.report.stream("gps")
    assert gps_report is not None and gps_report.counts == {"raw_ok": 3}
    for s in back.report.streams:
        assert all(d.value != "receive" for d in s.decisions if d.name == "time_base")


def test_lost_device_keeps_the_bag_complete_and_the_other_stream_going(
    tmp_path: Path, real_lines: RealLines, harness: MakeHarness, emulators: list[LineEmulator]
) -> None:
    first = real_lines.vnymr[:40]
    ei = emulator(emulators, tmp_path, "imu", script_at_rate(first, 40.0), 115200)
    gps_lines = [s for g in real_lines.gga[:3] for s in burst(g)]
    eg = emulator(emulators, tmp_path, "gps", script_at_rate(gps_lines, 5.0), 4800)
    out = tmp_path / "lost.bag"
    h = harness(
        RecordOptions(out, imu_port=ei.port.path, gps_port=eg.port.path, retry_period_s=0.2)
    )
    h.wait_event("recording")
    ei.begin()
    eg.begin()
    h.wait_drained(imu=[ei])
    ei.unplug()
    lost = h.wait_event("lost", "imu")
    assert lost.message.startswith(f"{ei.port.path} lost (") and "gone" in lost.message
    h.wait_drained(gps=[eg])  # the GPS goes on meanwhile
    summary = h.finish()

    topics = read_topics(out)
    assert raw(topics, "imu") == list(first)  # complete up to the loss
    assert raw(topics, "gps") == gps_lines
    imu = summary.stream("imu")
    assert imu is not None and len(imu.outages) == 1
    assert imu.outages[0].length_s is None and "gone" in imu.outages[0].reason
    assert "cannot open" in imu.last_error  # the retries, still failing at the end
    back = load_recording([out])
    assert back.imu is not None and len(back.imu) == 40


def test_device_back_after_a_loss_is_reconfigured_and_the_outage_reported(
    tmp_path: Path, real_lines: RealLines, harness: MakeHarness, emulators: list[LineEmulator]
) -> None:
    vn = [line.encode() for line in real_lines.vnymr[:3]]
    model = Vn100Model(adof_hz=10.0)
    port = PtyPort(tmp_path / "imu")
    ei = LineEmulator(port, model=model, stream_lines=vn, stream_count=30, autostart=False)
    ei.start()
    emulators.append(ei)
    gps_lines = [s for g in real_lines.gga[:4] for s in burst(g)]
    eg = emulator(emulators, tmp_path, "gps", script_at_rate(gps_lines, 4.0), 4800)
    out = tmp_path / "back.bag"
    h = harness(
        RecordOptions(
            out,
            imu_port=port.path,
            gps_port=eg.port.path,
            imu_config=Vn100Config(rate_hz=40),
            retry_period_s=0.2,
        )
    )
    h.wait_event("recording")
    assert model.commands == ["$VNWRG,06,14*59", "$VNWRG,07,40*59"]
    ei.begin()
    eg.begin()
    h.wait_drained(imu=[ei])
    sent_before = list(ei.sent)
    ei.unplug()
    h.wait_event("lost", "imu")
    ei.stop()
    ei.join(5.0)
    model.adof_hz = 10.0  # a power cycle restored the saved rate
    port.replug()
    again = LineEmulator(port, model=model, stream_lines=vn, stream_count=20, autostart=False)
    again.start()
    emulators.append(again)
    back_event = h.wait_event("back", "imu")
    assert "back after" in back_event.message
    again.begin()
    h.wait_drained(imu=[ei, again], gps=[eg])
    summary = h.finish()

    assert model.commands == ["$VNWRG,06,14*59", "$VNWRG,07,40*59"] * 2  # sent again
    topics = read_topics(out)
    expected = [b.decode().strip() for b in sent_before + again.sent]
    assert raw(topics, "imu") == expected and len(expected) == 50
    assert raw(topics, "gps") == gps_lines
    imu = summary.stream("imu")
    assert imu is not None and len(imu.outages) == 1
    outage = imu.outages[0]
    assert outage.length_s is not None and outage.length_s > 0 and imu.last_error == ""
    assert imu.gap_count == 0  # the step across the outage is the outage, not a gap


def test_duration_stops_the_recording(
    tmp_path: Path, real_lines: RealLines, emulators: list[LineEmulator]
) -> None:
    items = script_at_rate(real_lines.vnymr[:400], 40.0)
    ei = emulator(emulators, tmp_path, "imu", items, 115200)
    out = tmp_path / "short"
    summary = record(
        RecordOptions(out, "mcap", imu_port=ei.port.path, duration_s=0.5),
        threading.Event(),
        on_event=lambda e: ei.begin() if e.kind == "recording" else None,
    )
    assert summary.stop_reason == "duration reached" and summary.path == out
    imu = summary.stream("imu")
    assert imu is not None and 0 < imu.samples < 400
    assert raw(read_topics(out), "imu") == list(real_lines.vnymr[: imu.samples])


def test_existing_output_is_refused_before_the_devices_are_touched(tmp_path: Path) -> None:
    model = Vn100Model()
    emu = LineEmulator(PtyPort(tmp_path / "imu"), model=model, stream_lines=[b"$VNYMR"])
    emu.start()
    try:
        (tmp_path / "x.bag").write_bytes(b"")
        opts = RecordOptions(
            tmp_path / "x.bag", imu_port=emu.port.path, imu_config=Vn100Config(rate_hz=40)
        )
        with pytest.raises(OutputError, match=r"exists already"):
            record(opts, threading.Event())
        assert model.commands == []
    finally:
        emu.stop()
        emu.join(5.0)
        emu.port.close()


def test_a_device_that_fails_at_the_start_leaves_nothing(tmp_path: Path) -> None:
    model = Vn100Model(overrides={7: 12})
    emu = LineEmulator(PtyPort(tmp_path / "imu"), model=model, stream_lines=[b"$VNYMR"])
    emu.start()
    try:
        opts = RecordOptions(
            tmp_path / "x.bag", imu_port=emu.port.path, imu_config=Vn100Config(rate_hz=40)
        )
        with pytest.raises(DriverError, match=r"error 12 \(insufficient baud rate\)"):
            record(opts, threading.Event())
        with pytest.raises(DriverError, match=r"cannot open .*nothing"):
            record(
                RecordOptions(tmp_path / "y.bag", gps_port=str(tmp_path / "nothing")),
                threading.Event(),
            )
    finally:
        emu.stop()
        emu.join(5.0)
        emu.port.close()
    assert list(tmp_path.iterdir()) == []  # no bag, no staging (the link went with the port)


@pytest.mark.parametrize(
    ("opts", "match"),
    [
        ({}, r"nothing to record: give --imu PORT and/or --gps PORT"),
        ({"imu_port": "/dev/x", "gps_port": "/dev/x"}, r"--imu and --gps are the same port"),
    ],
)
def test_bad_port_choices(tmp_path: Path, opts: dict[str, str], match: str) -> None:
    with pytest.raises(InputError, match=match):
        record(RecordOptions(tmp_path / "x.bag", **opts), threading.Event())  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


def test_nothing_received_leaves_no_bag(tmp_path: Path) -> None:
    port = PtyPort(tmp_path / "gps")
    try:
        summary = record(
            RecordOptions(tmp_path / "x.bag", gps_port=port.path, duration_s=0.3), threading.Event()
        )
    finally:
        port.close()
    assert summary.path is None and summary.messages == {}
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_status_and_warning_for_swapped_ports(
    tmp_path: Path, real_lines: RealLines, harness: MakeHarness, emulators: list[LineEmulator]
) -> None:
    # The GNSS port is given the VN-100: the recorder says so, and keeps nothing of it.
    ei = emulator(emulators, tmp_path, "imu", script_at_rate(real_lines.vnymr[:10], 40.0), 115200)
    h = harness(RecordOptions(tmp_path / "s.bag", gps_port=ei.port.path))
    h.wait_event("recording")
    ei.begin()
    h.wait_drained(gps=[ei])
    warning = h.wait_event("warning", "gps")
    summary = h.finish()
    assert "are --imu and --gps swapped?" in warning.message
    gps = summary.stream("gps")
    assert gps is not None and gps.dropped == {"vn100_line": 10} and summary.path is None
    assert h.status is not None and h.status.streams[0].role == "gps"
    assert math.isfinite(h.status.elapsed_s) and h.status.streams[0].samples == 0
    assert list(tmp_path.iterdir()) == [tmp_path / "imu"]  # no bag, no staging


def test_gaps_are_steps_long_against_the_mean_not_bursts() -> None:
    from drivers.recorder import _Stream

    class Dev:
        port = "x"

    st = _Stream("imu", Dev(), gap_factor=2.5)  # type: ignore[arg-type]
    t, ms = 0, 1_000_000
    # Lines read in bursts (1 ms apart, then 3 ms: mean 1.5 ms). A median rule (1 ms) would
    # call every 3 ms step a gap; against the mean (threshold 3.75 ms) none is.
    for _ in range(40):
        for step in (1, 1, 1, 3):
            t += step * ms
            st.sample(t, 0)
    assert st.gap_count == 0
    t += 50 * ms  # a real silence
    st.sample(t, 0)
    t += 2 * ms
    st.sample(t, 0)
    assert st.gap_count == 1 and st.gaps[0].length_s == 0.05
