"""Pure parsers and formatters for the sensors' lines: VN-100 ``$VNYMR``, NMEA GGA, RMC, GSA,
GLL, VTG and GSV.

Wire formats: ``../shared/docs/SENSORS.md``. ``$<body>*<CS>\\r\\n`` where CS is two hex
digits, the XOR of every byte between ``$`` and ``*`` (VectorNav also allows a four-digit
CRC-16, and ``XX`` for "not checked"). Parsers never raise on bad device data: they return
a :class:`LineStatus` saying what was wrong, so callers can count each kind.

The recordings keep raw lines in several wrappings (:func:`unwrap_raw`): plain, with
``\\r\\n``, as a Python bytes repr ``b'$VNYMR...\\r\\n'``, or as a list repr
``['$VNYMR', '+001.6', ...]`` (which has lost its checksum).
"""

from __future__ import annotations

import ast
import datetime
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray


class LineStatus(StrEnum):
    """What a parser made of one line."""

    OK = "ok"
    NO_CHECKSUM = "no_checksum"  # valid fields, but the line carries no checksum
    BAD_CHECKSUM = "bad_checksum"
    MALFORMED = "malformed"  # wrong field count, unparsable number, not ASCII
    WRONG_TYPE = "wrong_type"  # a sentence, but not the one asked for
    EMPTY = "empty"

    @property
    def usable(self) -> bool:
        """True when the fields can be trusted (checksum good or absent)."""
        return self in (LineStatus.OK, LineStatus.NO_CHECKSUM)


def unwrap_raw(value: str | bytes) -> str:
    """Return the bare sentence (``$...*CS``) from any wrapping the recordings use."""
    if isinstance(value, bytes):
        value = value.decode("ascii", errors="replace")
    text = value.strip()
    if len(text) >= 3 and text[0] == "b" and text[1] in "'\"" and text[-1] == text[1]:
        try:
            inner = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            inner = text[2:-1]
        text = inner.decode("ascii", errors="replace") if isinstance(inner, bytes) else inner
    elif text.startswith("[") and text.endswith("]"):
        try:
            parts = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            parts = None
        if isinstance(parts, list) and all(isinstance(p, str) for p in parts):
            text = ",".join(p.strip() for p in parts)
    return text.strip()


def xor_checksum(body: str | bytes) -> int:
    """NMEA / VectorNav 8-bit checksum: XOR of the bytes between ``$`` and ``*``."""
    data = body.encode("ascii") if isinstance(body, str) else body
    cs = 0
    for b in data:
        cs ^= b
    return cs


def xor_checksums(bodies: Sequence[str]) -> NDArray[np.uint8]:
    """:func:`xor_checksum` of each (ASCII) body, all at once: the bodies joined by NULs
    (which XOR as nothing) and XOR-reduced from each body's start."""
    if not bodies:
        return np.zeros(0, dtype=np.uint8)
    data = np.frombuffer("\0".join(bodies).encode("ascii"), dtype=np.uint8)
    size = np.fromiter(map(len, bodies), dtype=np.int64, count=len(bodies))
    starts = np.concatenate(([0], np.cumsum(size + 1)[:-1]))
    out: NDArray[np.uint8] = np.bitwise_xor.reduceat(data, starts)
    return out


def vn_crc16(body: str | bytes) -> int:
    """VectorNav 16-bit CRC (CRC-16-CCITT as in the VN-100 manual) of ``body``."""
    data = body.encode("ascii") if isinstance(body, str) else body
    crc = 0
    for b in data:
        crc = ((crc >> 8) | (crc << 8)) & 0xFFFF
        crc ^= b
        crc ^= (crc & 0xFF) >> 4
        crc ^= (crc << 12) & 0xFFFF
        crc ^= ((crc & 0xFF) << 5) & 0xFFFF
    return crc


