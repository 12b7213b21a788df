"""The GNSS driver: GGA/RMC/GSA to fixes and velocities, UTM, and every rejected sentence."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from drivers.nmea_gps import NmeaDecoder, utm_from_latlon, utm_zone
from gnss_ins.io.lines import format_gsa, format_rmc, with_checksum
from tests.drivers.conftest import CIRCLES, DATE, burst

GGA = "$GPGGA,175943.000,4220.2261,N,07105.3687,W,2,05,2.0,10.5,M,-33.8,M,2.0,0000*70"
STAMP = 1_711_303_183_233_301_162
TOL_UTM_M = 1e-3  # pyproj against the `utm` package the lab used: sub-millimetre


def test_gga_gives_a_fix_with_utm() -> None:
    dec = NmeaDecoder()
    r = dec.decode(STAMP, GGA.encode())
    assert r.raw == GGA and r.velocity is None and r.utc_ns is None
    fix = r.fix
    assert fix is not None
    assert fix.lat_deg == pytest.approx(42 + 20.2261 / 60, abs=1e-12)
    assert fix.lon_deg == pytest.approx(-(71 + 5.3687 / 60), abs=1e-12)
    assert (fix.alt_m, fix.geoid_sep_m, fix.fix_quality, fix.num_sats, fix.hdop) == (
        10.5,
        -33.8,
        2,
        5,
        2.0,
    )
    assert math.isnan(fix.pdop) and math.isnan(fix.vdop)
    assert fix.utc_ns is None  # no RMC yet: no date
    assert (fix.utm.zone, fix.utm.band) == (19, "T")
    # The value the lab's own driver stored with this very sentence (freecode23 circles).
    assert fix.utm.easting_m == pytest.approx(327867.0892561815, abs=TOL_UTM_M)
    assert fix.utm.northing_m == pytest.approx(4689319.7179036755, abs=TOL_UTM_M)
    assert dec.fixes == 1 and dec.fix_quality == {2: 1} and dec.sentences == {"GGA": 1}


def test_rmc_gives_date_velocity_and_then_gga_time() -> None:
    dec = NmeaDecoder()
    rmc = format_rmc(64783.0, DATE, 42.337, -71.0895, 5.0, 90.0)
    r = dec.decode(STAMP, rmc.encode())
    assert r.raw == rmc and r.fix is None
    assert r.utc_ns == 1_711_303_183_000_000_000
    v = r.velocity
    assert v is not None
    assert v.speed_mps == pytest.approx(5.0, abs=0.006)
    assert v.east_mps == pytest.approx(v.speed_mps) and abs(v.north_mps) < 1e-12
    fix = dec.decode(STAMP + 1, GGA.encode()).fix
    assert fix is not None and fix.utc_ns == 1_711_303_183_000_000_000


def test_gga_after_midnight_takes_the_next_day() -> None:
    dec = NmeaDecoder()
    dec.decode(STAMP, format_rmc(86399.0, DATE, 42.3, -71.1, 0.0, 0.0).encode())
    gga = with_checksum("GPGGA,000000.500,4220.2261,N,07105.3687,W,1,05,2.0,10.5,M,-33.8,M,,0000")
    fix = dec.decode(STAMP, gga.encode()).fix
    assert fix is not None
    assert fix.utc_ns == 1_711_324_800_500_000_000  # 2024-03-25 00:00:00.5 UTC


def test_gsa_dops_go_to_the_next_fix() -> None:
    dec = NmeaDecoder()
    gsa = format_gsa(3, (2, 5, 12), 3.1, 2.0, 2.6)
    assert dec.decode(STAMP, gsa.encode()).raw == gsa
    fix = dec.decode(STAMP + 1, GGA.encode()).fix
    assert fix is not None and (fix.pdop, fix.vdop) == (3.1, 2.6)
    assert dec.sentences == {"GSA": 1, "GGA": 1}


def test_sentences_we_do_not_parse_are_kept_raw() -> None:
    dec = NmeaDecoder()
    gsv = with_checksum("GPGSV,3,1,12,02,45,123,40,05,30,045,35,12,60,270,42,13,10,300,20")
    sirf = with_checksum("PSRF150,1")
    assert dec.decode(STAMP, gsv.encode()).raw == gsv
    assert dec.decode(STAMP, sirf.encode()).raw == sirf
    assert dec.sentences == {"GSV": 1, "PSRF150": 1}
    assert not any(dec.counts.values())


@pytest.mark.parametrize(
    ("line", "kind", "kept"),
    [
        (GGA[:-2] + "71", "bad_checksum", False),
        (GGA.split("*")[0], "no_checksum", False),
        ("GPGGA,no dollar", "malformed", False),
        (with_checksum("GPGGA,1,2"), "malformed", False),
        (with_checksum("GPRMC,1,2"), "malformed", False),
        (with_checksum("GPGSA,A,9,,,,,,,,,,,,,1,1,1"), "malformed", False),
        (with_checksum("GPGGA,120000.000,,,,,0,00,,,M,,M,,"), "no_fix", True),
        (with_checksum("GPRMC,120000.000,V,,,,,,,240324,,,N"), "rmc_not_valid", True),
        (with_checksum("VNYMR,+1"), "vn100_line", False),
    ],
)
def test_every_rejected_sentence_is_counted(line: str, kind: str, kept: bool) -> None:
    dec = NmeaDecoder()
    r = dec.decode(STAMP, line.encode())
    assert r.fix is None and r.velocity is None and r.utc_ns is None
    assert (r.raw is not None) == kept
    assert {k: v for k, v in dec.counts.items() if v} == {kind: 1}


def test_rmc_without_speed_gives_time_but_no_velocity() -> None:
    dec = NmeaDecoder()
    rmc = with_checksum("GPRMC,175943.000,A,4220.2261,N,07105.3687,W,,,240324,,,A")
    r = dec.decode(STAMP, rmc.encode())
    assert r.velocity is None and r.utc_ns == 1_711_303_183_000_000_000


@pytest.mark.parametrize(
    ("lat", "lon", "zone"),
    [
        (42.337, -71.09, 19),
        (0.0, -180.0, 1),
        (0.0, 179.999, 60),
        (60.0, 5.0, 32),  # Norway
        (60.0, 2.9, 31),
        (78.0, 8.0, 31),  # Svalbard
        (78.0, 10.0, 33),
        (78.0, 25.0, 35),
        (78.0, 40.0, 37),
    ],
)
def test_utm_zone(lat: float, lon: float, zone: int) -> None:
    assert utm_zone(lat, lon) == zone


def test_utm_south_and_bands() -> None:
    p = utm_from_latlon(-33.8688, 151.2093)  # Sydney
    assert (p.zone, p.band) == (56, "H") and 6_000_000 < p.northing_m < 6_300_000
    assert utm_from_latlon(84.0, 0.0).band == "X" and utm_from_latlon(-80.0, 0.0).band == "C"
    with pytest.raises(ValueError, match=r"latitude 85.0 is outside UTM"):
        utm_from_latlon(85.0, 0.0)


def test_utm_matches_the_labs_values_over_a_real_recording(real_dir: Path) -> None:
    dec = NmeaDecoder()
    worst = 0.0
    with AnyReader([real_dir / CIRCLES / "circle_gps.bag"]) as reader:
        for conn, stamp, data in reader.messages():
            msg = reader.deserialize(data, conn.msgtype)
            fix = dec.decode(stamp, msg.gpgga_read.encode()).fix
            assert fix is not None
            assert (fix.utm.zone, fix.utm.band) == (msg.zone, msg.letter)
            worst = max(
                worst,
                abs(fix.utm.easting_m - msg.utm_easting),
                abs(fix.utm.northing_m - msg.utm_northing),
            )
    assert dec.fixes == 147 and worst < TOL_UTM_M


def test_bursts_made_for_the_emulator_are_consistent() -> None:
    dec = NmeaDecoder()
    for line in burst(GGA):
        dec.decode(STAMP, line.encode())
    assert dec.sentences == {"GGA": 1, "GSA": 1, "RMC": 1} and not any(dec.counts.values())


def test_gll_gives_a_2d_fix_where_no_gga_comes() -> None:
    from drivers.emulator import PuckSecond, puck_lines

    dec = NmeaDecoder()
    second = PuckSecond(64783.0, 42.337, -71.0895, speed_mps=5.0, course_deg=90.0)
    results = [dec.decode(STAMP, x.encode()) for x in puck_lines(second, ("GSA", "RMC", "GLL"))]
    fix = results[-1].fix
    assert fix is not None and results[-1].raw is not None and results[-1].raw.startswith("$GPGLL")
    assert fix.lat_deg == pytest.approx(42.337, abs=1e-6) and fix.fix_quality == 1
    assert math.isnan(fix.alt_m) and fix.num_sats == -1 and fix.hdop == 1.2
    assert fix.utc_ns == 1_711_303_183_000_000_000  # the RMC's date
    assert (fix.utm.zone, fix.utm.band) == (19, "T")
    assert dec.fixes == 1 and dec.sentences == {"GSA": 1, "RMC": 1, "GLL": 1}


def test_gll_after_a_gga_makes_no_second_fix() -> None:
    dec = NmeaDecoder()
    assert dec.decode(STAMP, GGA.encode()).fix is not None
    from gnss_ins.io.lines import format_gll

    r = dec.decode(STAMP + 1, format_gll(64783.0, 42.337, -71.0895).encode())
    assert r.fix is None and r.raw is not None and dec.fixes == 1


def test_gll_not_valid_and_without_position_are_counted() -> None:
    from gnss_ins.io.lines import format_gll

    dec = NmeaDecoder()
    assert dec.decode(STAMP, format_gll(1.0, 42.3, -71.1, valid=False).encode()).fix is None
    assert dec.decode(STAMP, with_checksum("GPGLL,,,,,120000.00,A,N").encode()).fix is None
    assert {k: v for k, v in dec.counts.items() if v} == {"gll_not_valid": 1, "no_fix": 1}


def test_vtg_gives_velocity_where_no_rmc_comes() -> None:
    from gnss_ins.io.lines import format_vtg

    dec = NmeaDecoder()
    r = dec.decode(STAMP, format_vtg(5.0, 180.0).encode())
    v = r.velocity
    assert v is not None and v.utc_ns is None
    assert v.north_mps == pytest.approx(-5.0, abs=0.006) and abs(v.east_mps) < 1e-9
    invalid = dec.decode(STAMP, with_checksum("GPVTG,,T,,M,,N,,K,N").encode())
    assert invalid.velocity is None and dec.counts["vtg_not_valid"] == 1
    dec.decode(STAMP, format_rmc(64783.0, DATE, 42.337, -71.0895, 5.0, 90.0).encode())
    assert dec.decode(STAMP, format_vtg(5.0, 90.0).encode()).velocity is None  # RMC gave it


def test_gsv_sets_give_the_sky() -> None:
    from drivers.emulator import PUCK_SKY
    from gnss_ins.io.lines import format_gsv

    dec = NmeaDecoder()
    first, second = format_gsv(PUCK_SKY)
    dec.decode(STAMP, first.encode())
    assert dec.sky == ()  # the set is not complete yet
    dec.decode(STAMP, second.encode())
    assert [s.prn for s in dec.sky] == [2, 5, 12, 13, 15, 29]
    assert dec.sky[2].snr_dbhz == 42.0 and math.isnan(dec.sky[5].snr_dbhz)
    assert dec.sentences == {"GSV": 2} and not any(dec.counts.values())
