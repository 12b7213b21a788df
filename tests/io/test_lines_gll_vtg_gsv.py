"""GLL, VTG and GSV: parsed from the standard's own examples, round trips, bad fields."""

from __future__ import annotations

import math

import pytest

from gnss_ins.io.lines import (
    KNOTS_TO_MPS,
    LineStatus,
    SatelliteInView,
    format_gll,
    format_gsv,
    format_vtg,
    parse_gll,
    parse_gsv,
    parse_vtg,
    with_checksum,
)


def test_gll_example() -> None:
    """NMEA 0183's example (2.2 layout: the mode field is empty)."""
    gll, status = parse_gll("$GPGLL,4916.45,N,12311.12,W,225444,A,*1D")
    assert status is LineStatus.OK and gll is not None
    assert gll.lat_deg == pytest.approx(49 + 16.45 / 60, abs=1e-12)
    assert gll.lon_deg == pytest.approx(-(123 + 11.12 / 60), abs=1e-12)
    assert gll.utc_s_of_day == 22 * 3600 + 54 * 60 + 44
    assert gll.valid and gll.mode == "" and gll.fix_quality == 1


def test_gll_round_trip_and_modes() -> None:
    line = format_gll(43200.5, 42.337, -71.0897, mode="D")
    gll, status = parse_gll(line)
    assert status is LineStatus.OK and gll is not None
    assert (gll.lat_deg, gll.lon_deg) == (
        pytest.approx(42.337, abs=1e-6),
        pytest.approx(-71.0897, abs=1e-6),
    )
    assert gll.utc_s_of_day == pytest.approx(43200.5) and gll.fix_quality == 2
    not_valid, _ = parse_gll(format_gll(43200.0, 42.3, -71.1, valid=False))
    assert not_valid is not None and not not_valid.valid and not_valid.fix_quality == 0
    estimated, _ = parse_gll(format_gll(43200.0, 42.3, -71.1, mode="E"))
    assert estimated is not None and estimated.fix_quality == 6
    empty, _ = parse_gll(with_checksum("GPGLL,,,,,120000.00,V,N"))
    assert empty is not None and math.isnan(empty.lat_deg) and empty.fix_quality == 0


@pytest.mark.parametrize(
    "body",
    [
        "GPGLL,4916.45,N,12311.12,W",  # no time or status: no validity
        "GPGLL,4916.45,N,12311.12,W,225444,X,A",  # bad status
        "GPGLL,4916.45,N,12311.12,W,225444,A,Q",  # bad mode
        "GPGLL,9516.45,N,12311.12,W,225444,A,A",  # 95°
        "GPGLL,4916.45,N,12311.12,W,256044,A,A",  # 25 h
        "GPGLL,4916.45,X,12311.12,W,225444,A,A",  # hemisphere
    ],
)
def test_bad_gll_is_malformed(body: str) -> None:
    assert parse_gll(with_checksum(body)) == (None, LineStatus.MALFORMED)


def test_vtg_example_and_round_trip() -> None:
    vtg, status = parse_vtg("$GPVTG,054.7,T,034.4,M,005.5,N,010.2,K*48")
    assert status is LineStatus.OK and vtg is not None
    assert vtg.course_deg == 54.7 and vtg.course_magnetic_deg == 34.4
    assert vtg.speed_mps == pytest.approx(10.2 / 3.6) and vtg.valid
    back, _ = parse_vtg(format_vtg(4.2, 87.5))
    assert back is not None and back.speed_mps == pytest.approx(4.2, abs=0.003)
    assert back.course_deg == 87.5 and back.mode == "A"
    knots_only, _ = parse_vtg(with_checksum("GPVTG,10.0,T,,M,2.00,N,,K,A"))
    assert knots_only is not None and knots_only.speed_mps == pytest.approx(2 * KNOTS_TO_MPS)
    invalid, _ = parse_vtg(with_checksum("GPVTG,,T,,M,,N,,K,N"))
    assert invalid is not None and not invalid.valid and math.isnan(invalid.speed_mps)
    for body in (
        "GPVTG,054.7,T,034.4,M,005.5,N",
        "GPVTG,400.0,T,,M,1.0,N,1.8,K,A",
        "GPVTG,1,T,,M,-1,N,,K,A",
    ):
        assert parse_vtg(with_checksum(body)) == (None, LineStatus.MALFORMED), body