def split_sentence(line: str | bytes) -> tuple[list[str], LineStatus]:
    """Split ``$BODY*CS`` into its comma fields and check the checksum.

    Returns the fields (the first is the header, e.g. ``VNYMR`` or ``GPGGA``, without ``$``)
    and the status: OK, NO_CHECKSUM, BAD_CHECKSUM, MALFORMED or EMPTY.
    """
    if isinstance(line, bytes):
        try:
            line = line.decode("ascii")
        except UnicodeDecodeError:
            return [], LineStatus.MALFORMED
    text = line.strip()
    if not text:
        return [], LineStatus.EMPTY
    if not text.isascii() or text[0] != "$":
        return [], LineStatus.MALFORMED
    body, star, cs_text = text[1:].partition("*")
    if "$" in body or "*" in cs_text:
        return [], LineStatus.MALFORMED
    fields = body.split(",")
    if not star:
        return fields, LineStatus.NO_CHECKSUM
    cs_text = cs_text.strip()
    if cs_text.upper() == "XX":
        return fields, LineStatus.NO_CHECKSUM
    try:
        cs = int(cs_text, 16)
    except ValueError:
        return fields, LineStatus.MALFORMED
    if len(cs_text) == 2:
        good = cs == xor_checksum(body)
    elif len(cs_text) == 4:
        good = cs == vn_crc16(body)
    else:
        return fields, LineStatus.MALFORMED
    return fields, (LineStatus.OK if good else LineStatus.BAD_CHECKSUM)


@dataclass(frozen=True)
class VnymrLine:
    """One ``$VNYMR`` line, in the sensor's own frame (FRD) and units (gauss)."""

    yaw_deg: float
    pitch_deg: float
    roll_deg: float
    mag_gauss: tuple[float, float, float]
    accel_mps2: tuple[float, float, float]
    gyro_radps: tuple[float, float, float]


def parse_vnymr(line: str | bytes) -> tuple[VnymrLine | None, LineStatus]:
    """Parse a ``$VNYMR`` line. Values are returned even when the checksum is bad."""
    fields, status = split_sentence(line)
    if status in (LineStatus.EMPTY, LineStatus.MALFORMED):
        return None, status
    if fields[0] != "VNYMR":
        return None, LineStatus.WRONG_TYPE
    if len(fields) != 13:
        return None, LineStatus.MALFORMED
    try:
        v = [float(x) for x in fields[1:]]
    except ValueError:
        return None, LineStatus.MALFORMED
    if not all(math.isfinite(x) for x in v):
        return None, LineStatus.MALFORMED
    return (
        VnymrLine(v[0], v[1], v[2], (v[3], v[4], v[5]), (v[6], v[7], v[8]), (v[9], v[10], v[11])),
        status,
    )


def unwrap_raw_many(values: Sequence[str | bytes]) -> list[str]:
    """:func:`unwrap_raw` of each value; plain lines (the usual case) cost one ``strip``."""
    out: list[str] = []
    for value in values:
        if isinstance(value, str):
            text = value.strip()
            if not text or text[0] not in "b[":  # no wrapping: unwrap_raw would only strip
                out.append(text)
                continue
        out.append(unwrap_raw(value))
    return out


def _plain_vnymr(line: str) -> tuple[str, int] | None:
    """(body, checksum) when :func:`parse_vnymr` would only check the XOR and the numbers.

    That is: one ASCII ``$VNYMR`` sentence of 13 fields with a two-digit checksum, exactly
    the tests :func:`split_sentence` makes; anything else returns None.
    """
    text = line.strip()
    if text[:7] != "$VNYMR," or not text.isascii():
        return None
    body, star, cs_text = text[1:].partition("*")
    cs_text = cs_text.strip()
    if not star or "$" in body or "*" in cs_text or len(cs_text) != 2 or body.count(",") != 12:
        return None
    if cs_text.upper() == "XX":
        return None
    try:
        cs = int(cs_text, 16)
    except ValueError:
        return None
    return (body, cs) if cs >= 0 else None


VNYMR_BLOCK = 1 << 16
"""Lines :func:`parse_vnymr_many` splits into fields at once (its memory is a block's)."""


def parse_vnymr_many(lines: Sequence[str]) -> tuple[NDArray[np.float64], list[LineStatus]]:
    """:func:`parse_vnymr` of each line, for a whole recording at once.

    Returns:
        ``(values, statuses)``: per line, the 12 numbers in :class:`VnymrLine` order (yaw,
        pitch, roll deg; mag gauss; accel m/s²; gyro rad/s), NaN unless the status is
        usable, and the status :func:`parse_vnymr` gives it.
    """
    n = len(lines)
    values = np.full((n, 12), np.nan)
    statuses = [LineStatus.EMPTY] * n
    for first in range(0, n, VNYMR_BLOCK):
        _parse_vnymr_block(lines, range(first, min(n, first + VNYMR_BLOCK)), values, statuses)
    return values, statuses


