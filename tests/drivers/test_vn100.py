"""The VN-100 driver: $VNYMR decoding, the $VNWRG exchange, and each answer of the sensor."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from drivers.emulator import LineEmulator, PtyPort, Vn100Model
from drivers.timing import HostClock
from drivers.vn100 import (
    ADOR_VNYMR,
    REG_ADOF,
    REG_ADOR,
    REG_BAUD,
    Vn100,
    Vn100Config,
    VnymrDecoder,
    classify_reply,
    error_text,
    min_baud_for,
    register_command,
)
from gnss_ins.conventions import GAUSS_TO_TESLA, enu_R_flu_from_vn_ypr
from gnss_ins.errors import DriverError
from gnss_ins.io.lines import with_checksum

VN = "$VNYMR,-015.739,+000.672,-003.275,+00.3535,+00.1071,-00.1040,+00.107,+00.545,-09.926,+00.000383,+00.000857,+00.000568*6A"  # noqa: E501
STAMP = 1_711_303_183_227_356_195


def quat_matrix(q: tuple[float, float, float, float]) -> np.ndarray:  # type: ignore[type-arg]
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


# ---------------------------------------------------------------------------------------
# Decoding


def test_decode_real_line_to_flu_tesla_samples() -> None:
    dec = VnymrDecoder()
    out = dec.decode(STAMP, VN.encode())
    assert out is not None
    imu, mag = out
    assert imu.stamp_ns == mag.stamp_ns == STAMP and imu.raw == mag.raw == VN
    assert imu.accel_mps2 == (0.107, -0.545, 9.926)  # FRD -> FLU: y and z change sign
    assert imu.gyro_radps == (0.000383, -0.000857, -0.000568)
    np.testing.assert_allclose(
        mag.field_t, np.array([0.3535, -0.1071, 0.1040]) * GAUSS_TO_TESLA, rtol=1e-15
    )
    assert imu.ypr_deg == (-15.739, 0.672, -3.275)
    np.testing.assert_allclose(
        quat_matrix(imu.enu_q_flu), enu_R_flu_from_vn_ypr(-15.739, 0.672, -3.275), atol=1e-12
    )
    assert dec.samples == 1 and not any(dec.counts.values())


@pytest.mark.parametrize(
    ("line", "kind"),
    [
        (VN[:-2] + "6B", "bad_checksum"),
        (VN.split("*")[0], "no_checksum"),
        (VN.split("*")[0] + "*XX", "no_checksum"),
        (with_checksum("VNYMR,+1,+2,+3"), "malformed"),
        (with_checksum("VNYMR," + ",".join(["x"] * 12)), "malformed"),
        ("$VNYMR,+1*6A*00", "malformed"),
        (with_checksum("VNQMR,+1,+2,+3,+4"), "other_type"),
        (with_checksum("VNERR,0C"), "other_type"),
        (with_checksum("VNYMQ,1")[:-2] + "00", "bad_checksum"),  # a corrupted header
        (
            "$GPGGA,175943.000,4220.2261,N,07105.3687,W,2,05,2.0,10.5,M,-33.8,M,2.0,0000*70",
            "not_vn",
        ),
    ],
)
def test_every_rejected_line_is_counted_by_kind(line: str, kind: str) -> None:
    dec = VnymrDecoder()
    assert dec.decode(STAMP, line.encode()) is None
    assert {k: v for k, v in dec.counts.items() if v} == {kind: 1}


def test_other_types_are_named() -> None:
    dec = VnymrDecoder()
    for _ in range(2):
        dec.decode(STAMP, with_checksum("VNQMR,1").encode())
    assert dec.other_types == {"VNQMR": 2}


# ---------------------------------------------------------------------------------------
# The command exchange, pure parts


def test_register_command_has_a_real_checksum() -> None:
    assert register_command("VNWRG", 7, ("40",)) == b"$VNWRG,07,40*59\r\n"
    assert register_command("VNRRG", 5) == b"$VNRRG,05*76\r\n"


@pytest.mark.parametrize(
    ("line", "values", "kind"),
    [
        (with_checksum("VNWRG,07,40"), ("40",), "ok"),
        (with_checksum("VNWRG,7,40.0"), ("40",), "ok"),  # numbers compare as numbers
        (with_checksum("VNWRG,07,20"), ("40",), "mismatch"),
        (with_checksum("VNWRG,07,40,1"), ("40",), "mismatch"),
        (with_checksum("VNWRG,07,40")[:-2] + "00", ("40",), "garbled"),
        (with_checksum("VNWRG,x7,40"), ("40",), "garbled"),
        (with_checksum("VNERR,0C"), ("40",), "error"),
        (with_checksum("VNERR,0C")[:-2] + "00", ("40",), "garbled"),
        (with_checksum("VNERR,ZZ"), ("40",), "garbled"),
        (with_checksum("VNERR"), ("40",), "garbled"),
    ],
)
def test_classify_reply(line: str, values: tuple[str, ...], kind: str) -> None:
    reply = classify_reply(line.encode(), "VNWRG", 7, values)
    assert reply is not None and reply.kind == kind


def test_classify_reply_ignores_other_lines() -> None:
    assert classify_reply(VN.encode(), "VNWRG", 7, ("40",)) is None
    assert classify_reply(with_checksum("VNWRG,06,14").encode(), "VNWRG", 7, ("40",)) is None
    assert classify_reply(b"garbage", "VNWRG", 7, ("40",)) is None
    reply = classify_reply(with_checksum("VNRRG,05,115200").encode(), "VNRRG", 5, None)
    assert reply is not None and reply.kind == "ok"


def test_error_codes_are_named() -> None:
    assert error_text("0C") == "12 (insufficient baud rate)"
    assert error_text("03") == "3 (invalid checksum)"
    assert error_text("FF") == "255 (error buffer overflow)"
    assert "unknown code" in error_text("42") and "not a number" in error_text("x")


@pytest.mark.parametrize(
    ("config", "baud", "match"),
    [
        (Vn100Config(rate_hz=30), 115200, r"--imu-rate 30: the VN-100 outputs at 1, 2, 4"),
        (Vn100Config(set_baud=1234), 115200, r"--imu-set-baud 1234: the VN-100 talks at 9600"),
        (
            Vn100Config(rate_hz=200),
            115200,
            r"--imu-rate 200 needs at least 244000 baud .* add --imu-set-baud 460800",
        ),
        (Vn100Config(rate_hz=100, set_baud=57600), 921600, r"runs at 57600; add --imu-set-baud"),
    ],
)
def test_config_refuses_what_the_sensor_would(config: Vn100Config, baud: int, match: str) -> None:
    with pytest.raises(DriverError, match=match):
        config.check(baud)


def test_config_accepts_what_the_link_carries() -> None:
    Vn100Config(rate_hz=40).check(115200)
    Vn100Config(rate_hz=200, set_baud=460800).check(115200)
    assert min_baud_for(40) == 48_800


# ---------------------------------------------------------------------------------------
# Against the emulated sensor


@pytest.fixture
def sensor(tmp_path: Path) -> Iterator[Callable[..., tuple[LineEmulator, Vn100Model]]]:
    made: list[LineEmulator] = []

    def make(**model_args: object) -> tuple[LineEmulator, Vn100Model]:
        model = Vn100Model(**model_args)  # type: ignore[arg-type]
        emu = LineEmulator(PtyPort(tmp_path / f"vn{len(made)}"), model=model, stream_lines=[VN])
        emu.start()
        made.append(emu)
        return emu, model

    yield make
    for e in made:
        e.stop()
        e.join(5.0)
        e.port.close()


def open_vn(
    emu: LineEmulator, config: Vn100Config, baud: int = 115200
) -> tuple[Vn100, list[bytes]]:
    dev = Vn100(emu.port.path, HostClock(), baud, config, reply_timeout_s=0.5)
    pending = dev.open()
    return dev, [t.line for t in pending]


def read_lines(dev: Vn100, n: int) -> list[bytes]:
    got: list[bytes] = []
    for _ in range(200):
        got += [t.line for t in dev.read(0.1)]
        if len(got) >= n:
            break
    return got


def test_not_asked_sends_nothing_and_listens(
    sensor: Callable[..., tuple[LineEmulator, Vn100Model]],
) -> None:
    emu, model = sensor()
    dev, pending = open_vn(emu, Vn100Config())
    try:
        assert pending == [] and read_lines(dev, 3)[:3] == [VN.encode()] * 3
    finally:
        dev.close()
    assert model.commands == []


def test_rate_sets_output_type_then_rate(
    sensor: Callable[..., tuple[LineEmulator, Vn100Model]],
) -> None:
    emu, model = sensor(ador=0, adof_hz=10.0)  # output off: nothing streams until configured
    dev, _ = open_vn(emu, Vn100Config(rate_hz=50), baud=115200)
    try:
        assert model.commands == ["$VNWRG,06,14*59", "$VNWRG,07,50*58"]
        assert (model.ador, model.adof_hz) == (ADOR_VNYMR, 50.0)
        assert dev.replies == ["$VNWRG,06,14*59", "$VNWRG,07,50*58"]
        assert read_lines(dev, 5)[:5] == [VN.encode()] * 5
    finally:
        dev.close()


def test_async_lines_during_configuration_are_kept(
    sensor: Callable[..., tuple[LineEmulator, Vn100Model]],
) -> None:
    emu, _ = sensor(adof_hz=200.0, baud=921600)
    dev, pending = open_vn(emu, Vn100Config(rate_hz=40), baud=921600)
    dev.close()
    assert set(pending) <= {VN.encode()}  # replies are not data; async lines are


def test_baud_change_switches_sensor_then_port(
    sensor: Callable[..., tuple[LineEmulator, Vn100Model]],
) -> None:
    emu, model = sensor()
    dev, _ = open_vn(emu, Vn100Config(rate_hz=200, set_baud=460800))
    try:
        assert model.commands[0] == "$VNWRG,05,460800*55"
        assert model.baud == 460800 and dev.link.baud == 460800 and emu.port.host_baud() == 460800
        assert read_lines(dev, 5)[-3:] == [VN.encode()] * 3  # readable at the new baud
    finally:
        dev.close()


def test_sensor_already_at_the_new_baud_is_found_there(
    sensor: Callable[..., tuple[LineEmulator, Vn100Model]],
) -> None:
    emu, model = sensor(baud=460800)  # set by an earlier run; the sensor kept power
    dev, _ = open_vn(emu, Vn100Config(set_baud=460800), baud=115200)
    dev.close()
    assert model.commands == ["$VNRRG,05*76"]  # our 115200-baud tries were noise to it
    assert dev.link.baud == 460800


@pytest.mark.parametrize(
    ("override", "match"),
    [
        (12, r"refused \$VNWRG,07,40\*59 with error 12 \(insufficient baud rate\): the baud rate"),
        (7, r"error 7 \(invalid parameter\): the value is out of range"),
        (9, r"error 9 \(unauthorized access\): the register is read-only"),
        (3, r"error 3 \(invalid checksum\): the command was corrupted"),
        ("wrong_value", r"answered '\$VNWRG,07,0\*.*' to \$VNWRG,07,40\*59: it did not take"),
        ("silent", r"no valid reply to \$VNWRG,07,40\*59 .* \(2 tries; last: no answer\)"),
        ("garbled", r"\(2 tries; last: a garbled answer '\$VNWRG,07,40\*00'\)"),
    ],
)
def test_each_bad_answer_is_an_error_naming_it(
    sensor: Callable[..., tuple[LineEmulator, Vn100Model]], override: object, match: str
) -> None:
    emu, model = sensor(overrides={REG_ADOF: override})
    with pytest.raises(DriverError, match=match):
        open_vn(emu, Vn100Config(rate_hz=40))
    tries = [c for c in model.commands if c.startswith("$VNWRG,07")]
    # Checksum errors, silence and garbled answers are tried twice; the others once.
    assert len(tries) == (2 if override in (3, "silent", "garbled") else 1)


def test_error_on_the_output_type_stops_before_the_rate(
    sensor: Callable[..., tuple[LineEmulator, Vn100Model]],
) -> None:
    emu, model = sensor(overrides={REG_ADOR: 8})
    with pytest.raises(DriverError, match=r"\$VNWRG,06,14.*error 8 \(invalid register\)"):
        open_vn(emu, Vn100Config(rate_hz=40))
    assert not any(c.startswith("$VNWRG,07") for c in model.commands)


def test_baud_change_refused(sensor: Callable[..., tuple[LineEmulator, Vn100Model]]) -> None:
    emu, model = sensor(overrides={REG_BAUD: 7})
    with pytest.raises(DriverError, match=r"\$VNWRG,05,921600.*error 7"):
        open_vn(emu, Vn100Config(set_baud=921600))
    assert model.baud == 115200


def test_missing_port_is_a_driver_error(tmp_path: Path) -> None:
    dev = Vn100(str(tmp_path / "ttyUSB9"), HostClock())
    with pytest.raises(DriverError, match=r"cannot open .*ttyUSB9 at 115200 baud .* dialout"):
        dev.open()


def test_configuration_is_sent_again_on_reopen(
    sensor: Callable[..., tuple[LineEmulator, Vn100Model]],
) -> None:
    emu, model = sensor()
    dev, _ = open_vn(emu, Vn100Config(rate_hz=20))
    dev.close()
    dev.open()
    dev.close()
    assert model.commands == ["$VNWRG,06,14*59", "$VNWRG,07,20*5F"] * 2
    assert math.isclose(model.adof_hz, 20.0)
