"""Read the lab's CSV exports into native IMU and GPS streams.

:func:`read_csv` turns one CSV file into one :class:`~gnss_ins.io.native.NativeImu` and/or
one :class:`~gnss_ins.io.native.NativeGps`, in the sensor's own frame and units (decided
later by :mod:`gnss_ins.io.assemble`), without reordering, de-duplicating or repairing
anything.

Layouts (the ``msgtype`` of each stream's :class:`~gnss_ins.io.native.StreamOrigin`)
    ``csv/compact``
        ``seq,stamp,elapsed_time,yaw,pitch,roll,mag_x..z,accel_x..z,gyro_x..z``: one IMU
        sample a row, yaw/pitch/roll kept in ``ypr_deg``, no header stamp, no raw line.
    ``csv/ros1-flattened``
        a ROS1 message flattened with dotted names: ``Time`` (receive time, float s),
        ``header.stamp.secs/nsecs`` (any capitalisation), ``imu.linear_acceleration.x``,
        ``mag_field.magnetic_field.x``, ... or ``latitude``, ``longitude``, ... and usually
        a raw-line column.
    ``csv/ros2-headerless``
        a ROS2 GPS message flattened without a header row:
        ``sec,nanosec,frame_id,lat,lon,alt,utm_e,utm_n,zone,letter,hdop,$GPGGA...`` where the
        GGA sentence is one quoted cell or, unquoted, split into its 15 comma fields.
    ``csv/tidy``
        ``t,frame_id,gyro_x..z,acc_x..z,mag_x..z,raw_vnymr`` or
        ``t,frame_id,latitude,...,hdop,raw_gpgga``.
    ``csv/merged``
        IMU and GPS columns side by side, each row one IMU *or* one GPS sample, each sensor
        with its own ``timestamp_sec_<imu|gps>`` / ``timestamp_nanosec_<imu|gps>`` pair.

Detection
    A file whose first cell is a number has no header row; the only such layout known is
    ``csv/ros2-headerless`` and its column count is checked. Otherwise columns are mapped by
    their normalised names (lower case, ``/`` and spaces folded) against patterns such as
    ``(linear_acceleration|accel|acc)[._]?x`` (see ``_IMU_AXES`` and ``_GPS_ROLES``), so a
    new team's CSV with similar names is read without new code. Complete accel + gyro
    columns make an IMU stream, latitude + longitude a GPS stream, both a merged file (each
    row goes to the sensor whose cells it fills); neither is an unknown layout. The layout
    name is then ``csv/merged`` for both, ``csv/ros1-flattened`` for dotted names,
    ``csv/compact`` with yaw/pitch/roll columns, else ``csv/tidy``. The raw-line column is found
    by content (cells that unwrap to ``$VN...`` or ``$GP...``, in any wrapping
    :func:`~gnss_ins.io.lines.unwrap_raw` knows), falling back to names like ``raw`` or
    ``vnymr_read``.

Time
    Every stamp becomes integer nanoseconds since the epoch without passing through a float:
    float-second text is split at the decimal point (``"1711303746.5309517"`` ->
    ``1711303746530951700``) and (sec, nanosec) pairs are added exactly, even when written
    as ``"1729521988.0"``. A single time column holding an integer of 17 or more digits is
    read as nanoseconds (``rostopic echo -p``'s ``%time``); a name ending in ``_ns`` says so
    too. ``recv_ns`` is the file's logging time (``Time``, ``t``, ``stamp``); ``header_ns``
    the message header stamp when the file has both. When the file has only one time base
    it goes to ``recv_ns`` and ``header_ns`` is None (GPS streams say so in ``notes``).

Nothing is dropped silently. Rows that cannot be used are skipped and counted in each
stream's ``skipped``: ``unparsable_rows`` (a needed number does not parse: time, accel,
gyro, a present mag / yaw-pitch-roll cell, latitude, longitude), ``nonfinite_rows`` (NaN or
infinite accel / gyro). Counts that belong to the file rather than to one sensor
(``blank_rows``, ``wrong_column_count_rows``, and in a merged file ``rows_without_samples``)
appear in the ``skipped`` of every stream read from it. GPS altitude, HDOP and fix quality
are optional: absent or empty gives NaN (fix -1), text like ``"23.6,M"`` gives its leading
number, anything else NaN; the latter two are counted in ``notes``.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from decimal import ROUND_HALF_EVEN, Decimal, InvalidOperation
from pathlib import Path
from typing import Final, Literal

import numpy as np
from numpy.typing import NDArray

from gnss_ins.errors import CsvError
from gnss_ins.io.lines import unwrap_raw
from gnss_ins.io.native import NativeGps, NativeImu, NativeStream, StreamOrigin
from gnss_ins.series import FIX_UNKNOWN

__all__ = [
    "GPS_TOPIC",
    "IMU_TOPIC",
    "KNOWN_LAYOUTS",
    "exact_int",
    "ns_from_seconds_text",
    "read_csv",
]

IMU_TOPIC: Final = "csv:imu"
GPS_TOPIC: Final = "csv:gps"

LAYOUT_COMPACT: Final = "csv/compact"
LAYOUT_ROS1: Final = "csv/ros1-flattened"
LAYOUT_HEADERLESS: Final = "csv/ros2-headerless"
LAYOUT_TIDY: Final = "csv/tidy"
LAYOUT_MERGED: Final = "csv/merged"

KNOWN_LAYOUTS: Final[dict[str, str]] = {
    LAYOUT_COMPACT: "seq,stamp,elapsed_time,yaw,pitch,roll,mag_x..z,accel_x..z,gyro_x..z",
    LAYOUT_ROS1: (
        "Time,header.stamp.secs,header.stamp.nsecs,...,imu.angular_velocity.x..z,"
        "imu.linear_acceleration.x..z,mag_field.magnetic_field.x..z,<raw>"
        " | Time,header.stamp.secs,header.stamp.nsecs,...,latitude,longitude,altitude,...,"
        "hdop,<raw>"
    ),
    LAYOUT_HEADERLESS: (
        "(no header row) sec,nanosec,frame_id,lat,lon,alt,utm_e,utm_n,zone,letter,hdop,$GPGGA..."
    ),
    LAYOUT_TIDY: (
        "t,frame_id,gyro_x..z,acc_x..z,mag_x..z,raw_vnymr"
        " | t,frame_id,latitude,longitude,altitude,...,hdop,raw_gpgga"
    ),
    LAYOUT_MERGED: (
        "timestamp_sec_gps,timestamp_nanosec_gps,timestamp_sec_imu,timestamp_nanosec_imu,"
        "latitude,longitude,altitude,...,linear_acceleration_x..z,angular_velocity_x..z,"
        "magnetic_field_x..z"
    ),
}
"""Every layout :func:`read_csv` knows, with the columns that identify it."""

# ---------------------------------------------------------------------------------------
# Column-name patterns, matched against normalised names (see _normalise).

_PRE = r"(?:^|[._])"  # a role name starts the column name or follows a '.' / '_' prefix

_IMU_AXES: Final[dict[str, re.Pattern[str]]] = {
    "accel": re.compile(
        _PRE + r"(?:linear_acceleration|lin_acc|acceleration|accel|acc)[._]?([xyz])"
        r"(?:_mps2|_m_s2)?$"
    ),
    "gyro": re.compile(
        _PRE + r"(?:angular_velocity|ang_vel|gyroscope|gyro|gyr)[._]?([xyz])"
        r"(?:_radps|_rad_s)?$"
    ),
    "mag": re.compile(
        _PRE + r"(?:magnetic_field|magfield|magnetometer|mag)[._]?([xyz])(?:_t|_gauss|_g)?$"
    ),
}
_YPR: Final[dict[str, re.Pattern[str]]] = {
    axis: re.compile(_PRE + axis + r"(?:_deg)?$") for axis in ("yaw", "pitch", "roll")
}
_GPS_ROLES: Final[dict[str, re.Pattern[str]]] = {
    "lat": re.compile(_PRE + r"(?:latitude|lat)(?:_deg)?$"),
    "lon": re.compile(_PRE + r"(?:longitude|lon|lng|long)(?:_deg)?$"),
    "alt": re.compile(_PRE + r"(?:altitude|alt|height)(?:_m)?$"),
    "hdop": re.compile(_PRE + r"hdop$"),
    "fix": re.compile(_PRE + r"(?:fix_quality|fix_type|gps_quality|gps_qual|quality|fix)$"),
}
_RECV_TIME = re.compile(
    r"(?:%?time|t|stamp|timestamp|recv_time|receive_time|recv_stamp|bag_time|rosbag_time"
    r"|log_time|time_stamp)(?P<unit>_s|_ns)?"
)
_HEADER_STAMP = re.compile(r"(?:field\.)?header\.stamp(?P<unit>_ns)?")
_HEADER_PART = re.compile(r"(?:field\.)?header\.stamp\.(?P<part>secs?|nsecs?|nanosecs?)")
_PAIR_PART = re.compile(
    r"(?:(?P<pre>imu|gps|gnss)_)?(?:(?:timestamp|stamp|time|header_stamp)_)?"
    r"(?P<part>secs?|nsecs?|nanosecs?)(?:_(?P<suf>imu|gps|gnss))?"
)
_RAW_NAME = re.compile(
    _PRE + r"(?:raw|raw_string|rawstr|raw_line|raw_data|raw_[a-z]+|[a-z]+_read|vnymr|gpgga"
    r"|gngga|nmea|sentence)$"
)

_SECONDS_TEXT = re.compile(r"(?P<sign>[+-]?)(?P<whole>\d*)(?:\.(?P<frac>\d*))?")
_INT_TEXT = re.compile(r"(?P<int>[+-]?\d+)(?:\.0*)?")
_LEADING_NUMBER = re.compile(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)")
_NS_PER_S: Final = 1_000_000_000  # = gnss_ins.conventions.NS_PER_S; the reader needs no frames
_NS_DIGITS = 17  # an integer time of at least this many digits is nanoseconds, not seconds
_RAW_SCAN_ROWS = 50  # data rows looked at to find the raw-line column by content

# The headerless ROS2 GPS layout: fixed columns, then the GGA sentence.
_HL_SEC, _HL_NSEC, _HL_LAT, _HL_LON, _HL_ALT, _HL_HDOP, _HL_RAW = 0, 1, 3, 4, 5, 10, 11
_HL_GGA_FIELDS = 15  # $GPGGA plus its 14 fields, when the sentence is split at commas
_HL_COLUMN_COUNTS = (_HL_RAW + 1, _HL_RAW + _HL_GGA_FIELDS)

# ---------------------------------------------------------------------------------------
# Exact time parsing.


def ns_from_seconds_text(text: str) -> int:
    """Integer ns from decimal seconds text, exactly: ``"1711303746.5309517"`` -> ``...951700``.

    Up to nine decimals are split off and padded, so no float rounding can creep in; longer
    fractions or exponents go through :class:`decimal.Decimal` and round half-even to 1 ns.

    Raises:
        ValueError: the text is not a finite number.
    """
    s = text.strip()
    m = _SECONDS_TEXT.fullmatch(s)
    if m is not None and (m["whole"] or m["frac"]) and len(m["frac"] or "") <= 9:
        ns = int(m["whole"] or "0") * _NS_PER_S + int((m["frac"] or "").ljust(9, "0"))
        return -ns if m["sign"] == "-" else ns
    d = _decimal(s)
    return int((d * _NS_PER_S).to_integral_value(rounding=ROUND_HALF_EVEN))


def exact_int(text: str) -> int:
    """An integer from text, also when written as a float: ``"1729521988.0"`` -> 1729521988.

    Raises:
        ValueError: the text is not an integer (``"12.5"``, ``""``, ``"nan"``).
    """
    s = text.strip()
    m = _INT_TEXT.fullmatch(s)
    if m is not None:
        return int(m["int"])
    d = _decimal(s)
    if d != d.to_integral_value():
        raise ValueError(f"not an integer: {text!r}")
    return int(d)


def _decimal(text: str) -> Decimal:
    try:
        d = Decimal(text)
    except InvalidOperation:
        raise ValueError(f"not a number: {text!r}") from None
    if not d.is_finite():
        raise ValueError(f"not a finite number: {text!r}")
    return d


def _time_ns(text: str, unit: str) -> int:
    """One time cell: ``unit`` is ``"s"``, ``"ns"``, or ``"auto"`` (17+ digit integers are ns)."""
    if unit == "ns":
        return exact_int(text)
    if unit == "auto":
        m = _INT_TEXT.fullmatch(text.strip())
        if m is not None and len(m["int"].lstrip("+-")) >= _NS_DIGITS:
            return int(m["int"])
    return ns_from_seconds_text(text)


@dataclass(frozen=True)
class _TimeCols:
    """Where one time base lives: one seconds (or ns) column, or a (sec, nanosec) pair."""

    cols: tuple[int, ...]
    names: tuple[str, ...]
    unit: Literal["s", "ns", "auto", "pair"]

    def ns(self, row: Sequence[str]) -> int:
        if self.unit == "pair":
            return exact_int(row[self.cols[0]]) * _NS_PER_S + exact_int(row[self.cols[1]])
        return _time_ns(row[self.cols[0]], self.unit)

    def describe(self) -> str:
        return " + ".join(repr(n) for n in self.names)


# ---------------------------------------------------------------------------------------
# Reading rows.


def _read_rows(path: Path) -> list[list[str]]:
    """All CSV records of ``path`` (quoted multi-line cells kept whole)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise CsvError(f"{path}: cannot read the CSV file ({exc}); check the path") from exc
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise CsvError(
            f"{path}: not UTF-8 text (byte {exc.start} is {data[exc.start : exc.start + 1]!r}); "
            "expected a CSV export; re-export it as UTF-8"
        ) from exc
    if not text.strip():
        raise CsvError(
            f"{path}: the file is empty ({len(data)} bytes, no header or data rows); "
            "expected a CSV with one row per sample; re-export the recording"
        )
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    try:
        return list(reader)
    except csv.Error as exc:
        raise CsvError(
            f"{path}: malformed CSV near line {reader.line_num} ({exc}), e.g. a quote that "
            "is never closed; fix or re-export the file"
        ) from exc