def _parse_vnymr_block(
    lines: Sequence[str], block: range, values: NDArray[np.float64], statuses: list[LineStatus]
) -> None:
    """:func:`parse_vnymr_many` of the lines ``block``, written to ``values`` and
    ``statuses``: plain lines together (one split, one ``float`` map), others one by one."""
    rows: list[int] = []
    bodies: list[str] = []
    sums: list[int] = []
    for i in block:
        line = lines[i]
        plain = _plain_vnymr(line) if isinstance(line, str) else None
        if plain is None:
            statuses[i] = _parse_one_vnymr(line, values[i])
        else:
            rows.append(i)
            bodies.append(plain[0])
            sums.append(plain[1])
    if not rows:
        return
    try:
        fields = ",".join(b[6:] for b in bodies).split(",")  # the 12 numbers after VNYMR,
        nums = np.fromiter(map(float, fields), dtype=np.float64, count=len(fields))
    except ValueError:  # some field is not a number: let the line parser say which
        for i in rows:
            statuses[i] = _parse_one_vnymr(lines[i], values[i])
        return
    del fields
    nums = nums.reshape(-1, 12)
    finite = np.all(np.isfinite(nums), axis=1)
    good_sum = xor_checksums(bodies) == np.asarray(sums)
    at = np.asarray(rows)
    use = finite & good_sum
    values[at[use]] = nums[use]
    for i, fin, good in zip(rows, finite.tolist(), good_sum.tolist(), strict=True):
        statuses[i] = (
            LineStatus.MALFORMED if not fin else LineStatus.OK if good else LineStatus.BAD_CHECKSUM
        )


def _parse_one_vnymr(line: str | bytes, out: NDArray[np.float64]) -> LineStatus:
    """:func:`parse_vnymr` of one line, its usable values written to ``out`` (12,)."""
    parsed, status = parse_vnymr(line)
    if parsed is not None and status.usable:
        out[:] = (
            parsed.yaw_deg,
            parsed.pitch_deg,
            parsed.roll_deg,
            *parsed.mag_gauss,
            *parsed.accel_mps2,
            *parsed.gyro_radps,
        )
    return status


@dataclass(frozen=True)
class GgaLine:
    """One GGA sentence. Position fields are NaN when the receiver has no fix."""

    talker: str  # "GP", "GN", ...
    utc_s_of_day: float
    lat_deg: float
    lon_deg: float
    fix_quality: int
    num_sats: int  # -1 when empty
    hdop: float
    alt_m: float  # above mean sea level
    geoid_sep_m: float


def _deg_from_nmea(value: str, hemi: str, deg_digits: int) -> float:
    if not value.strip():
        return math.nan
    if "." not in value or value.index(".") != deg_digits + 2:
        raise ValueError(f"bad NMEA angle {value!r}")
    minutes = float(value[deg_digits:])
    deg = int(value[:deg_digits]) + minutes / 60.0
    if not 0.0 <= minutes < 60.0 or deg > (90.0 if deg_digits == 2 else 180.0):
        raise ValueError(f"NMEA angle {value!r} out of range")
    if hemi in ("S", "W"):
        return -deg
    if hemi in ("N", "E"):
        return deg
    raise ValueError(f"bad hemisphere {hemi!r}")


def _nmea_fields(
    line: str | bytes, kind: str, count_ok: Callable[[int], bool]
) -> tuple[list[str] | None, LineStatus]:
    """The fields of a ``$xx<kind>`` sentence of any talker, or None with the reason:
    EMPTY / MALFORMED from :func:`split_sentence`, WRONG_TYPE, or MALFORMED when
    ``count_ok(number of fields)`` is false. The status says the checksum's verdict."""
    fields, status = split_sentence(line)
    if status in (LineStatus.EMPTY, LineStatus.MALFORMED):
        return None, status
    if len(fields[0]) != 5 or fields[0][2:] != kind:
        return None, LineStatus.WRONG_TYPE
    if not count_ok(len(fields)):
        return None, LineStatus.MALFORMED
    return fields, status


def parse_gga(line: str | bytes) -> tuple[GgaLine | None, LineStatus]:
    """Parse a ``$xxGGA`` sentence (any talker). Values are returned with a bad checksum."""
    fields, status = _nmea_fields(line, "GGA", lambda n: n >= 15)
    if fields is None:
        return None, status
    try:
        t = fields[1]
        utc = (int(t[0:2]) * 3600 + int(t[2:4]) * 60 + float(t[4:])) if t.strip() else math.nan
        gga = GgaLine(
            talker=fields[0][:2],
            utc_s_of_day=utc,
            lat_deg=_deg_from_nmea(fields[2], fields[3], 2),
            lon_deg=_deg_from_nmea(fields[4], fields[5], 3),
            fix_quality=int(fields[6]) if fields[6].strip() else 0,
            num_sats=int(fields[7]) if fields[7].strip() else -1,
            hdop=_finite_or_nan(fields[8]),
            alt_m=_finite_or_nan(fields[9]),
            geoid_sep_m=_finite_or_nan(fields[11]),
        )
    except ValueError:
        return None, LineStatus.MALFORMED
    return gga, status


