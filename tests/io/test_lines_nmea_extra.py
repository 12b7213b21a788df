"""RMC and GSA parsers: reference sentences, every malformed branch, and format round trips."""

from __future__ import annotations

import datetime
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gnss_ins.io.lines import (
    KNOTS_TO_MPS,
    LineStatus,
    format_gsa,
    format_rmc,
    parse_gsa,
    parse_rmc,
    utc_ns_from_date_time,
    with_checksum,
)

# The classic reference sentences (Dale DePriest's NMEA notes, reproduced by gpsd's
# "NMEA revealed"); their checksums are the published ones.
RMC = "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A"
GSA = "$GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3,2.1*39"
# A SiRF IV puck's RMC (NMEA 2.3: mode indicator) built by our formatter for Boston.
RMC_BOSTON = format_rmc(64783.0, (2024, 3, 24), 42.3370, -71.0897, 5.0, 87.5, mode="D")


def rmc(body: str) -> str:
    return with_checksum(body)


def test_rmc_reference_sentence() -> None:
    line, status = parse_rmc(RMC)
    assert status is LineStatus.OK and line is not None
    assert line.talker == "GP" and line.valid
    assert line.utc_s_of_day == 12 * 3600 + 35 * 60 + 19
    assert line.lat_deg == pytest.approx(48 + 7.038 / 60, abs=1e-12)
    assert line.lon_deg == pytest.approx(11 + 31.0 / 60, abs=1e-12)
    assert line.speed_mps == pytest.approx(22.4 * 1852 / 3600)
    assert line.course_deg == 84.4
    assert line.date_ymd == (1994, 3, 23)  # two-digit years 80-99 are the 1900s
    assert line.mag_var_deg == -3.1  # west is negative
    assert line.mode == ""


def test_rmc_utc_ns_combines_date_and_time() -> None:
    line, _ = parse_rmc(RMC_BOSTON)
    assert line is not None
    # 2024-03-24 17:59:43 UTC, checked against `date -u -d @1711303183`.
    assert line.utc_ns == 1_711_303_183_000_000_000
    assert line.mode == "D"
    assert line.speed_mps == pytest.approx(5.0, abs=0.01 * KNOTS_TO_MPS)


def test_utc_ns_from_date_time_epoch() -> None:
    assert utc_ns_from_date_time((1970, 1, 1), 0.0) == 0
    assert utc_ns_from_date_time((2000, 1, 1), 0.5) == 946_684_800_500_000_000


def test_rmc_no_fix_has_nan_fields_and_no_time() -> None:
    # What a puck sends before its first fix: status V, empty position, speed and date.
    line, status = parse_rmc(rmc("GPRMC,,V,,,,,,,,,,N"))
    assert status is LineStatus.OK and line is not None
    assert not line.valid and line.mode == "N"
    assert math.isnan(line.lat_deg) and math.isnan(line.speed_mps)
    assert math.isnan(line.course_deg) and line.date_ymd is None and line.utc_ns is None


def test_rmc_nmea_410_nav_status_field() -> None:
    line, status = parse_rmc(
        rmc("GNRMC,001031.00,A,4404.13993,N,12118.86023,W,0.146,,100117,,,A,V")
    )
    assert status is LineStatus.OK and line is not None
    assert line.talker == "GN" and math.isnan(line.course_deg) and line.date_ymd == (2017, 1, 10)


def test_rmc_statuses_passed_through() -> None:
    assert parse_rmc(RMC[:-2] + "6B")[1] is LineStatus.BAD_CHECKSUM
    line, status = parse_rmc(RMC.split("*")[0])
    assert status is LineStatus.NO_CHECKSUM and line is not None
    assert parse_rmc("")[1] is LineStatus.EMPTY
    assert parse_rmc(b"\xff$GPRMC")[1] is LineStatus.MALFORMED
    assert parse_rmc(GSA)[1] is LineStatus.WRONG_TYPE
    assert parse_rmc(rmc("GPRMCX,1"))[1] is LineStatus.WRONG_TYPE


@pytest.mark.parametrize(
    ("body", "why"),
    [
        ("GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1", "11 fields"),
        ("GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W,A,V,X", "15 fields"),
        ("GPRMC,123519,X,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W", "status X"),
        ("GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,Q", "variation Q"),
        ("GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,", "no variation hemi"),
        ("GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,abc,W", "variation abc"),
        ("GPRMC,1235,A,4807.038,N,01131.000,E,022.4,084.4,230394,,", "short time"),
        ("GPRMC,12351x,A,4807.038,N,01131.000,E,022.4,084.4,230394,,", "time not digits"),
        ("GPRMC,123519X5,A,4807.038,N,01131.000,E,022.4,084.4,230394,,", "time separator"),
        ("GPRMC,246000,A,4807.038,N,01131.000,E,022.4,084.4,230394,,", "hour 24"),
        ("GPRMC,126000,A,4807.038,N,01131.000,E,022.4,084.4,230394,,", "minute 60"),
        ("GPRMC,123561,A,4807.038,N,01131.000,E,022.4,084.4,230394,,", "second 61"),
        ("GPRMC,123519,A,48x7.038,N,01131.000,E,022.4,084.4,230394,,", "latitude"),
        ("GPRMC,123519,A,4807.038,X,01131.000,E,022.4,084.4,230394,,", "lat hemisphere"),
        ("GPRMC,123519,A,4807.038,N,0113.1000,E,022.4,084.4,230394,,", "lon digits"),
        ("GPRMC,123519,A,4807.038,N,01131.000,E,fast,084.4,230394,,", "speed text"),
        ("GPRMC,123519,A,4807.038,N,01131.000,E,inf,084.4,230394,,", "speed inf"),
        ("GPRMC,123519,A,4807.038,N,01131.000,E,022.4,nan,230394,,", "course nan"),
        ("GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,23039,,", "5-digit date"),
        ("GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,2303x4,,", "date letters"),
        ("GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,310224,,", "31 February"),
    ],
)
def test_rmc_malformed(body: str, why: str) -> None:
    line, status = parse_rmc(rmc(body))
    assert (line, status) == (None, LineStatus.MALFORMED), why


