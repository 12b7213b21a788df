"""The emulators the driver tests rely on: the VN-100's answers, ports, and a sensor's limits."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from drivers.emulator import LineEmulator, PtyPort, Vn100Model, crlf, script_at_rate
from gnss_ins.io.lines import with_checksum

ERR = {code: with_checksum(f"VNERR,{code:02X}") + "\r\n" for code in (3, 4, 5, 6, 7, 8, 12)}


def answer(model: Vn100Model, body: str, checksum: bool = True) -> list[str]:
    line = with_checksum(body) if checksum else f"${body}*XX"
    return [r.decode() for r in model.handle(line.encode())]


@pytest.mark.parametrize(
    ("body", "reply"),
    [
        ("VNWRG,07,20", with_checksum("VNWRG,07,20") + "\r\n"),
        ("VNWRG,06,0", with_checksum("VNWRG,06,0") + "\r\n"),
        ("VNWRG,05,921600", with_checksum("VNWRG,05,921600") + "\r\n"),
        ("VNWRG,07,20,1", with_checksum("VNWRG,07,20") + "\r\n"),  # optional serial port
        ("VNRRG,07", with_checksum("VNRRG,07,40") + "\r\n"),
        ("VNRRG,05", with_checksum("VNRRG,05,115200") + "\r\n"),
        ("VNWRG,07,30", ERR[7]),  # not an offered rate
        ("VNWRG,07,200", ERR[12]),  # 200 Hz of $VNYMR does not fit 115200 baud
        ("VNWRG,06,8", ERR[7]),  # output types other than 0 and 14 are not emulated
        ("VNWRG,05,1234", ERR[7]),
        ("VNWRG,07,x", ERR[7]),
        ("VNWRG,xx,1", ERR[7]),
        ("VNWRG,99,1", ERR[8]),
        ("VNWRG", ERR[5]),
        ("VNWRG,07", ERR[5]),
        ("VNWRG,07,20,1,2", ERR[6]),
        ("VNRRG,07,1", ERR[6]),
        ("VNXYZ,07", ERR[4]),
    ],
)
def test_model_answers_as_the_manual_says(body: str, reply: str) -> None:
    assert answer(Vn100Model(), body) == [reply]


def test_model_checks_checksums_unless_xx() -> None:
    model = Vn100Model()
    assert [r.decode() for r in model.handle(b"$VNWRG,07,20*00")] == [ERR[3]]
    assert answer(model, "VNWRG,07,20", checksum=False) == [with_checksum("VNWRG,07,20") + "\r\n"]
    assert model.adof_hz == 20.0 and model.rate_hz == 20.0
    assert [r.decode() for r in model.handle(b"garbage")] == [ERR[4]]
    assert model.commands[-1] == "garbage"


def test_model_overrides() -> None:
    model = Vn100Model(overrides={7: "silent", 6: "garbled", 5: "wrong_value"})
    assert model.handle(with_checksum("VNWRG,07,20").encode()) == []
    garbled = model.handle(with_checksum("VNWRG,06,14").encode())[0].decode()
    assert garbled.startswith("$VNWRG,06,14*") and garbled != with_checksum("VNWRG,06,14") + "\r\n"
    wrong = model.handle(with_checksum("VNWRG,05,9600").encode())[0].decode()
    assert wrong == with_checksum("VNWRG,05,0") + "\r\n"
    model.ador = 0
    assert model.rate_hz == 0.0


def test_port_unplug_and_replug_under_the_same_link(tmp_path: Path) -> None:
    link = tmp_path / "ttyUSB0"
    port = PtyPort(link)
    first = port.slave_name
    assert Path(port.path).resolve() == Path(first) and port.plugged
    os.write(port.master_fd, b"abc")
    deadline = time.monotonic() + 10.0  # the kernel hands the bytes over asynchronously
    while port.unread_bytes() != 3 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert port.unread_bytes() == 3
    port.unplug()
    assert not link.exists() and not port.plugged and port.unread_bytes() == 0
    port.replug()
    assert link.resolve() == Path(port.slave_name) and port.generation == 1
    port.close()
    with pytest.raises(ValueError, match=r"replug needs a link path"):
        PtyPort().replug()


def test_lines_faster_than_the_wire_are_dropped_and_counted(tmp_path: Path) -> None:
    line = "$VNYMR," + "0" * 112  # 121 bytes with CRLF: 12.1 ms on the wire at 100 kbaud
    items = script_at_rate([line] * 40, 1000.0)  # but one due every 1 ms
    emu = LineEmulator(PtyPort(), items, baud=100_000, buffer_bytes=600)
    emu.start()
    try:
        assert emu.script_done.wait(10.0)
    finally:
        emu.stop()
        emu.join(5.0)
        emu.port.close()
    # The 600-byte output buffer holds about four waiting lines: most are dropped, and
    # every line is either sent or counted.
    assert emu.dropped_wire > 0 and len(emu.sent) + emu.dropped == 40


def test_script_items_are_written_exactly(tmp_path: Path) -> None:
    port = PtyPort()
    emu = LineEmulator(port, [(0.0, b"$VNY"), (0.0, b"MR\r\n")])
    emu.start()
    try:
        assert emu.script_done.wait(10.0)
        deadline = time.monotonic() + 10.0
        got = b""
        while len(got) < 8 and time.monotonic() < deadline:
            fd = os.open(port.slave_name, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
            try:
                got += os.read(fd, 100)
            except BlockingIOError:
                time.sleep(0.01)
            finally:
                os.close(fd)
        assert got == b"$VNYMR\r\n"
    finally:
        emu.stop()
        emu.join(5.0)
        port.close()
    assert crlf("x") == b"x\r\n" and crlf(b"x\r\n") == b"x\r\n"