def with_checksum(body: str) -> str:
    """``$body*CS`` with the 8-bit XOR checksum (no line ending)."""
    return f"${body}*{xor_checksum(body):02X}"


# The sensor's fixed-width fields: yaw, pitch, roll (deg), magnetic (gauss), acceleration
# (m/s²), angular rate (rad/s), each signed and zero-padded.
VNYMR_BODY = "VNYMR," + ",".join(
    ["%+08.3f"] * 3 + ["%+08.4f"] * 3 + ["%+07.3f"] * 3 + ["%+010.6f"] * 3
)


def format_vnymr(
    ypr_deg: tuple[float, float, float],
    mag_gauss: tuple[float, float, float],
    accel_mps2: tuple[float, float, float],
    gyro_radps: tuple[float, float, float],
) -> str:
    """A ``$VNYMR`` line in the sensor's fixed-width format, FRD frame, gauss."""
    return with_checksum(VNYMR_BODY % (*ypr_deg, *mag_gauss, *accel_mps2, *gyro_radps))


def format_vnymr_many(
    ypr_deg: NDArray[np.float64],
    mag_gauss: NDArray[np.float64],
    accel_mps2: NDArray[np.float64],
    gyro_radps: NDArray[np.float64],
) -> list[str]:
    """:func:`format_vnymr` of every row of (N, 3) arrays: one ``%`` per line and the
    checksums of all lines at once (:func:`xor_checksums`; the same lines, character for
    character)."""
    rows = np.hstack([ypr_deg, mag_gauss, accel_mps2, gyro_radps]).tolist()
    bodies = [VNYMR_BODY % tuple(r) for r in rows]
    sums = xor_checksums(bodies).tolist()
    return [f"${b}*{c:02X}" for b, c in zip(bodies, sums, strict=True)]


def _nmea_angle(deg: float, deg_digits: int, pos: str, neg: str, decimals: int) -> tuple[str, str]:
    hemi = pos if deg >= 0 else neg
    a = abs(deg)
    d = int(a)
    minutes = (a - d) * 60.0
    if round(minutes, decimals) >= 60.0:
        d, minutes = d + 1, 0.0
    return f"{d:0{deg_digits}d}{minutes:0{3 + decimals}.{decimals}f}", hemi


def _time_and_position(
    utc_s_of_day: float, lat_deg: float, lon_deg: float, minute_decimals: int
) -> tuple[str, str, str, str, str]:
    """The hhmmss.sss, latitude, N/S, longitude, E/W fields of a GGA or RMC sentence."""
    hh, rem = divmod(utc_s_of_day % 86400.0, 3600.0)
    mm, ss = divmod(rem, 60.0)
    lat, ns = _nmea_angle(lat_deg, 2, "N", "S", minute_decimals)
    lon, ew = _nmea_angle(lon_deg, 3, "E", "W", minute_decimals)
    return f"{int(hh):02d}{int(mm):02d}{ss:06.3f}", lat, ns, lon, ew


def format_gga(
    utc_s_of_day: float,
    lat_deg: float,
    lon_deg: float,
    fix_quality: int,
    num_sats: int,
    hdop: float,
    alt_m: float,
    geoid_sep_m: float = -33.8,
    minute_decimals: int = 4,
    talker: str = "GP",
) -> str:
    """A GGA sentence with checksum. ``minute_decimals`` 4 is the puck's own format."""
    hms, lat, ns, lon, ew = _time_and_position(utc_s_of_day, lat_deg, lon_deg, minute_decimals)
    body = (
        f"{talker}GGA,{hms},{lat},{ns},{lon},{ew},{fix_quality},"
        f"{num_sats:02d},{hdop:.1f},{alt_m:.1f},M,{geoid_sep_m:.1f},M,,0000"
    )
    return with_checksum(body)


# ---------------------------------------------------------------------------------------
# RMC (date, speed and course over ground) and GSA (dilution of precision).

KNOTS_TO_MPS = 1852.0 / 3600.0
"""Multiply knots (nautical miles per hour) by this to get m/s."""

_NS_PER_DAY = 86_400 * 1_000_000_000
_EPOCH_ORDINAL = datetime.date(1970, 1, 1).toordinal()


