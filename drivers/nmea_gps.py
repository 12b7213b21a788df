"""An NMEA 0183 GNSS receiver (BU-353S4 class, SiRF Star IV): sentences to fixes.

The puck streams, once a second at 4800 baud, GGA (the fix), GSA (dilution of precision),
GSV (satellites in view) and RMC (date, speed and course over ground); configured otherwise
(as the course's own report logged the BU-353S4) it sends GLL (position and time) and VTG
(course and speed over ground); see ``../shared/docs/SENSORS.md``. Nothing is sent to it.

:class:`NmeaDecoder` is pure. Each sentence with a valid checksum is kept as a raw line,
whatever its type. From them it makes:

* a :class:`GnssFix` for every GGA with a position: decimal degrees, altitude, fix
  quality, satellites, HDOP, UTM (pyproj), the PDOP/VDOP of the latest GSA (the puck sends
  GSA after the GGA of the same second, so these are usually a second old), and the UTC time
  of the fix once an RMC has given the date;
* a :class:`GnssFix` for every valid GLL with a position **as long as no GGA has come** (a
  puck sending both reports each fix twice): a 2-D fix, its height unknown (``alt_m`` NaN;
  the estimators then take the height of the run's origin for it), the fix quality from
  the GLL mode (A 1, D 2, E 6), HDOP from the latest GSA, satellites unknown (-1);
* a :class:`GnssVelocity` for every valid RMC with speed and course, and for every valid VTG
  as long as no RMC has come (the same velocity twice otherwise);
* from GSV, the satellites in view with their SNR (:attr:`NmeaDecoder.sky`, the latest
  complete set of GSV sentences).

Everything else is counted (:data:`NMEA_KINDS`): bad or absent checksums, unusable fields,
GGA or GLL without a position (``no_fix``), RMC, GLL or VTG flagged not valid
(``rmc_not_valid``, ``gll_not_valid``, ``vtg_not_valid``), and VN-100 lines
(``vn100_line``: are ``--imu`` and ``--gps`` swapped?).
"""

from __future__ import annotations

import functools
import math
from collections import Counter
from dataclasses import dataclass

from pyproj import Transformer

from drivers.serial_link import SerialDevice
from drivers.timing import HostClock
from gnss_ins.io.lines import (
    GgaLine,
    LineStatus,
    SatelliteInView,
    parse_gga,
    parse_gll,
    parse_gsa,
    parse_gsv,
    parse_rmc,
    parse_vtg,
    split_sentence,
    utc_ns_from_date_time,
)

DEFAULT_BAUD = 4800
NMEA_KINDS = (
    "bad_checksum",
    "no_checksum",
    "malformed",
    "no_fix",
    "rmc_not_valid",
    "gll_not_valid",
    "vtg_not_valid",
    "vn100_line",
)
_HALF_DAY_S = 43_200.0
_UTM_BANDS = "CDEFGHJKLMNPQRSTUVWX"


@dataclass(frozen=True, slots=True)
class UtmPoint:
    """A position in UTM (WGS-84): easting/northing in metres, zone 1-60 and latitude band."""

    easting_m: float
    northing_m: float
    zone: int
    band: str