def _is_blank(row: Sequence[str]) -> bool:
    return not any(cell.strip() for cell in row)


def _normalise(name: str) -> str:
    """Column name for matching: lower case, ``/`` as ``.``, spaces and ``-`` as ``_``."""
    n = name.strip().lower().replace("/", ".")
    n = re.sub(r"[\s\-]+", "_", n)
    return n.strip("._")


def _looks_numeric(text: str) -> bool:
    try:
        ns_from_seconds_text(text)
    except ValueError:
        return False
    return True


def _show_header(header: Sequence[str]) -> str:
    shown = ",".join(header)
    return shown if len(shown) <= 400 else shown[:400] + f"... ({len(header)} columns)"


def _known_layouts_text() -> str:
    return "; ".join(f"{name}: {cols}" for name, cols in KNOWN_LAYOUTS.items())


# ---------------------------------------------------------------------------------------
# Column mapping.


@dataclass(frozen=True)
class _ImuCols:
    accel: tuple[int, int, int]
    gyro: tuple[int, int, int]
    mag: tuple[int, int, int] | None
    ypr: tuple[int, int, int] | None


@dataclass(frozen=True)
class _GpsCols:
    lat: int
    lon: int
    alt: int | None
    hdop: int | None
    fix: int | None


@dataclass(frozen=True)
class _RawCol:
    index: int
    name: str