def _finite_or_nan(text: str) -> float:
    """NaN for an empty field; else the number, which must be finite (else ValueError)."""
    if not text.strip():
        return math.nan
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"non-finite field {text!r}")
    return value


def _nmea_time(text: str) -> float:
    """``hhmmss[.sss]`` -> seconds of the UTC day; NaN when empty; ValueError when invalid."""
    t = text.strip()
    if not t:
        return math.nan
    if len(t) < 6 or not t[:6].isdigit() or (len(t) > 6 and t[6] != "."):
        raise ValueError(f"bad NMEA time {text!r}")
    hh, mm, ss = int(t[0:2]), int(t[2:4]), float(t[4:])
    if hh > 23 or mm > 59 or not 0.0 <= ss < 61.0:  # 60.x is a leap second
        raise ValueError(f"bad NMEA time {text!r}")
    return hh * 3600 + mm * 60 + ss


def _nmea_date(text: str) -> tuple[int, int, int] | None:
    """``ddmmyy`` -> (year, month, day); None when empty. Years 80-99 are 19xx, else 20xx."""
    d = text.strip()
    if not d:
        return None
    if len(d) != 6 or not d.isdigit():
        raise ValueError(f"bad NMEA date {text!r}")
    day, month, yy = int(d[0:2]), int(d[2:4]), int(d[4:6])
    year = 1900 + yy if yy >= 80 else 2000 + yy
    datetime.date(year, month, day)  # ValueError for 31 February and the like
    return year, month, day


def utc_ns_from_date_time(date_ymd: tuple[int, int, int], utc_s_of_day: float) -> int:
    """Integer ns since the Unix epoch of a UTC date and a time of day (s)."""
    days = datetime.date(*date_ymd).toordinal() - _EPOCH_ORDINAL
    return days * _NS_PER_DAY + round(utc_s_of_day * 1e9)


@dataclass(frozen=True)
class RmcLine:
    """One RMC sentence ("recommended minimum"). NaN, or None for the date, where empty.

    The position is the same fix as the GGA of the same second; RMC adds the date, the
    speed and the course over ground, and the receiver's validity flag.
    """

    talker: str
    utc_s_of_day: float
    valid: bool  # status "A"; "V" is the receiver's warning that the data are not valid
    lat_deg: float
    lon_deg: float
    speed_mps: float  # speed over ground, converted from knots
    course_deg: float  # course over ground, degrees clockwise from true north
    date_ymd: tuple[int, int, int] | None
    mag_var_deg: float  # magnetic variation, east positive (usually empty)
    mode: str  # NMEA 2.3+ mode indicator: A autonomous, D differential, E estimated, N not
    # valid, ...; "" when the sentence has none (NMEA 2.2 and older)

    @property
    def utc_ns(self) -> int | None:
        """ns since the Unix epoch of this fix, or None when the date or time is empty."""
        if self.date_ymd is None or math.isnan(self.utc_s_of_day):
            return None
        return utc_ns_from_date_time(self.date_ymd, self.utc_s_of_day)


def parse_rmc(line: str | bytes) -> tuple[RmcLine | None, LineStatus]:
    """Parse a ``$xxRMC`` sentence (any talker). Values are returned with a bad checksum.

    ``$GPRMC,hhmmss.sss,A|V,ddmm.mmmm,N|S,dddmm.mmmm,E|W,knots,course,ddmmyy,magvar,E|W
    [,mode[,navstatus]]*CS``: 12 fields (NMEA 2.2), 13 (2.3, mode) or 14 (4.10, nav status).
    """
    fields, status = _nmea_fields(line, "RMC", lambda n: n in (12, 13, 14))
    if fields is None:
        return None, status
    try:
        flag = fields[2].strip()
        if flag not in ("A", "V"):
            raise ValueError(f"bad RMC status {flag!r}")
        mag_var = _finite_or_nan(fields[10])
        var_hemi = fields[11].strip()
        if var_hemi == "W":
            mag_var = -mag_var
        elif var_hemi != "E" and not (var_hemi == "" and math.isnan(mag_var)):
            raise ValueError(f"bad magnetic variation hemisphere {var_hemi!r}")
        rmc = RmcLine(
            talker=fields[0][:2],
            utc_s_of_day=_nmea_time(fields[1]),
            valid=flag == "A",
            lat_deg=_deg_from_nmea(fields[3], fields[4], 2),
            lon_deg=_deg_from_nmea(fields[5], fields[6], 3),
            speed_mps=_finite_or_nan(fields[7]) * KNOTS_TO_MPS,
            course_deg=_finite_or_nan(fields[8]),
            date_ymd=_nmea_date(fields[9]),
            mag_var_deg=mag_var,
            mode=fields[12].strip() if len(fields) > 12 else "",
        )
    except ValueError:
        return None, LineStatus.MALFORMED
    return rmc, status


