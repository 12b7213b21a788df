"""The raw-line parsers: every wrapping in the recordings, checksums, and bad device data."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gnss_ins.io.lines import (
    LineStatus,
    format_gga,
    format_vnymr,
    parse_gga,
    parse_vnymr,
    split_sentence,
    unwrap_raw,
    vn_crc16,
    xor_checksum,
)

# Real lines from the recordings (freecode23 circles, olive326, muhammadrafikh).
VN = "$VNYMR,-015.739,+000.672,-003.275,+00.3535,+00.1071,-00.1040,+00.107,+00.545,-09.926,+00.000383,+00.000857,+00.000568*6A"  # noqa: E501
GGA = "$GPGGA,220932.00,4220.23175,N,07105.38033,W,2,11,0.96,9.1,M,-33.2,M,,0000*63"


@pytest.mark.parametrize(
    "wrapped",
    [VN, VN + "\r\n", f"b'{VN}\\r\\n'", f"  {VN}  ", str(VN.split("*")[0].split(",")) + ""],
)
def test_unwrap_every_shape(wrapped: str) -> None:
    text = unwrap_raw(wrapped)
    expect = VN if "*" in wrapped else VN.split("*")[0]
    assert text == expect


def test_vnymr_real_line() -> None:
    line, status = parse_vnymr(VN)
    assert status is LineStatus.OK
    assert line is not None
    assert line.yaw_deg == -15.739
    assert line.mag_gauss == (0.3535, 0.1071, -0.104)
    assert line.accel_mps2 == (0.107, 0.545, -9.926)
    assert line.gyro_radps == (0.000383, 0.000857, 0.000568)


def test_vnymr_statuses() -> None:
    assert parse_vnymr(VN[:-2] + "6B")[1] is LineStatus.BAD_CHECKSUM
    assert parse_vnymr(VN.split("*")[0])[1] is LineStatus.NO_CHECKSUM
    assert parse_vnymr(VN.split("*")[0] + "*XX")[1] is LineStatus.NO_CHECKSUM
    assert parse_vnymr("")[1] is LineStatus.EMPTY
    assert parse_vnymr("}" + VN)[1] is LineStatus.MALFORMED  # garbage prefix (qian-wil)
    assert parse_vnymr(VN[:40])[1] is LineStatus.MALFORMED  # truncated, no '*'... too short
    assert parse_vnymr(GGA)[1] is LineStatus.WRONG_TYPE
    assert parse_vnymr(b"\xff\xfe$VNYMR")[1] is LineStatus.MALFORMED
    assert parse_vnymr("$VNYMR,a,b,c,d,e,f,g,h,i,j,k,l")[1] is LineStatus.MALFORMED


def test_checksums() -> None:
    assert (
        xor_checksum(
            "VNYMR,-015.739,+000.672,-003.275,+00.3535,+00.1071,-00.1040,"
            "+00.107,+00.545,-09.926,+00.000383,+00.000857,+00.000568"
        )
        == 0x6A
    )
    # The VN-100 manual's CRC example: $VNRRG,11*73 / CRC-16 of "VNRRG,11".
    body = "VNRRG,11"
    _, status = split_sentence(f"${body}*{vn_crc16(body):04X}")
    assert status is LineStatus.OK
    _, status = split_sentence(f"${body}*{vn_crc16(body) ^ 1:04X}")
    assert status is LineStatus.BAD_CHECKSUM


def test_gga_real_line() -> None:
    gga, status = parse_gga(GGA)
    assert status is LineStatus.OK and gga is not None
    assert gga.lat_deg == pytest.approx(42 + 20.23175 / 60, abs=1e-12)
    assert gga.lon_deg == pytest.approx(-(71 + 5.38033 / 60), abs=1e-12)
    assert (gga.fix_quality, gga.num_sats, gga.hdop, gga.alt_m) == (2, 11, 0.96, 9.1)
    assert gga.utc_s_of_day == pytest.approx(22 * 3600 + 9 * 60 + 32)
    assert gga.geoid_sep_m == -33.2


def test_gga_no_fix_has_nan_position() -> None:
    body = "GPGGA,120000.000,,,,,0,00,,,M,,M,,"
    gga, status = parse_gga(f"${body}*{xor_checksum(body):02X}")
    assert status is LineStatus.OK and gga is not None
    assert math.isnan(gga.lat_deg) and gga.fix_quality == 0


def test_gga_malformed() -> None:
    assert parse_gga("$GPGGA,1,2*00")[1] is LineStatus.MALFORMED
    bad = "GPGGA,220932.00,42x0.23175,N,07105.38033,W,2,11,0.96,9.1,M,-33.2,M,,0000"
    assert parse_gga(f"${bad}*{xor_checksum(bad):02X}")[1] is LineStatus.MALFORMED
    assert parse_gga(VN)[1] is LineStatus.WRONG_TYPE


@given(
    st.floats(-180, 180),
    st.floats(-90, 90),
    st.floats(-180, 180),
    st.tuples(*[st.floats(-2, 2)] * 3),
    st.tuples(*[st.floats(-99, 99)] * 3),
    st.tuples(*[st.floats(-9, 9)] * 3),
)
def test_vnymr_format_parse_round_trip(
    y: float,
    p: float,
    r: float,
    mag: tuple[float, float, float],
    acc: tuple[float, float, float],
    gyr: tuple[float, float, float],
) -> None:
    line, status = parse_vnymr(format_vnymr((y, p, r), mag, acc, gyr))
    assert status is LineStatus.OK and line is not None
    assert line.yaw_deg == pytest.approx(y, abs=5e-4)
    assert line.mag_gauss == pytest.approx(mag, abs=5e-5)
    assert line.accel_mps2 == pytest.approx(acc, abs=5e-4)
    assert line.gyro_radps == pytest.approx(gyr, abs=5e-7)


@given(st.floats(-89.9, 89.9), st.floats(-179.9, 179.9), st.floats(0, 86399))
def test_gga_format_parse_round_trip(lat: float, lon: float, t: float) -> None:
    gga, status = parse_gga(format_gga(t, lat, lon, 1, 8, 1.1, 12.3, minute_decimals=7))
    assert status is LineStatus.OK and gga is not None
    assert gga.lat_deg == pytest.approx(lat, abs=1e-8)
    assert gga.lon_deg == pytest.approx(lon, abs=1e-8)