_FIX_AMBIGUOUS = "rename or drop the extra columns so that each quantity has one column"
_FIX_MISSING = (
    "add the missing column, or rename it: columns are matched by name, e.g. 'gyro_z', "
    "'imu.angular_velocity.z', 'acc_z', 'latitude'"
)


class _Mapper:
    """Find each role's column in one header, failing loudly on ambiguity."""

    def __init__(self, path: Path, header: Sequence[str]) -> None:
        self.path = path
        self.header = list(header)
        self.names = [_normalise(h) for h in header]

    def error(self, what: str, fix: str = _FIX_AMBIGUOUS) -> CsvError:
        return CsvError(f"{self.path}: {what} in the header {_show_header(self.header)!r}; {fix}")

    def one(self, pattern: re.Pattern[str]) -> int | None:
        hits = [i for i, n in enumerate(self.names) if pattern.search(n)]
        if len(hits) > 1:
            cols = ", ".join(repr(self.header[i]) for i in hits)
            raise self.error(f"several columns match {pattern.pattern!r}: {cols}")
        return hits[0] if hits else None

    def axes(self, what: str, pattern: re.Pattern[str]) -> tuple[int, int, int] | None:
        found: dict[str, list[int]] = {"x": [], "y": [], "z": []}
        for i, n in enumerate(self.names):
            m = pattern.search(n)
            if m is not None:
                found[m.group(1)].append(i)
        if all(not v for v in found.values()):
            return None
        for axis, hits in found.items():
            if len(hits) > 1:
                cols = ", ".join(repr(self.header[i]) for i in hits)
                raise self.error(f"several {what} {axis} columns ({cols})")
        missing = [axis for axis, hits in found.items() if not hits]
        if missing:
            raise self.error(
                f"{what} columns for axes x, y, z expected, {missing} missing", _FIX_MISSING
            )
        return found["x"][0], found["y"][0], found["z"][0]

    def ypr(self) -> tuple[int, int, int] | None:
        yaw, pitch, roll = (self.one(p) for p in _YPR.values())
        if yaw is None and pitch is None and roll is None:
            return None
        if yaw is None or pitch is None or roll is None:
            raise self.error(
                "yaw, pitch and roll columns expected together, one is missing", _FIX_MISSING
            )
        return yaw, pitch, roll

    def imu(self) -> _ImuCols | None:
        accel = self.axes("accel", _IMU_AXES["accel"])
        gyro = self.axes("gyro", _IMU_AXES["gyro"])
        if accel is None and gyro is None:
            return None
        if accel is None or gyro is None:
            have, lack = ("accel", "gyro") if gyro is None else ("gyro", "accel")
            raise self.error(
                f"{have} columns but no {lack} columns (an IMU needs both)", _FIX_MISSING
            )
        return _ImuCols(accel, gyro, self.axes("mag", _IMU_AXES["mag"]), self.ypr())

    def gps(self) -> _GpsCols | None:
        lat = self.one(_GPS_ROLES["lat"])
        lon = self.one(_GPS_ROLES["lon"])
        if lat is None and lon is None:
            return None
        if lat is None or lon is None:
            raise self.error(
                "a latitude column without a longitude column, or the reverse", _FIX_MISSING
            )
        return _GpsCols(
            lat,
            lon,
            self.one(_GPS_ROLES["alt"]),
            self.one(_GPS_ROLES["hdop"]),
            self.one(_GPS_ROLES["fix"]),
        )

    def recv_time(self, stream: str) -> _TimeCols | None:
        """The logging (receive) time: a seconds column, else a sec/nanosec pair."""
        hits = [(i, m) for i, n in enumerate(self.names) if (m := _RECV_TIME.fullmatch(n))]
        if len(hits) > 1:
            cols = ", ".join(repr(self.header[i]) for i, _ in hits)
            raise self.error(f"several receive-time columns ({cols})")
        if hits:
            i, m = hits[0]
            units: dict[str | None, Literal["s", "ns", "auto"]] = {"_ns": "ns", "_s": "s"}
            unit = units.get(m["unit"], "auto")
            return _TimeCols((i,), (self.header[i],), unit)
        return self._pair(stream)

    def _pair(self, stream: str) -> _TimeCols | None:
        """A (sec, nanosec) pair, preferring one tagged with this stream (``_imu``/``_gps``)."""
        tagged: dict[str, dict[str, list[int]]] = {}
        for i, n in enumerate(self.names):
            m = _PAIR_PART.fullmatch(n)
            if m is None:
                continue
            tag = m["pre"] or m["suf"] or ""
            tag = "gps" if tag == "gnss" else tag
            part = "sec" if m["part"].startswith("sec") else "nsec"
            tagged.setdefault(tag, {"sec": [], "nsec": []})[part].append(i)
        for tag in (stream, ""):
            parts = tagged.get(tag)
            if parts is None:
                continue
            if len(parts["sec"]) != 1 or len(parts["nsec"]) != 1:
                cols = ", ".join(repr(self.header[i]) for i in parts["sec"] + parts["nsec"])
                raise self.error(f"a seconds + nanoseconds pair expected, found {cols}")
            s, ns = parts["sec"][0], parts["nsec"][0]
            return _TimeCols((s, ns), (self.header[s], self.header[ns]), "pair")
        return None

    def header_time(self) -> _TimeCols | None:
        """The message's own top-level header stamp (not ``imu.header`` and the like)."""
        single = [(i, m) for i, n in enumerate(self.names) if (m := _HEADER_STAMP.fullmatch(n))]
        if len(single) == 1:
            i, m = single[0]
            unit: Literal["ns", "auto"] = "ns" if m["unit"] else "auto"
            return _TimeCols((i,), (self.header[i],), unit)
        parts: dict[str, list[int]] = {"sec": [], "nsec": []}
        for i, n in enumerate(self.names):
            m = _HEADER_PART.fullmatch(n)
            if m is not None:
                parts["sec" if m["part"].startswith("sec") else "nsec"].append(i)
        if not parts["sec"] and not parts["nsec"]:
            return None
        if len(parts["sec"]) != 1 or len(parts["nsec"]) != 1:
            cols = ", ".join(repr(self.header[i]) for i in parts["sec"] + parts["nsec"])
            raise self.error(f"header stamp seconds + nanoseconds expected, found {cols}")
        s, ns = parts["sec"][0], parts["nsec"][0]
        return _TimeCols((s, ns), (self.header[s], self.header[ns]), "pair")