@dataclass(frozen=True)
class GsaLine:
    """One GSA sentence: the fix type, the satellites used, and the dilutions of precision."""

    talker: str
    mode: str  # "A" automatic 2D/3D switching, "M" manual
    fix_type: int  # 1 no fix, 2 2D, 3 3D
    prns: tuple[int, ...]  # satellites used in the fix (at most 12)
    pdop: float  # NaN where empty
    hdop: float
    vdop: float
    system_id: int  # NMEA 4.10 GNSS system id (1 GPS, 2 GLONASS, ...), -1 when absent


def parse_gsa(line: str | bytes) -> tuple[GsaLine | None, LineStatus]:
    """Parse a ``$xxGSA`` sentence (any talker). Values are returned with a bad checksum.

    ``$GPGSA,A|M,1|2|3,prn1,...,prn12,pdop,hdop,vdop[,systemid]*CS``: 18 fields, or 19 from
    NMEA 4.10 on.
    """
    fields, status = _nmea_fields(line, "GSA", lambda n: n in (18, 19))
    if fields is None:
        return None, status
    try:
        mode = fields[1].strip()
        if mode not in ("A", "M"):
            raise ValueError(f"bad GSA mode {mode!r}")
        fix_type = int(fields[2])
        if fix_type not in (1, 2, 3):
            raise ValueError(f"bad GSA fix type {fix_type}")
        prns = tuple(int(p) for p in fields[3:15] if p.strip())
        if any(p <= 0 for p in prns):
            raise ValueError("satellite numbers are positive")
        gsa = GsaLine(
            talker=fields[0][:2],
            mode=mode,
            fix_type=fix_type,
            prns=prns,
            pdop=_finite_or_nan(fields[15]),
            hdop=_finite_or_nan(fields[16]),
            vdop=_finite_or_nan(fields[17]),
            system_id=int(fields[18], 16) if len(fields) == 19 and fields[18].strip() else -1,
        )
    except ValueError:
        return None, LineStatus.MALFORMED
    return gsa, status


def format_rmc(
    utc_s_of_day: float,
    date_ymd: tuple[int, int, int],
    lat_deg: float,
    lon_deg: float,
    speed_mps: float,
    course_deg: float,
    valid: bool = True,
    mode: str = "A",
    minute_decimals: int = 4,
    talker: str = "GP",
) -> str:
    """An RMC sentence (NMEA 2.3, with mode indicator) with checksum; speed given in m/s."""
    hms, lat, ns, lon, ew = _time_and_position(utc_s_of_day, lat_deg, lon_deg, minute_decimals)
    year, month, day = date_ymd
    body = (
        f"{talker}RMC,{hms},{'A' if valid else 'V'},{lat},{ns},"
        f"{lon},{ew},{speed_mps / KNOTS_TO_MPS:.2f},{round(course_deg, 2) % 360.0:.2f},"
        f"{day:02d}{month:02d}{year % 100:02d},,,{mode}"
    )
    return with_checksum(body)


def format_gsa(
    fix_type: int,
    prns: tuple[int, ...],
    pdop: float,
    hdop: float,
    vdop: float,
    mode: str = "A",
    talker: str = "GP",
) -> str:
    """A GSA sentence (NMEA 2.x/3.x layout, 12 satellite slots) with checksum."""
    if len(prns) > 12:
        raise ValueError(f"GSA holds at most 12 satellites, got {len(prns)}")
    slots = [f"{p:02d}" for p in prns] + [""] * (12 - len(prns))
    body = f"{talker}GSA,{mode},{fix_type},{','.join(slots)},{pdop:.1f},{hdop:.1f},{vdop:.1f}"
    return with_checksum(body)


# GGA fix quality (field 6), by its number; -1: the recording did not keep it
GGA_FIX_QUALITY = {
    -1: "not recorded",
    0: "no fix",
    1: "GPS",
    2: "DGPS",
    3: "PPS",
    4: "RTK fixed",
    5: "RTK float",
    6: "dead reckoning",
    7: "manual",
    8: "simulation",
}


def fix_quality_text(counts: dict[int, int]) -> str:
    """A fix-quality histogram for people: ``632 GPS (quality 1), 32 DGPS (quality 2)``."""
    return ", ".join(
        f"{n} {GGA_FIX_QUALITY.get(q, 'unknown')} (quality {q})" for q, n in sorted(counts.items())
    )


