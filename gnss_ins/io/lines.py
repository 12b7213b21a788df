"""Pure parsers and formatters for the sensors' ASCII lines: VN-100 ``$VNYMR`` and NMEA GGA.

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
import math
from dataclasses import dataclass
from enum import StrEnum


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


def _opt_float(text: str) -> float:
    return float(text) if text.strip() else math.nan


def _deg_from_nmea(value: str, hemi: str, deg_digits: int) -> float:
    if not value.strip():
        return math.nan
    if "." not in value or value.index(".") != deg_digits + 2:
        raise ValueError(f"bad NMEA angle {value!r}")
    deg = int(value[:deg_digits]) + float(value[deg_digits:]) / 60.0
    if hemi in ("S", "W"):
        return -deg
    if hemi in ("N", "E"):
        return deg
    raise ValueError(f"bad hemisphere {hemi!r}")


def parse_gga(line: str | bytes) -> tuple[GgaLine | None, LineStatus]:
    """Parse a ``$xxGGA`` sentence (any talker). Values are returned with a bad checksum."""
    fields, status = split_sentence(line)
    if status in (LineStatus.EMPTY, LineStatus.MALFORMED):
        return None, status
    if len(fields[0]) != 5 or fields[0][2:] != "GGA":
        return None, LineStatus.WRONG_TYPE
    if len(fields) < 15:
        return None, LineStatus.MALFORMED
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
            hdop=_opt_float(fields[8]),
            alt_m=_opt_float(fields[9]),
            geoid_sep_m=_opt_float(fields[11]),
        )
    except ValueError:
        return None, LineStatus.MALFORMED
    return gga, status


def with_checksum(body: str) -> str:
    """``$body*CS`` with the 8-bit XOR checksum (no line ending)."""
    return f"${body}*{xor_checksum(body):02X}"


def format_vnymr(
    ypr_deg: tuple[float, float, float],
    mag_gauss: tuple[float, float, float],
    accel_mps2: tuple[float, float, float],
    gyro_radps: tuple[float, float, float],
) -> str:
    """A ``$VNYMR`` line in the sensor's fixed-width format, FRD frame, gauss."""
    y, p, r = ypr_deg
    parts = [f"{y:+08.3f}", f"{p:+08.3f}", f"{r:+08.3f}"]
    parts += [f"{m:+08.4f}" for m in mag_gauss]
    parts += [f"{a:+07.3f}" for a in accel_mps2]
    parts += [f"{g:+010.6f}" for g in gyro_radps]
    return with_checksum("VNYMR," + ",".join(parts))


def _nmea_angle(deg: float, deg_digits: int, pos: str, neg: str, decimals: int) -> tuple[str, str]:
    hemi = pos if deg >= 0 else neg
    a = abs(deg)
    d = int(a)
    minutes = (a - d) * 60.0
    if round(minutes, decimals) >= 60.0:
        d, minutes = d + 1, 0.0
    return f"{d:0{deg_digits}d}{minutes:0{3 + decimals}.{decimals}f}", hemi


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
    s = utc_s_of_day % 86400.0
    hh, rem = divmod(s, 3600.0)
    mm, ss = divmod(rem, 60.0)
    lat, ns = _nmea_angle(lat_deg, 2, "N", "S", minute_decimals)
    lon, ew = _nmea_angle(lon_deg, 3, "E", "W", minute_decimals)
    body = (
        f"{talker}GGA,{int(hh):02d}{int(mm):02d}{ss:06.3f},{lat},{ns},{lon},{ew},{fix_quality},"
        f"{num_sats:02d},{hdop:.1f},{alt_m:.1f},M,{geoid_sep_m:.1f},M,,0000"
    )
    return with_checksum(body)