def _raw_kind(text: str) -> str | None:
    """``"imu"`` for a ``$VN...`` line, ``"gps"`` for another ``$...`` sentence, else None."""
    line = unwrap_raw(text)
    if not line.startswith("$"):
        return None
    return "imu" if line.startswith("$VN") else "gps"


def _find_raw(
    mapper: _Mapper, rows: Sequence[Sequence[str]], streams: Sequence[str]
) -> dict[str, _RawCol]:
    """The raw-line column of each stream, by content first, then by name."""
    width = len(mapper.header)
    by_kind: dict[str, list[int]] = {}
    for col in range(width):
        for row in rows[:_RAW_SCAN_ROWS]:
            if len(row) == width and row[col].strip():
                kind = _raw_kind(row[col])
                if kind is not None:
                    by_kind.setdefault(kind, []).append(col)
                break
    found: dict[str, _RawCol] = {}
    for kind in streams:
        cols = by_kind.get(kind, [])
        if len(cols) > 1:
            named = [c for c in cols if _RAW_NAME.search(mapper.names[c])]
            if len(named) != 1:
                shown = ", ".join(repr(mapper.header[c]) for c in cols)
                raise mapper.error(f"several raw {kind} line columns ({shown})")
            cols = named
        if cols:
            found[kind] = _RawCol(cols[0], mapper.header[cols[0]])
    if len(streams) == 1 and streams[0] not in found:
        # An all-empty raw column (some drivers never filled it): fall back to its name.
        named = [c for c, n in enumerate(mapper.names) if _RAW_NAME.search(n)]
        named = [c for c in named if all(c not in v for v in by_kind.values())]
        if len(named) == 1:
            found[streams[0]] = _RawCol(named[0], mapper.header[named[0]])
    return found