# ---------------------------------------------------------------------------------------
# GLL (position and time), VTG (course and speed over ground), GSV (satellites in view).

GLL_MODE_TO_FIX = {"A": 1, "D": 2, "E": 6, "M": 7, "S": 8, "N": 0}
"""GLL / VTG / RMC mode indicator -> the GGA fix-quality number it means (A autonomous 1,
D differential 2, E estimated (dead reckoning) 6, M manual 7, S simulator 8, N not valid 0)."""


@dataclass(frozen=True)
class GllLine:
    """One GLL sentence: a 2-D position (no height) with its time and validity.

    ``$GPGLL,ddmm.mm,N|S,dddmm.mm,E|W,hhmmss.ss,A|V[,mode]*CS``: 7 fields (NMEA 2.2) or 8
    (2.3 and later: the mode indicator). Some old receivers leave out the time and status
    (5 fields); those are malformed here, as they carry no validity.
    """

    talker: str
    lat_deg: float  # NaN when empty
    lon_deg: float
    utc_s_of_day: float  # NaN when empty
    valid: bool  # status "A"; "V" is the receiver's warning that the data are not valid
    mode: str  # "" when the sentence has none

    @property
    def fix_quality(self) -> int:
        """The GGA fix quality this GLL stands for: 0 unless valid with a position."""
        if not self.valid or math.isnan(self.lat_deg) or math.isnan(self.lon_deg):
            return 0
        return GLL_MODE_TO_FIX.get(self.mode, 1) if self.mode else 1


def parse_gll(line: str | bytes) -> tuple[GllLine | None, LineStatus]:
    """Parse a ``$xxGLL`` sentence (any talker). Values are returned with a bad checksum."""
    fields, status = _nmea_fields(line, "GLL", lambda n: n in (7, 8))
    if fields is None:
        return None, status
    try:
        flag = fields[6].strip()
        if flag not in ("A", "V"):
            raise ValueError(f"bad GLL status {flag!r}")
        mode = fields[7].strip() if len(fields) == 8 else ""
        if mode and mode not in GLL_MODE_TO_FIX:
            raise ValueError(f"bad GLL mode {mode!r}")
        gll = GllLine(
            talker=fields[0][:2],
            lat_deg=_deg_from_nmea(fields[1], fields[2], 2),
            lon_deg=_deg_from_nmea(fields[3], fields[4], 3),
            utc_s_of_day=_nmea_time(fields[5]),
            valid=flag == "A",
            mode=mode,
        )
    except ValueError:
        return None, LineStatus.MALFORMED
    return gll, status


def format_gll(
    utc_s_of_day: float,
    lat_deg: float,
    lon_deg: float,
    valid: bool = True,
    mode: str = "A",
    minute_decimals: int = 4,
    talker: str = "GP",
) -> str:
    """A GLL sentence (NMEA 2.3, with mode indicator) with checksum."""
    hms, lat, ns, lon, ew = _time_and_position(utc_s_of_day, lat_deg, lon_deg, minute_decimals)
    body = f"{talker}GLL,{lat},{ns},{lon},{ew},{hms},{'A' if valid else 'V'},{mode}"
    return with_checksum(body)


@dataclass(frozen=True)
class VtgLine:
    """One VTG sentence: course and speed over ground. NaN where empty."""

    talker: str
    course_deg: float  # clockwise from true north
    course_magnetic_deg: float
    speed_mps: float  # from the km/h field when present, else from knots
    mode: str  # "" when the sentence has none; "N" means not valid

    @property
    def valid(self) -> bool:
        """False when the mode says "not valid" (N); older sentences without one: True."""
        return self.mode != "N"


def parse_vtg(line: str | bytes) -> tuple[VtgLine | None, LineStatus]:
    """Parse a ``$xxVTG`` sentence (any talker). Values are returned with a bad checksum.

    ``$GPVTG,course,T,course_m,M,knots,N,kmh,K[,mode]*CS``: 9 fields, or 10 from NMEA 2.3 on.
    """
    fields, status = _nmea_fields(line, "VTG", lambda n: n in (9, 10))
    if fields is None:
        return None, status
    try:
        units = (fields[2].strip(), fields[4].strip(), fields[6].strip(), fields[8].strip())
        if not all(u in ("", e) for u, e in zip(units, "TMNK", strict=True)):
            raise ValueError(f"bad VTG unit letters {units}")
        knots, kmh = _finite_or_nan(fields[5]), _finite_or_nan(fields[7])
        speed = kmh / 3.6 if not math.isnan(kmh) else knots * KNOTS_TO_MPS
        mode = fields[9].strip() if len(fields) == 10 else ""
        if mode and mode not in GLL_MODE_TO_FIX:
            raise ValueError(f"bad VTG mode {mode!r}")
        course = _finite_or_nan(fields[1])
        if speed < 0 or not (math.isnan(course) or 0.0 <= course <= 360.0):
            raise ValueError("negative speed or course outside 0-360")
        vtg = VtgLine(
            talker=fields[0][:2],
            course_deg=course,
            course_magnetic_deg=_finite_or_nan(fields[3]),
            speed_mps=speed,
            mode=mode,
        )
    except ValueError:
        return None, LineStatus.MALFORMED
    return vtg, status