def test_gsv_example_and_round_trip() -> None:
    gsv, status = parse_gsv("$GPGSV,3,1,11,03,03,111,00,04,15,270,00,06,01,010,00,13,06,292,00*74")
    assert status is LineStatus.OK and gsv is not None
    assert (gsv.total, gsv.number, gsv.in_view) == (3, 1, 11)
    assert [s.prn for s in gsv.satellites] == [3, 4, 6, 13]
    assert gsv.satellites[1] == SatelliteInView(4, 15.0, 270.0, 0.0)
    sky = [SatelliteInView(p, 10.0 + p, 3.0 * p, 30.0 + p) for p in range(1, 7)]
    sky[5] = SatelliteInView(6, 16.0, 18.0, math.nan)
    lines = format_gsv(sky)
    assert len(lines) == 2
    parts = [parse_gsv(x)[0] for x in lines]
    assert all(p is not None and p.in_view == 6 and p.total == 2 for p in parts)
    got = [s for p in parts if p is not None for s in p.satellites]
    assert [s.prn for s in got] == [1, 2, 3, 4, 5, 6] and math.isnan(got[5].snr_dbhz)
    assert got[0] == SatelliteInView(1, 11.0, 3.0, 31.0)
    assert parse_gsv(with_checksum("GPGSV,1,1,00"))[0] is not None  # nothing in view
    for body in (
        "GPGSV,1,2,04,01,10,100,30",
        "GPGSV,1,1,01,01,10,100",
        "GPGSV,1,1,01,01,95,100,30",
    ):
        assert parse_gsv(with_checksum(body)) == (None, LineStatus.MALFORMED), body


def test_parsers_never_raise_on_mutated_sentences() -> None:
    """Every parser returns a status for any damage (seeded mutations of valid sentences)."""
    import numpy as np

    from drivers.emulator import PuckSecond, puck_lines
    from drivers.nmea_gps import NmeaDecoder
    from gnss_ins.io.lines import parse_gga, parse_gsa, parse_rmc

    good = puck_lines(
        PuckSecond(64783.0, 42.337, -71.0895, speed_mps=3.0, course_deg=10.0),
        ("GGA", "GSA", "GSV", "RMC", "GLL", "VTG"),
    )
    parsers = (parse_gga, parse_gsa, parse_gsv, parse_rmc, parse_gll, parse_vtg)
    rng = np.random.default_rng(5)
    alphabet = "0123456789.,-+*$ABCDEFGHNSWVMKTinfa \x00\xff"
    statuses: set[LineStatus] = set()
    dec = NmeaDecoder()
    for _ in range(3000):
        chars = list(good[int(rng.integers(len(good)))])
        for _ in range(int(rng.integers(1, 4))):
            i = int(rng.integers(len(chars)))
            op = int(rng.integers(3))
            if op == 0:
                chars[i] = alphabet[int(rng.integers(len(alphabet)))]
            elif op == 1:
                del chars[i]
            else:
                chars.insert(i, alphabet[int(rng.integers(len(alphabet)))])
        text = "".join(chars)
        body = text[1:].split("*")[0]
        resummed = [with_checksum(body)] if body.isascii() else []
        for line in (text, *resummed):  # damaged, and damaged with a valid checksum
            for parse in parsers:
                parsed, status = parse(line)
                statuses.add(status)
                assert (parsed is None) or status.usable or status is LineStatus.BAD_CHECKSUM
            dec.decode(0, line.encode("utf-8", errors="replace"))
    assert {LineStatus.OK, LineStatus.MALFORMED, LineStatus.BAD_CHECKSUM} <= statuses