# ---------------------------------------------------------------------------------------
# Building streams.


@dataclass
class _ImuRows:
    recv_ns: list[int] = field(default_factory=list)
    header_ns: list[int] = field(default_factory=list)
    accel: list[list[float]] = field(default_factory=list)
    gyro: list[list[float]] = field(default_factory=list)
    mag: list[list[float]] = field(default_factory=list)
    ypr: list[list[float]] = field(default_factory=list)
    raw: list[str] = field(default_factory=list)
    skipped: Counter[str] = field(default_factory=Counter)  # rows not turned into samples


@dataclass
class _GpsRows:
    recv_ns: list[int] = field(default_factory=list)
    header_ns: list[int] = field(default_factory=list)
    lat: list[float] = field(default_factory=list)
    lon: list[float] = field(default_factory=list)
    alt: list[float] = field(default_factory=list)
    hdop: list[float] = field(default_factory=list)
    fix: list[int] = field(default_factory=list)
    raw: list[str] = field(default_factory=list)
    skipped: Counter[str] = field(default_factory=Counter)  # rows not turned into samples
    alt_text: int = 0  # altitudes written as text like "23.6,M"
    bad_optional: Counter[str] = field(default_factory=Counter)
    empty_optional: Counter[str] = field(default_factory=Counter)  # empty cells


def _floats(row: Sequence[str], cols: tuple[int, int, int]) -> list[float]:
    return [float(row[c]) for c in cols]


def _opt_floats(row: Sequence[str], cols: tuple[int, int, int]) -> list[float]:
    return [float(row[c]) if row[c].strip() else float("nan") for c in cols]


@dataclass(frozen=True)
class _ImuSpec:
    cols: _ImuCols
    recv: _TimeCols
    header: _TimeCols | None
    raw: _RawCol | None


@dataclass(frozen=True)
class _GpsSpec:
    cols: _GpsCols
    recv: _TimeCols
    header: _TimeCols | None
    raw: _RawCol | None
    raw_join: bool = False  # headerless: the GGA sentence spans every column from raw on