def utm_zone(lat_deg: float, lon_deg: float) -> int:
    """The UTM zone (1-60) of a point, with the Norway and Svalbard exceptions."""
    lon = ((lon_deg + 180.0) % 360.0) - 180.0
    zone = int((lon + 180.0) // 6.0) + 1
    if 56.0 <= lat_deg < 64.0 and 3.0 <= lon < 12.0:
        return 32
    if 72.0 <= lat_deg <= 84.0 and 0.0 <= lon < 42.0:
        return 31 if lon < 9.0 else 33 if lon < 21.0 else 35 if lon < 33.0 else 37
    return min(zone, 60)


@functools.lru_cache(maxsize=8)
def _to_utm(epsg: int) -> Transformer:
    return Transformer.from_crs("EPSG:4326", f"EPSG:{epsg}", always_xy=True)


def utm_from_latlon(lat_deg: float, lon_deg: float) -> UtmPoint:
    """UTM of a WGS-84 point, by pyproj (EPSG 326zz north, 327zz south).

    Raises:
        ValueError: latitude outside UTM's -80..84 degrees (polar stereographic there).
    """
    if not -80.0 <= lat_deg <= 84.0:
        raise ValueError(f"latitude {lat_deg} is outside UTM's -80..84 degrees")
    zone = utm_zone(lat_deg, lon_deg)
    epsg = (32600 if lat_deg >= 0 else 32700) + zone
    easting, northing = _to_utm(epsg).transform(lon_deg, lat_deg)
    band = _UTM_BANDS[min(int((lat_deg + 80.0) // 8.0), len(_UTM_BANDS) - 1)]
    return UtmPoint(float(easting), float(northing), zone, band)


@dataclass(frozen=True, slots=True)
class GnssFix:
    """One GGA fix (or GLL fix, where the receiver sends no GGA: ``alt_m`` NaN).

    Attributes:
        stamp_ns: host stamp at receipt of the GGA, ns since the epoch.
        lat_deg, lon_deg: WGS-84 degrees, north and east positive.
        alt_m: metres above mean sea level; ``geoid_sep_m`` the geoid separation (the
            ellipsoidal height is their sum); NaN when empty.
        fix_quality: the GGA indicator (1 GPS, 2 DGPS/SBAS, 4/5 RTK, 6 dead reckoning).
        num_sats: satellites used (-1 when empty).
        hdop: from the GGA; ``pdop``, ``vdop`` from the latest GSA (NaN before one).
        utc_ns: the receiver's UTC time of the fix (ns since the epoch), None before an RMC
            has given the date.
        utm: the position in UTM.
        raw: the GGA (or GLL) sentence.
    """

    stamp_ns: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    geoid_sep_m: float
    fix_quality: int
    num_sats: int
    hdop: float
    pdop: float
    vdop: float
    utc_ns: int | None
    utm: UtmPoint
    raw: str


@dataclass(frozen=True, slots=True)
class GnssVelocity:
    """Speed and course over ground of one valid RMC (or VTG), and its ENU horizontal velocity."""

    stamp_ns: int
    speed_mps: float
    course_deg: float  # clockwise from true north
    east_mps: float
    north_mps: float
    utc_ns: int | None
    raw: str


@dataclass(frozen=True, slots=True)
class NmeaResult:
    """What one sentence gave: its raw text (when its checksum is valid) and any samples."""

    raw: str | None = None
    fix: GnssFix | None = None
    velocity: GnssVelocity | None = None
    utc_ns: int | None = None  # an RMC's own UTC time (date and time), for a time reference


_NOTHING = NmeaResult()


def _utm_or_nan(lat_deg: float, lon_deg: float) -> UtmPoint:
    """UTM of a position; NaN (zone 0) where UTM is not defined (polar)."""
    try:
        return utm_from_latlon(lat_deg, lon_deg)
    except ValueError:
        return UtmPoint(math.nan, math.nan, 0, "")


class NmeaDecoder:
    """Sentences from the GNSS port -> :class:`NmeaResult`; the rest counted."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = dict.fromkeys(NMEA_KINDS, 0)
        self.sentences: Counter[str] = Counter()
        """Valid sentences per type (``GGA``, ``RMC``, ``GSA``, ``GSV``, ``PSRF150``...)."""
        self.fixes = 0
        self.fix_quality: Counter[int] = Counter()
        self.last_fix: GnssFix | None = None
        self.last_gga: GgaLine | None = None
        """The latest valid GGA, with or without a fix (for a live status)."""
        self._date: tuple[int, int, int] | None = None
        self._date_time_s = math.nan
        self._pdop = self._hdop = self._vdop = math.nan
        self.sky: tuple[SatelliteInView, ...] = ()
        """Satellites in view with their SNR, from the latest complete set of GSV sentences."""
        self._gsv: dict[str, list[SatelliteInView]] = {}  # by talker, the set being read

    def decode(self, stamp_ns: int, line: bytes) -> NmeaResult:
        """What one line gives (see :class:`NmeaResult`); never raises on bad data."""
        fields, status = split_sentence(line)
        if status is LineStatus.BAD_CHECKSUM:
            self.counts["bad_checksum"] += 1
            return _NOTHING
        if status is LineStatus.NO_CHECKSUM:
            self.counts["no_checksum"] += 1
            return _NOTHING
        if status is not LineStatus.OK or not fields[0]:
            self.counts["malformed"] += 1
            return _NOTHING
        head = fields[0]
        if head.startswith("VN"):
            self.counts["vn100_line"] += 1
            return _NOTHING
        kind = head[2:] if len(head) == 5 and not head.startswith("P") else head
        raw = line.decode("ascii")
        if kind == "GGA":
            return self._gga(stamp_ns, line, raw)
        if kind == "RMC":
            return self._rmc(stamp_ns, line, raw)
        if kind == "GLL":
            return self._gll(stamp_ns, line, raw)
        if kind == "VTG":
            return self._vtg(stamp_ns, line, raw)
        if kind == "GSA":
            gsa, _ = parse_gsa(line)
            if gsa is None:
                self.counts["malformed"] += 1
                return _NOTHING
            self._pdop, self._hdop, self._vdop = gsa.pdop, gsa.hdop, gsa.vdop
        if kind == "GSV":
            gsv, _ = parse_gsv(line)
            if gsv is None:
                self.counts["malformed"] += 1
                return _NOTHING
            part = self._gsv.setdefault(gsv.talker, []) if gsv.number > 1 else []
            self._gsv[gsv.talker] = part
            part.extend(gsv.satellites)
            if gsv.number == gsv.total:
                self.sky = tuple(part)
        self.sentences[kind] += 1
        return NmeaResult(raw=raw)

    def _emit(self, fix: GnssFix, raw: str) -> NmeaResult:
        """Count a fix (GGA or, without GGA, GLL) and hand it out."""
        self.fixes += 1
        self.fix_quality[fix.fix_quality] += 1
        self.last_fix = fix
        return NmeaResult(raw=raw, fix=fix)

    def _gga(self, stamp_ns: int, line: bytes, raw: str) -> NmeaResult:
        gga, _ = parse_gga(line)
        if gga is None:
            self.counts["malformed"] += 1
            return _NOTHING
        self.sentences["GGA"] += 1
        self.last_gga = gga
        if gga.fix_quality == 0 or math.isnan(gga.lat_deg) or math.isnan(gga.lon_deg):
            self.counts["no_fix"] += 1
            return NmeaResult(raw=raw)
        utm = _utm_or_nan(gga.lat_deg, gga.lon_deg)
        fix = GnssFix(
            stamp_ns=stamp_ns,
            lat_deg=gga.lat_deg,
            lon_deg=gga.lon_deg,
            alt_m=gga.alt_m,
            geoid_sep_m=gga.geoid_sep_m,
            fix_quality=gga.fix_quality,
            num_sats=gga.num_sats,
            hdop=gga.hdop,
            pdop=self._pdop,
            vdop=self._vdop,
            utc_ns=self._gga_utc_ns(gga),
            utm=utm,
            raw=raw,
        )
        return self._emit(fix, raw)

    def _gll(self, stamp_ns: int, line: bytes, raw: str) -> NmeaResult:
        gll, _ = parse_gll(line)
        if gll is None:
            self.counts["malformed"] += 1
            return _NOTHING
        self.sentences["GLL"] += 1
        if self.sentences["GGA"]:  # the GGA of the same second is the fix
            return NmeaResult(raw=raw)
        if not gll.valid:
            self.counts["gll_not_valid"] += 1
            return NmeaResult(raw=raw)
        if gll.fix_quality == 0:
            self.counts["no_fix"] += 1
            return NmeaResult(raw=raw)
        utm = _utm_or_nan(gll.lat_deg, gll.lon_deg)
        fix = GnssFix(
            stamp_ns=stamp_ns,
            lat_deg=gll.lat_deg,
            lon_deg=gll.lon_deg,
            alt_m=math.nan,  # GLL has no height: a 2-D fix
            geoid_sep_m=math.nan,
            fix_quality=gll.fix_quality,
            num_sats=-1,
            hdop=self._hdop,
            pdop=self._pdop,
            vdop=self._vdop,
            utc_ns=self._utc_ns_of_day(gll.utc_s_of_day),
            utm=utm,
            raw=raw,
        )
        return self._emit(fix, raw)

    def _vtg(self, stamp_ns: int, line: bytes, raw: str) -> NmeaResult:
        vtg, _ = parse_vtg(line)
        if vtg is None:
            self.counts["malformed"] += 1
            return _NOTHING
        self.sentences["VTG"] += 1
        if self.sentences["RMC"]:  # the RMC of the same second gave the velocity
            return NmeaResult(raw=raw)
        if not vtg.valid:
            self.counts["vtg_not_valid"] += 1
            return NmeaResult(raw=raw)
        if not (math.isfinite(vtg.speed_mps) and math.isfinite(vtg.course_deg)):
            return NmeaResult(raw=raw)
        course = math.radians(vtg.course_deg)
        velocity = GnssVelocity(
            stamp_ns,
            vtg.speed_mps,
            vtg.course_deg,
            vtg.speed_mps * math.sin(course),
            vtg.speed_mps * math.cos(course),
            None,  # VTG carries no time
            raw,
        )
        return NmeaResult(raw=raw, velocity=velocity)

    def _gga_utc_ns(self, gga: GgaLine) -> int | None:
        """GGA has no date: take the latest RMC's, a day later when the time wrapped."""
        return self._utc_ns_of_day(gga.utc_s_of_day)

    def _utc_ns_of_day(self, utc_s_of_day: float) -> int | None:
        """A time of day on the latest RMC's date, a day later when the time wrapped."""
        if self._date is None or math.isnan(utc_s_of_day):
            return None
        utc_ns = utc_ns_from_date_time(self._date, utc_s_of_day)
        if utc_s_of_day < self._date_time_s - _HALF_DAY_S:
            utc_ns += 86_400 * 1_000_000_000
        return utc_ns

    def _rmc(self, stamp_ns: int, line: bytes, raw: str) -> NmeaResult:
        rmc, _ = parse_rmc(line)
        if rmc is None:
            self.counts["malformed"] += 1
            return _NOTHING
        self.sentences["RMC"] += 1
        if not rmc.valid:
            self.counts["rmc_not_valid"] += 1
            return NmeaResult(raw=raw)
        if rmc.date_ymd is not None and not math.isnan(rmc.utc_s_of_day):
            self._date, self._date_time_s = rmc.date_ymd, rmc.utc_s_of_day
        velocity = None
        if math.isfinite(rmc.speed_mps) and math.isfinite(rmc.course_deg):
            course = math.radians(rmc.course_deg)
            velocity = GnssVelocity(
                stamp_ns,
                rmc.speed_mps,
                rmc.course_deg,
                rmc.speed_mps * math.sin(course),
                rmc.speed_mps * math.cos(course),
                rmc.utc_ns,
                raw,
            )
        return NmeaResult(raw=raw, velocity=velocity, utc_ns=rmc.utc_ns)


class NmeaGps(SerialDevice):
    """A GNSS receiver on a serial port: opened, listened to, never written to."""

    role = "gps"

    def __init__(self, port: str, clock: HostClock, baud: int = DEFAULT_BAUD) -> None:
        super().__init__(port, baud, clock)