def format_vtg(speed_mps: float, course_deg: float, mode: str = "A", talker: str = "GP") -> str:
    """A VTG sentence (NMEA 2.3, with mode; magnetic course empty) with checksum."""
    knots, kmh = speed_mps / KNOTS_TO_MPS, speed_mps * 3.6
    body = f"{talker}VTG,{round(course_deg, 2) % 360.0:.2f},T,,M,{knots:.2f},N,{kmh:.2f},K,{mode}"
    return with_checksum(body)


@dataclass(frozen=True)
class SatelliteInView:
    """One satellite of a GSV sentence. NaN where empty (SNR empty: not tracked)."""

    prn: int
    elevation_deg: float
    azimuth_deg: float
    snr_dbhz: float


@dataclass(frozen=True)
class GsvLine:
    """One GSV sentence: part ``number`` of ``total`` listing satellites in view."""

    talker: str
    total: int
    number: int
    in_view: int
    satellites: tuple[SatelliteInView, ...]
    signal_id: int  # NMEA 4.10, -1 when absent


def parse_gsv(line: str | bytes) -> tuple[GsvLine | None, LineStatus]:
    """Parse a ``$xxGSV`` sentence (any talker). Values are returned with a bad checksum.

    ``$GPGSV,total,number,in_view{,prn,elevation,azimuth,snr}*CS``: 4 + 4k fields (k = 0..4
    satellites), one more from NMEA 4.10 on (the signal id).
    """
    # 4 header fields, up to 4 satellites of 4 fields, NMEA 4.10 adds a signal id
    fields, status = _nmea_fields(line, "GSV", lambda n: 4 <= n <= 21 and (n - 4) % 4 in (0, 1))
    if fields is None:
        return None, status
    extra = (len(fields) - 4) % 4  # 1: the signal id
    try:
        total, number, in_view = int(fields[1]), int(fields[2]), int(fields[3])
        if not 1 <= number <= total or in_view < 0:
            raise ValueError("bad GSV sentence numbers")
        sats = []
        for k in range(4, len(fields) - extra, 4):
            prn_text, el, az, snr = fields[k : k + 4]
            if not prn_text.strip():
                continue  # an empty slot some receivers send
            sat = SatelliteInView(
                int(prn_text), _finite_or_nan(el), _finite_or_nan(az), _finite_or_nan(snr)
            )
            if not (
                (math.isnan(sat.elevation_deg) or -90 <= sat.elevation_deg <= 90)
                and (math.isnan(sat.azimuth_deg) or 0 <= sat.azimuth_deg <= 360)
                and (math.isnan(sat.snr_dbhz) or 0 <= sat.snr_dbhz <= 99)
            ):
                raise ValueError("GSV values out of range")
            sats.append(sat)
        signal = int(fields[-1], 16) if extra and fields[-1].strip() else -1
        gsv = GsvLine(fields[0][:2], total, number, in_view, tuple(sats), signal)
    except ValueError:
        return None, LineStatus.MALFORMED
    return gsv, status


def format_gsv(satellites: Sequence[SatelliteInView], talker: str = "GP") -> list[str]:
    """The GSV sentences (4 satellites each) listing ``satellites``, with checksums."""
    total = max(1, -(-len(satellites) // 4))
    out = []
    for n in range(total):
        part = satellites[4 * n : 4 * n + 4]
        cells = [
            f"{s.prn:02d},{s.elevation_deg:02.0f},{s.azimuth_deg:03.0f},"
            + ("" if math.isnan(s.snr_dbhz) else f"{s.snr_dbhz:02.0f}")
            for s in part
        ]
        body = f"{talker}GSV,{total},{n + 1},{len(satellites):02d}" + "".join(
            "," + c for c in cells
        )
        out.append(with_checksum(body))
    return out