def _add_imu(out: _ImuRows, spec: _ImuSpec, row: Sequence[str]) -> None:
    c = spec.cols
    try:
        recv = spec.recv.ns(row)
        header = spec.header.ns(row) if spec.header is not None else 0
        accel = _floats(row, c.accel)
        gyro = _floats(row, c.gyro)
        mag = _opt_floats(row, c.mag) if c.mag is not None else []
        ypr = _opt_floats(row, c.ypr) if c.ypr is not None else []
    except ValueError:
        out.skipped["unparsable_rows"] += 1
        return
    if not all(math.isfinite(v) for v in accel + gyro):
        out.skipped["nonfinite_rows"] += 1
        return
    out.recv_ns.append(recv)
    out.header_ns.append(header)
    out.accel.append(accel)
    out.gyro.append(gyro)
    out.mag.append(mag)
    out.ypr.append(ypr)
    if spec.raw is not None:
        out.raw.append(unwrap_raw(row[spec.raw.index]))


def _optional_number(out: _GpsRows, key: str, text: str, parse: Callable[[str], float]) -> float:
    """An optional GPS field: NaN when empty or unparsable (each counted); for the altitude,
    the leading number of text like ``"23.6,M"`` (counted too)."""
    s = text.strip()
    if not s:
        out.empty_optional[key] += 1
        return float("nan")
    try:
        value = parse(s)
        if math.isfinite(value):
            return value
        out.bad_optional[key] += 1  # "inf", "nan": not a measurement
        return float("nan")
    except ValueError:
        pass
    m = _LEADING_NUMBER.match(s) if key == "altitude" else None
    if m is not None:
        out.alt_text += 1
        return float(m.group(1))
    out.bad_optional[key] += 1
    return float("nan")


def _add_gps(out: _GpsRows, spec: _GpsSpec, row: Sequence[str]) -> None:
    c = spec.cols
    try:
        recv = spec.recv.ns(row)
        header = spec.header.ns(row) if spec.header is not None else 0
        lat = float(row[c.lat]) if row[c.lat].strip() else float("nan")
        lon = float(row[c.lon]) if row[c.lon].strip() else float("nan")
    except ValueError:
        out.skipped["unparsable_rows"] += 1
        return
    alt = _optional_number(out, "altitude", row[c.alt], float) if c.alt is not None else np.nan
    hdop = _optional_number(out, "hdop", row[c.hdop], float) if c.hdop is not None else np.nan
    fix = FIX_UNKNOWN
    if c.fix is not None:
        fix_f = _optional_number(out, "fix_quality", row[c.fix], lambda s: float(exact_int(s)))
        fix = int(fix_f) if np.isfinite(fix_f) else FIX_UNKNOWN
    out.recv_ns.append(recv)
    out.header_ns.append(header)
    out.lat.append(lat)
    out.lon.append(lon)
    out.alt.append(alt)
    out.hdop.append(hdop)
    out.fix.append(fix)
    if spec.raw is not None:
        cell = ",".join(row[spec.raw.index :]) if spec.raw_join else row[spec.raw.index]
        out.raw.append(unwrap_raw(cell))


def _i64(values: list[int]) -> NDArray[np.int64]:
    return np.asarray(values, dtype=np.int64)


def _vec3(values: list[list[float]]) -> NDArray[np.float64]:
    return np.asarray(values, dtype=np.float64).reshape(len(values), 3)


def _skipped(stream_level: Counter[str], file_level: Counter[str]) -> dict[str, int]:
    return dict(sorted((stream_level + file_level).items()))  # Counter "+" drops zeros


def _imu_stream(
    path: Path, layout: str, spec: _ImuSpec, rows: _ImuRows, file_skips: Counter[str]
) -> NativeImu:
    return NativeImu(
        origin=StreamOrigin(source=str(path), topic=IMU_TOPIC, msgtype=layout),
        recv_ns=_i64(rows.recv_ns),
        header_ns=_i64(rows.header_ns) if spec.header is not None else None,
        accel=_vec3(rows.accel),
        gyro=_vec3(rows.gyro),
        mag=_vec3(rows.mag) if spec.cols.mag is not None else None,
        ypr_deg=_vec3(rows.ypr) if spec.cols.ypr is not None else None,
        raw=rows.raw if spec.raw is not None else None,
        raw_field=spec.raw.name if spec.raw is not None else "",
        skipped=_skipped(rows.skipped, file_skips),
    )


def _gps_stream(
    path: Path,
    layout: str,
    spec: _GpsSpec,
    rows: _GpsRows,
    file_skips: Counter[str],
    notes: list[str],
) -> NativeGps:
    notes = list(notes)
    if rows.alt_text:
        notes.append(
            f"altitude: {rows.alt_text} values were text with a unit (like '23.6,M'); "
            "took the leading number"
        )
    for key, n in sorted(rows.bad_optional.items()):
        unknown = "-1 (unknown)" if key == "fix_quality" else "NaN"
        notes.append(f"{key}: {n} values did not parse; set to {unknown}")
    for key, n in sorted(rows.empty_optional.items()):
        unknown = "-1 (unknown)" if key == "fix_quality" else "NaN"
        notes.append(f"{key}: {n} of {len(rows.recv_ns)} cells empty; set to {unknown}")
    return NativeGps(
        origin=StreamOrigin(source=str(path), topic=GPS_TOPIC, msgtype=layout),
        recv_ns=_i64(rows.recv_ns),
        header_ns=_i64(rows.header_ns) if spec.header is not None else None,
        lat_deg=np.asarray(rows.lat, dtype=np.float64),
        lon_deg=np.asarray(rows.lon, dtype=np.float64),
        alt_m=np.asarray(rows.alt, dtype=np.float64),
        hdop=np.asarray(rows.hdop, dtype=np.float64),
        fix_quality=_i64(rows.fix),
        raw=rows.raw if spec.raw is not None else None,
        raw_field=spec.raw.name if spec.raw is not None else "",
        skipped=_skipped(rows.skipped, file_skips),
        notes=notes,
    )