def test_gsa_reference_sentence() -> None:
    line, status = parse_gsa(GSA)
    assert status is LineStatus.OK and line is not None
    assert (line.talker, line.mode, line.fix_type) == ("GP", "A", 3)
    assert line.prns == (4, 5, 9, 12, 24)
    assert (line.pdop, line.hdop, line.vdop) == (2.5, 1.3, 2.1)
    assert line.system_id == -1


def test_gsa_no_fix_and_nmea_410() -> None:
    line, status = parse_gsa(with_checksum("GPGSA,A,1,,,,,,,,,,,,,,,"))
    assert status is LineStatus.OK and line is not None
    assert line.fix_type == 1 and line.prns == () and math.isnan(line.pdop)
    line, status = parse_gsa(with_checksum("GNGSA,A,3,10,16,18,20,26,27,,,,,,,1.94,1.18,1.54,1"))
    assert status is LineStatus.OK and line is not None
    assert line.talker == "GN" and line.system_id == 1 and len(line.prns) == 6


def test_gsa_statuses_passed_through() -> None:
    assert parse_gsa(GSA[:-2] + "38")[1] is LineStatus.BAD_CHECKSUM
    assert parse_gsa("   ")[1] is LineStatus.EMPTY
    assert parse_gsa("GPGSA,A,3")[1] is LineStatus.MALFORMED  # no '$'
    assert parse_gsa(RMC)[1] is LineStatus.WRONG_TYPE


@pytest.mark.parametrize(
    ("body", "why"),
    [
        ("GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3", "17 fields"),
        ("GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3,2.1,1,9", "20 fields"),
        ("GPGSA,X,3,04,05,,09,12,,,24,,,,,2.5,1.3,2.1", "mode X"),
        ("GPGSA,A,4,04,05,,09,12,,,24,,,,,2.5,1.3,2.1", "fix type 4"),
        ("GPGSA,A,,04,05,,09,12,,,24,,,,,2.5,1.3,2.1", "fix type empty"),
        ("GPGSA,A,3,04,x5,,09,12,,,24,,,,,2.5,1.3,2.1", "prn text"),
        ("GPGSA,A,3,04,00,,09,12,,,24,,,,,2.5,1.3,2.1", "prn zero"),
        ("GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3,inf", "vdop inf"),
        ("GPGSA,A,3,04,05,,09,12,,,24,,,,,2.5,1.3,2.1,G", "system id"),
    ],
)
def test_gsa_malformed(body: str, why: str) -> None:
    line, status = parse_gsa(with_checksum(body))
    assert (line, status) == (None, LineStatus.MALFORMED), why


def test_format_gsa_refuses_more_than_twelve_satellites() -> None:
    with pytest.raises(ValueError, match=r"at most 12 satellites, got 13"):
        format_gsa(3, tuple(range(1, 14)), 1.0, 1.0, 1.0)


def test_format_rmc_course_rounds_into_range() -> None:
    line, _ = parse_rmc(format_rmc(0.0, (2024, 1, 1), 0.5, 0.5, 1.0, 359.999))
    assert line is not None and line.course_deg == 0.0


@given(
    st.floats(-89.9, 89.9),
    st.floats(-179.9, 179.9),
    st.floats(0, 86399),
    st.floats(0, 80),
    st.floats(0, 359.99),
    st.dates(min_value=datetime.date(1980, 1, 1), max_value=datetime.date(2079, 12, 31)),
)
def test_rmc_format_parse_round_trip(
    lat: float, lon: float, t: float, speed: float, course: float, day: datetime.date
) -> None:
    ymd = (day.year, day.month, day.day)
    line, status = parse_rmc(format_rmc(t, ymd, lat, lon, speed, course, minute_decimals=7))
    assert status is LineStatus.OK and line is not None
    assert line.lat_deg == pytest.approx(lat, abs=1e-8)
    assert line.lon_deg == pytest.approx(lon, abs=1e-8)
    assert line.speed_mps == pytest.approx(speed, abs=0.005 * KNOTS_TO_MPS + 1e-9)
    assert line.date_ymd == ymd
    assert line.utc_s_of_day == pytest.approx(t, abs=5e-4)


@given(
    st.integers(1, 3),
    st.lists(st.integers(1, 99), max_size=12),
    st.floats(0.5, 50),
    st.floats(0.5, 50),
    st.floats(0.5, 50),
)
def test_gsa_format_parse_round_trip(
    fix: int, prns: list[int], pdop: float, hdop: float, vdop: float
) -> None:
    line, status = parse_gsa(format_gsa(fix, tuple(prns), pdop, hdop, vdop))
    assert status is LineStatus.OK and line is not None
    assert line.fix_type == fix and line.prns == tuple(prns)
    assert line.hdop == pytest.approx(hdop, abs=0.05 + 1e-9)