# ---------------------------------------------------------------------------------------
# The two file shapes: with a header row, and the headerless ROS2 GPS export.


def _layout_name(mapper: _Mapper, imu: _ImuCols | None, gps: _GpsCols | None) -> str:
    if imu is not None and gps is not None:
        return LAYOUT_MERGED
    if any("." in n for n in mapper.names):
        return LAYOUT_ROS1
    if imu is not None and imu.ypr is not None:
        return LAYOUT_COMPACT
    return LAYOUT_TIDY


def _times(mapper: _Mapper, stream: str) -> tuple[_TimeCols, _TimeCols | None, list[str]]:
    """(recv, header, notes) for one stream; the header stamp is recv when it is all there is."""
    recv = mapper.recv_time(stream)
    header = mapper.header_time()
    if recv is None and header is not None:
        return header, None, [f"recv_ns is the header stamp {header.describe()}: no other time"]
    if recv is None:
        raise CsvError(
            f"{mapper.path}: no time column for the {stream.upper()} samples in the header "
            f"{_show_header(mapper.header)!r}; expected a receive time ('Time', 't', 'stamp'), "
            "a 'header.stamp.secs' + 'header.stamp.nsecs' pair or a 'timestamp_sec_"
            f"{stream}' + 'timestamp_nanosec_{stream}' pair; rename the time column"
        )
    notes: list[str] = []
    if header is None and recv.unit == "pair":
        notes.append(
            f"recv_ns is the file's only time, {recv.describe()} (likely the message header "
            "stamp; the file keeps no separate receive time)"
        )
    return recv, header, notes


def _probes(imu: _ImuSpec | None, gps: _GpsSpec | None) -> tuple[list[int], list[int]]:
    """Columns whose content makes a merged file's row an IMU / a GPS sample.

    The sensor's own numbers, plus its time columns when the two sensors do not share them.
    """
    if imu is None or gps is None:
        return [], []
    imu_cols = [*imu.cols.accel, *imu.cols.gyro, *(imu.cols.mag or ()), *(imu.cols.ypr or ())]
    g = gps.cols
    gps_cols = [c for c in (g.lat, g.lon, g.alt, g.hdop, g.fix) if c is not None]
    imu_time, gps_time = set(imu.recv.cols), set(gps.recv.cols)
    if not imu_time & gps_time:
        imu_cols += sorted(imu_time)
        gps_cols += sorted(gps_time)
    return imu_cols, gps_cols


def _read_with_header(path: Path, rows: list[list[str]], leading_blank: int) -> list[NativeStream]:
    header, data = rows[0], rows[1:]
    mapper = _Mapper(path, header)
    imu_cols, gps_cols = mapper.imu(), mapper.gps()
    if imu_cols is None and gps_cols is None:
        raise CsvError(
            f"{path}: unknown CSV layout: the header {_show_header(header)!r} has no IMU "
            "columns (accel x/y/z and gyro x/y/z, e.g. 'accel_x', "
            "'imu.linear_acceleration.x') and no GPS columns ('latitude' and 'longitude'). "
            f"Known layouts: {_known_layouts_text()}. Rename the columns to match one of "
            "these, or add the new layout to gnss_ins.io.csvread"
        )
    layout = _layout_name(mapper, imu_cols, gps_cols)
    streams = [s for s, c in (("imu", imu_cols), ("gps", gps_cols)) if c is not None]
    raw = _find_raw(mapper, data, streams)

    imu_spec = gps_spec = None
    gps_notes: list[str] = []
    if imu_cols is not None:
        recv, hdr, _ = _times(mapper, "imu")
        imu_spec = _ImuSpec(imu_cols, recv, hdr, raw.get("imu"))
    if gps_cols is not None:
        recv, hdr, gps_notes = _times(mapper, "gps")
        gps_spec = _GpsSpec(gps_cols, recv, hdr, raw.get("gps"))

    file_skips: Counter[str] = Counter(blank_rows=leading_blank)
    imu_rows, gps_rows = _ImuRows(), _GpsRows()
    merged = imu_spec is not None and gps_spec is not None
    imu_probe, gps_probe = _probes(imu_spec, gps_spec)
    width = len(header)
    for row in data:
        if _is_blank(row):
            file_skips["blank_rows"] += 1
            continue
        if len(row) != width:
            file_skips["wrong_column_count_rows"] += 1
            continue
        to_imu = imu_spec is not None and (not merged or any(row[i].strip() for i in imu_probe))
        to_gps = gps_spec is not None and (not merged or any(row[i].strip() for i in gps_probe))
        if imu_spec is not None and to_imu:
            _add_imu(imu_rows, imu_spec, row)
        if gps_spec is not None and to_gps:
            _add_gps(gps_rows, gps_spec, row)
        if not to_imu and not to_gps:
            file_skips["rows_without_samples"] += 1

    out: list[NativeStream] = []
    if imu_spec is not None and (imu_rows.recv_ns or imu_rows.skipped or not merged):
        out.append(_imu_stream(path, layout, imu_spec, imu_rows, file_skips))
    if gps_spec is not None and (gps_rows.recv_ns or gps_rows.skipped or not merged):
        out.append(_gps_stream(path, layout, gps_spec, gps_rows, file_skips, gps_notes))
    _require_samples(path, header, out, len(data))
    return out


def _require_samples(
    path: Path, header: Sequence[str] | None, streams: list[NativeStream], n_rows: int
) -> None:
    if any(len(s.recv_ns) for s in streams):
        return
    counts: dict[str, int] = {}
    for s in streams:
        if isinstance(s, NativeImu | NativeGps):
            counts.update(s.skipped)
    seen = f" under the header {_show_header(header)!r}" if header is not None else ""
    raise CsvError(
        f"{path}: no usable sample in {n_rows} data rows{seen} (skipped: {counts or 'none'}); "
        "expected at least one row with a parsable time and IMU or GPS numbers; check that "
        "the file is a complete export"
    )


def _read_headerless(path: Path, rows: list[list[str]], leading_blank: int) -> list[NativeStream]:
    first = rows[0]
    if not _INT_TEXT.fullmatch(first[0].strip()) or not any(
        _raw_kind(cell) == "gps" for cell in first
    ):
        raise CsvError(
            f"{path}: unknown CSV layout: no header row (the first cell is the number "
            f"{first[0]!r}) and the first row {_show_header(first)!r} is not the headerless "
            f"ROS2 GPS export ({KNOWN_LAYOUTS[LAYOUT_HEADERLESS]}). Known layouts: "
            f"{_known_layouts_text()}. Add a header row naming the columns"
        )
    raw_at = next(i for i, cell in enumerate(first) if _raw_kind(cell) == "gps")
    if raw_at != _HL_RAW or len(first) not in _HL_COLUMN_COUNTS:
        raise CsvError(
            f"{path}: headerless ROS2 GPS CSV with {len(first)} columns and the $GPGGA "
            f"sentence in column {raw_at + 1}; expected {_HL_COLUMN_COUNTS[0]} columns (the "
            f"sentence quoted) or {_HL_COLUMN_COUNTS[1]} (split at its commas), the sentence "
            f"in column {_HL_RAW + 1}: {KNOWN_LAYOUTS[LAYOUT_HEADERLESS]}. Re-export with "
            "these columns, or with a header row"
        )
    spec = _GpsSpec(
        _GpsCols(_HL_LAT, _HL_LON, _HL_ALT, _HL_HDOP, None),
        _TimeCols((_HL_SEC, _HL_NSEC), ("sec", "nanosec"), "pair"),
        None,
        _RawCol(_HL_RAW, f"column {_HL_RAW + 1}"),
        raw_join=True,
    )
    file_skips: Counter[str] = Counter(blank_rows=leading_blank)
    gps_rows = _GpsRows()
    for row in rows:
        if _is_blank(row):
            file_skips["blank_rows"] += 1
        elif len(row) not in _HL_COLUMN_COUNTS:
            file_skips["wrong_column_count_rows"] += 1
        elif _raw_kind(row[_HL_RAW]) != "gps":
            gps_rows.skipped["unparsable_rows"] += 1  # no sentence where the GGA belongs
        else:
            _add_gps(gps_rows, spec, row)
    notes = ["recv_ns is the message header stamp (sec, nanosec): the file has no receive time"]
    out: list[NativeStream] = [
        _gps_stream(path, LAYOUT_HEADERLESS, spec, gps_rows, file_skips, notes)
    ]
    _require_samples(path, None, out, len(rows))
    return out


def read_csv(path: Path) -> list[NativeStream]:
    """Read one CSV export into native streams: a NativeImu and/or a NativeGps.

    Args:
        path: a CSV file in one of :data:`KNOWN_LAYOUTS` (or with similar column names).

    Returns:
        The IMU stream first (when the file has IMU columns), then the GPS stream. Samples
        keep the file's order, duplicates included. Accel / gyro / mag are as recorded
        (sensor frame, mag in whatever unit the file uses); stamps are int64 ns.

    Raises:
        CsvError: the file is missing, empty, not UTF-8, malformed CSV, of an unknown
            layout, has ambiguous or incomplete columns, or no row gives a usable sample.
    """
    rows = _read_rows(path)
    leading_blank = 0
    while rows and _is_blank(rows[0]):
        rows.pop(0)
        leading_blank += 1
    if not rows:
        raise CsvError(
            f"{path}: the file holds only {leading_blank} blank rows (no header, no data); "
            "expected a CSV with one row per sample; re-export the recording"
        )
    if _looks_numeric(rows[0][0]):
        return _read_headerless(path, rows, leading_blank)
    if len(rows) == 1:
        raise CsvError(
            f"{path}: only a header row ({_show_header(rows[0])!r}), no data rows; expected "
            "one row per sample; re-export the recording"
        )
    return _read_with_header(path, rows, leading_blank)
