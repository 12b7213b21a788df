"""Read ROS1 ``.bag``, ROS2 ``.mcap`` and ROS2 sqlite3 ``.db3`` recordings through rosbags.

No ROS installation is needed. Streams are found by **message structure**, never by topic
or type name:

* IMU: a message that is, or contains, an Imu-shaped message (``angular_velocity`` and
  ``linear_acceleration`` vectors). If the same message also contains a
  MagneticField-shaped one (``magnetic_field`` vector) it is the lab's composite message
  and carries the magnetometer too; a top-level string field is its raw ``$VNYMR`` line.
* Magnetometer: a stand-alone MagneticField-shaped message.
* GPS: a message with ``latitude`` and ``longitude`` numbers (any capitalisation):
  ``sensor_msgs/NavSatFix`` or a lab message with altitude (number or string), hdop, UTM
  fields and a raw ``$GPGGA`` string.
* Raw lines: a message holding only a header and one string (our writer's ``RawLine``).

ROS2 sqlite3 bags from humble carry no message definitions: pass the folders holding
``<package>/msg/<Type>.msg``, or the ``<Type>.msg`` files in one folder, as ``msg_dirs``.
"""

from __future__ import annotations

import contextlib
import functools
import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from operator import attrgetter
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import apsw
import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Nodetype
from rosbags.rosbag1 import ReaderError as Ros1ReaderError
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.base import TypesysError

from gnss_ins.errors import BagError
from gnss_ins.io.columnar import Column, FastPathError, Int64Array, MessageBatch, decode_columns
from gnss_ins.io.native import (
    NativeGps,
    NativeImu,
    NativeMag,
    NativeRawLines,
    NativeStream,
    StreamOrigin,
)
from gnss_ins.io.ros1raw import Ros1Bag, Ros1Connection, read_ros1

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

Fielddefs = dict[str, Any]

_NUMERIC = {
    "float32",
    "float64",
    "int8",
    "int16",
    "int32",
    "int64",
    "uint8",
    "uint16",
    "uint32",
    "uint64",
}
_RAW_NAME_HINTS = ("raw", "vnymr", "gpgga", "nmea", "read", "line", "sentence", "data")


def register_msg_dirs(msg_dirs: Sequence[Path], bag_types: Sequence[str] = ()) -> dict[str, Any]:
    """Parse the ``.msg`` files below the given folders into rosbags types.

    Two layouts: ``<pkg>/msg/<Type>.msg`` (a workspace) names each type by its folders; a
    ``<Type>.msg`` anywhere else (files copied out of a workspace into one folder) takes the
    package of the bag's type of that name (``bag_types``, e.g. ``vn_driver/msg/Vectornav``
    for ``Vectornav.msg``); a flat file no bag type is named after (a type the others use)
    goes into each package of the bag's types.
    """
    by_stem: dict[str, list[str]] = {}
    for t in bag_types:
        by_stem.setdefault(t.rsplit("/", 1)[-1], []).append(t)
    packages = sorted({t.split("/", 1)[0] for t in bag_types if "/" in t})
    types: dict[str, Any] = {}
    for root in msg_dirs:
        if not root.is_dir():
            raise BagError(
                f"--msg-dir {root}: not a folder; give the folder holding <pkg>/msg/<Type>.msg "
                "or the <Type>.msg files themselves"
            )
        found = sorted(root.rglob("*.msg"))
        if not found:
            raise BagError(
                f"--msg-dir {root}: no .msg files below it; expected <pkg>/msg/<Type>.msg "
                "or <Type>.msg"
            )
        for msg in found:
            named = by_stem.get(msg.stem, [])
            if msg.parent.name == "msg":  # <pkg>/msg/<Type>.msg, or a copied folder named msg
                names = sorted({f"{msg.parent.parent.name}/msg/{msg.stem}", *named})
            else:
                names = named or [f"{pkg}/msg/{msg.stem}" for pkg in packages]
            for name in names:
                try:
                    types.update(get_types_from_msg(msg.read_text(encoding="utf-8"), name))
                except (TypesysError, UnicodeDecodeError) as err:
                    raise BagError(f"{msg}: not a valid .msg definition ({err})") from None
    return types


def _bag_msgtypes(target: Path) -> list[str]:
    """The message type names of a rosbag2 bag's connections (to match flat .msg files)."""
    with contextlib.suppress(*_READ_ERRORS), Rosbag2Reader(target) as reader:
        return [c.msgtype for c in reader.connections]
    return []


# ---------------------------------------------------------------------------------------
# Structure: what a message type looks like.


@dataclass(frozen=True)
class _Field:
    name: str
    kind: str  # "msg", "base", "array", "sequence"
    type: str  # msgtype for "msg", base type name for "base"


def _fields(defs: Fielddefs, msgtype: str) -> list[_Field]:
    out = []
    for name, (node, detail) in defs[msgtype][1]:
        if node == Nodetype.NAME:
            out.append(_Field(name, "msg", detail))
        elif node == Nodetype.BASE:
            out.append(_Field(name, "base", detail[0]))
        elif node == Nodetype.ARRAY:
            out.append(_Field(name, "array", ""))
        else:
            out.append(_Field(name, "sequence", ""))
    return out


def _is_vector3(defs: Fielddefs, msgtype: str) -> bool:
    names = {f.name for f in _fields(defs, msgtype) if f.kind == "base" and f.type in _NUMERIC}
    return {"x", "y", "z"} <= names


def _vec_field(defs: Fielddefs, msgtype: str, name: str) -> bool:
    for f in _fields(defs, msgtype):
        if f.name == name and f.kind == "msg" and _is_vector3(defs, f.type):
            return True
    return False


def _is_imu_shaped(defs: Fielddefs, msgtype: str) -> bool:
    return _vec_field(defs, msgtype, "angular_velocity") and _vec_field(
        defs, msgtype, "linear_acceleration"
    )


def _is_mag_shaped(defs: Fielddefs, msgtype: str) -> bool:
    return _vec_field(defs, msgtype, "magnetic_field")


def _is_header(defs: Fielddefs, msgtype: str) -> bool:
    names = {f.name for f in _fields(defs, msgtype)}
    return "stamp" in names and "frame_id" in names


def _header_name(defs: Fielddefs, msgtype: str) -> str | None:
    for f in _fields(defs, msgtype):
        if f.kind == "msg" and _is_header(defs, f.type):
            return f.name
    return None


def _string_fields(defs: Fielddefs, msgtype: str) -> list[str]:
    return [f.name for f in _fields(defs, msgtype) if f.kind == "base" and f.type == "string"]


def _pick_raw(names: list[str], exclude: set[str]) -> str | None:
    cands = [n for n in names if n.lower() not in exclude]
    if not cands:
        return None
    for hint in _RAW_NAME_HINTS:
        for n in cands:
            if hint in n.lower():
                return n
    return cands[0] if len(cands) == 1 else None


@dataclass
class _Plan:
    """How to pull one role's columns out of a message type."""

    role: str  # "imu", "mag", "gps", "raw"
    header: str | None = None  # attribute path of the header used for stamps
    alt_header: str | None = None  # a second header (inner message) to fall back on
    imu: str = ""  # path prefix of the Imu-shaped part ("" = top level)
    mag: str | None = None  # path of the MagneticField-shaped part
    raw: str | None = None
    lat: str = ""
    lon: str = ""
    alt: str | None = None
    hdop: str | None = None
    status: str | None = None  # NavSatFix status.status
    getters: dict[str, Callable[[Any], Any]] = field(default_factory=dict)


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def plan_for(defs: Fielddefs, msgtype: str) -> _Plan | None:
    """Decide, from the type's structure alone, which role a message plays."""
    fields = _fields(defs, msgtype)
    top_header = _header_name(defs, msgtype)
    sub = {f.name: f.type for f in fields if f.kind == "msg"}

    # IMU: the message itself, or one of its fields, is Imu-shaped.
    imu_path: str | None = "" if _is_imu_shaped(defs, msgtype) else None
    if imu_path is None:
        imu_path = next((n for n, t in sub.items() if _is_imu_shaped(defs, t)), None)
    if imu_path is not None:
        plan = _Plan(role="imu", imu=imu_path, header=top_header)
        if imu_path:
            inner = _header_name(defs, sub[imu_path])
            plan.alt_header = _join(imu_path, inner) if inner else None
        if _is_mag_shaped(defs, msgtype):
            plan.mag = "magnetic_field"
        else:
            mag = next((n for n, t in sub.items() if _is_mag_shaped(defs, t)), None)
            plan.mag = _join(mag, "magnetic_field") if mag else None
        plan.raw = _pick_raw(_string_fields(defs, msgtype), exclude=set())
        return plan

    if _is_mag_shaped(defs, msgtype):
        return _Plan(role="mag", mag="magnetic_field", header=top_header)

    numeric = {f.name.lower(): f.name for f in fields if f.kind == "base" and f.type in _NUMERIC}
    strings = {f.name.lower(): f.name for f in fields if f.kind == "base" and f.type == "string"}
    if "latitude" in numeric and "longitude" in numeric:
        plan = _Plan(
            role="gps", header=top_header, lat=numeric["latitude"], lon=numeric["longitude"]
        )
        plan.alt = numeric.get("altitude") or strings.get("altitude")
        plan.hdop = numeric.get("hdop")
        status = next((n for n, t in sub.items() if "status" in n.lower()), None)
        if status and "status" in {f.name for f in _fields(defs, sub[status])}:
            plan.status = f"{status}.status"
        known = {"altitude", "letter", "utc", "zone", "frame_id"}
        plan.raw = _pick_raw(list(strings.values()), exclude=known)
        return plan

    non_header = [f for f in fields if f.name != top_header]
    if (
        top_header
        and len(non_header) == 1
        and non_header[0].kind == "base"
        and non_header[0].type == "string"
    ):
        return _Plan(role="raw", header=top_header, raw=non_header[0].name)
    return None


# ---------------------------------------------------------------------------------------
# Reading.


def _stamp_getter(path: str | None) -> Callable[[Any], int] | None:
    if path is None:
        return None
    get = attrgetter(path + ".stamp")

    def stamp(msg: Any) -> int:
        s = get(msg)
        return int(s.sec) * 1_000_000_000 + int(s.nanosec)

    return stamp


def _vec(get: Callable[[Any], Any]) -> Callable[[Any], tuple[float, float, float]]:
    def value(msg: Any) -> tuple[float, float, float]:
        v = get(msg)
        return (float(v.x), float(v.y), float(v.z))

    return value


def _number(value: Any) -> float:
    """A finite float from a number or a string such as ``"23.6,M"``; NaN when neither
    (``"abc"``, ``"inf,M"``: callers count those with :func:`_invalid_number`)."""
    if isinstance(value, str):
        head = value.strip().split(",")[0].strip()
        try:
            number = float(head)
        except ValueError:
            return math.nan
    else:
        number = float(value)
    return number if math.isfinite(number) else math.nan


def _invalid_number(value: Any) -> bool:
    """True for a value that is present but gives no finite number (not for an empty one)."""
    if isinstance(value, str) and not value.strip().split(",")[0].strip():
        return False
    return math.isnan(_number(value)) and not (isinstance(value, float) and math.isnan(value))


_ROS_STATUS_TO_FIX = {-1: 0, 0: 1, 1: 2, 2: 4}


class _Collector:
    """Accumulates one connection's columns, message by message (rosbags' objects)."""

    def __init__(self, plan: _Plan, origin: StreamOrigin) -> None:
        self.plan = plan
        self.origin = origin
        self.recv: list[int] = []
        self.header: list[int] = []
        self.alt_header: list[int] = []
        self.cols: dict[str, list[Any]] = {}
        self.get_header = _stamp_getter(plan.header)
        self.get_alt_header = _stamp_getter(plan.alt_header)
        g: dict[str, Callable[[Any], Any]] = {}
        for key, path in _value_paths(plan).items():
            g[key] = _vec(attrgetter(path)) if key in _VECTORS else attrgetter(path)
        self.getters = g
        for k in g:
            self.cols[k] = []
        self.undecodable = 0
        self.first_error = ""

    def add_data(self, recv_ns: int, data: bytes, deserialize: Callable[[bytes], Any]) -> None:
        """Deserialize and add one message; one that does not decode is counted, not added."""
        try:
            msg = deserialize(data)
        except _MESSAGE_ERRORS as err:
            self.undecodable += 1
            self.first_error = self.first_error or one_line(str(err)) or type(err).__name__
            return
        self.add(recv_ns, msg)

    def add(self, recv_ns: int, msg: Any) -> None:
        self.recv.append(recv_ns)
        if self.get_header:
            self.header.append(self.get_header(msg))
        if self.get_alt_header:
            self.alt_header.append(self.get_alt_header(msg))
        for k, get in self.getters.items():
            self.cols[k].append(get(msg))

    def native(self) -> NativeStream:
        """The stream; :class:`BagError` when more than a glitch's worth does not decode."""
        total = len(self.recv) + self.undecodable
        bad = self.undecodable
        if bad and (not self.recv or (bad > 2 and bad > MAX_UNDECODABLE_FRACTION * total)):
            o = self.origin
            raise BagError(
                f"{o.source}: cannot read the bag ({self.undecodable} of {total} messages on "
                f"{o.topic} do not decode, first: {self.first_error}); it may be corrupted or "
                "its message definitions wrong: copy it again, or check --msg-dir"
            )
        main = np.asarray(self.header, dtype=np.int64) if self.get_header else None
        alt = np.asarray(self.alt_header, dtype=np.int64) if self.get_alt_header else None
        recv = np.asarray(self.recv, dtype=np.int64)
        stream = _native(self.plan, self.origin, recv, _pick_header(main, alt), self.cols)
        if self.undecodable:
            stream.skipped["undecodable_dropped"] = self.undecodable
        return stream


_VECTORS = ("accel", "gyro", "mag")


def _value_paths(plan: _Plan) -> dict[str, str]:
    """``{column: attribute path}`` of the values a plan reads (vectors: the Vector3)."""
    p = plan
    paths: dict[str, str] = {}
    if p.role == "imu":
        paths["accel"] = _join(p.imu, "linear_acceleration")
        paths["gyro"] = _join(p.imu, "angular_velocity")
    if p.mag:
        paths["mag"] = p.mag
    if p.role == "gps":
        paths["lat"] = p.lat
        paths["lon"] = p.lon
        if p.alt:
            paths["alt"] = p.alt
        if p.hdop:
            paths["hdop"] = p.hdop
        if p.status:
            paths["status"] = p.status
    if p.raw:
        paths["raw"] = p.raw
    return paths


def _pick_header(
    main: np.ndarray[Any, np.dtype[np.int64]] | None,
    alt: np.ndarray[Any, np.dtype[np.int64]] | None,
) -> np.ndarray[Any, np.dtype[np.int64]] | None:
    """The outer header's stamps, unless the inner message's have fewer zeros."""
    if main is None:
        return alt
    if alt is not None and np.count_nonzero(main == 0) > np.count_nonzero(alt == 0):
        return alt
    return main


def _native(
    plan: _Plan,
    origin: StreamOrigin,
    recv: np.ndarray[Any, np.dtype[np.int64]],
    header: np.ndarray[Any, np.dtype[np.int64]] | None,
    c: dict[str, Any],
) -> NativeStream:
    """A native stream from one connection's columns (lists of values, or arrays)."""
    raw = [str(x) for x in c["raw"]] if "raw" in c else None
    raw_field = plan.raw or ""
    if plan.role == "imu":
        return NativeImu(
            origin=origin,
            recv_ns=recv,
            header_ns=header,
            accel=np.asarray(c["accel"], dtype=np.float64).reshape(-1, 3),
            gyro=np.asarray(c["gyro"], dtype=np.float64).reshape(-1, 3),
            mag=np.asarray(c["mag"], dtype=np.float64).reshape(-1, 3) if "mag" in c else None,
            raw=raw,
            raw_field=raw_field,
        )
    if plan.role == "mag":
        return NativeMag(
            origin=origin,
            recv_ns=recv,
            header_ns=header,
            mag=np.asarray(c["mag"], dtype=np.float64).reshape(-1, 3),
        )
    if plan.role == "gps":
        n = len(recv)
        notes = []
        alt_values = c.get("alt")
        if alt_values is not None and len(alt_values) and isinstance(alt_values[0], str):
            notes.append(
                f"altitude field '{plan.alt}' is a string (e.g. "
                f"{alt_values[0]!r}): its leading number is used"
            )
        invalid = [a for a in alt_values if _invalid_number(a)] if alt_values is not None else []
        if invalid:
            notes.append(
                f"altitude: {len(invalid)} values are not finite numbers (e.g. "
                f"{invalid[0]!r}); set to NaN (height unknown for those fixes)"
            )
        fix = (
            np.array([_ROS_STATUS_TO_FIX.get(int(s), -1) for s in c["status"]], np.int64)
            if "status" in c
            else np.full(n, -1, dtype=np.int64)
        )
        return NativeGps(
            origin=origin,
            recv_ns=recv,
            header_ns=header,
            lat_deg=np.asarray(c["lat"], dtype=np.float64),
            lon_deg=np.asarray(c["lon"], dtype=np.float64),
            alt_m=np.array([_number(a) for a in alt_values], dtype=np.float64)
            if alt_values is not None
            else np.full(n, np.nan),
            hdop=np.asarray(c["hdop"], dtype=np.float64) if "hdop" in c else np.full(n, np.nan),
            fix_quality=fix,
            invalid={"altitude_invalid": len(invalid)} if invalid else {},
            raw=raw,
            raw_field=raw_field,
            notes=notes,
        )
    return NativeRawLines(origin=origin, recv_ns=recv, header_ns=header, lines=raw or [])


# ---------------------------------------------------------------------------------------
# The columnar path: a whole connection at once (:mod:`gnss_ins.io.columnar`).


def _exact_floats(col: Any) -> np.ndarray[Any, np.dtype[np.float64]]:
    """A numeric column as float64, as ``float()`` of each value would give it."""
    if not isinstance(col, np.ndarray) or col.dtype.kind not in "fiu":
        raise FastPathError("not a numeric field")
    if col.dtype.kind in "iu" and col.dtype.itemsize > 4:  # may not be exact in float64
        raise FastPathError("a 64-bit integer field")
    return col.astype(np.float64)


def _stamp_column(
    cols: dict[str, Any], path: str | None
) -> np.ndarray[Any, np.dtype[np.int64]] | None:
    if path is None:
        return None
    sec, nsec = cols[f"{path}.stamp.sec"], cols[f"{path}.stamp.nanosec"]
    for col in (sec, nsec):
        if not isinstance(col, np.ndarray) or col.dtype.kind not in "iu" or col.dtype.itemsize > 4:
            raise FastPathError("a header stamp that is not 32-bit integers")
    out: np.ndarray[Any, np.dtype[np.int64]] = sec.astype(np.int64) * 1_000_000_000 + nsec.astype(
        np.int64
    )
    return out


def _wanted(plan: _Plan) -> list[str]:
    """The fields :func:`decode_columns` must return for a plan's columns."""
    want = [f"{h}.stamp.{f}" for h in (plan.header, plan.alt_header) if h for f in STAMP_FIELDS]
    for key, path in _value_paths(plan).items():
        want += [f"{path}.{a}" for a in "xyz"] if key in _VECTORS else [path]
    return want


def _columns_native(
    plan: _Plan,
    origin: StreamOrigin,
    recv: np.ndarray[Any, np.dtype[np.int64]],
    got: dict[str, Column],
) -> NativeStream:
    """A stream from :func:`decode_columns`' columns; :class:`FastPathError` if it can't."""
    cols: dict[str, Any] = {}
    for key, path in _value_paths(plan).items():
        if key in _VECTORS:
            cols[key] = np.column_stack([_exact_floats(got[f"{path}.{a}"]) for a in "xyz"])
        elif key == "raw" or (key == "alt" and isinstance(got[path], list)):
            cols[key] = got[path]
        elif key == "status":
            col = got[path]
            if not isinstance(col, np.ndarray) or col.dtype.kind not in "iu":
                raise FastPathError("a status that is not an integer")
            cols[key] = col.tolist()
        else:
            cols[key] = _exact_floats(got[path])
            if key == "alt":
                cols[key] = cols[key].tolist()
    header = _pick_header(_stamp_column(got, plan.header), _stamp_column(got, plan.alt_header))
    return _native(plan, origin, recv, header, cols)


def _columnar_native(
    plan: _Plan,
    origin: StreamOrigin,
    defs: Fielddefs,
    recv: np.ndarray[Any, np.dtype[np.int64]],
    batch: MessageBatch,
    cdr: bool,
    max_sequence: int,
) -> NativeStream:
    """Decode one connection with :func:`decode_columns`; :class:`FastPathError` if it can't."""
    want = _wanted(plan)
    got = decode_columns(defs, origin.msgtype, batch, cdr=cdr, want=want, max_sequence=max_sequence)
    return _columns_native(plan, origin, recv, got)


def _in_order(parts: list[dict[str, Column]], order: Int64Array) -> dict[str, Column]:
    """Columns decoded run by run (file order), joined and put in ``order``."""
    out: dict[str, Column] = {}
    for key in parts[0]:
        pieces = [p[key] for p in parts]
        if isinstance(pieces[0], list):
            flat = [x for piece in pieces for x in piece]
            out[key] = [flat[i] for i in order.tolist()]
        else:
            out[key] = np.concatenate(pieces)[order]
    return out


STAMP_FIELDS = ("sec", "nanosec")


@dataclass
class BagContents:
    """The streams found in one bag, and the topics that play no role."""

    streams: list[NativeStream]
    other_topics: list[str]


def _open_target(path: Path) -> Path:
    """The path rosbags should open: a ROS1 file, an mcap/db3 file, or a rosbag2 folder."""
    if path.is_dir():
        if (path / "metadata.yaml").exists():
            return path
        found = sorted(list(path.glob("*.mcap")) + list(path.glob("*.db3")))
        if len(found) == 1:
            return found[0]
        raise BagError(
            f"{path}: a folder without metadata.yaml and with {len(found)} bag files; "
            "give the .mcap/.db3 file itself"
        )
    return path


def _nearby_msg_dir(path: Path) -> Path | None:
    for parent in (path.parent, path.parent.parent):
        if (parent / "msg").is_dir():
            return parent / "msg"
    return None


_MESSAGE_ERRORS = (
    SerdeError,
    AnyReaderError,  # AnyReader.deserialize re-raises SerdeError as this
    UnicodeDecodeError,
    struct.error,
    ValueError,
    IndexError,
    OverflowError,
    MemoryError,
)
"""What deserializing one damaged message raises (e.g. a string that is not UTF-8)."""

MAX_UNDECODABLE_FRACTION = 0.01
"""Messages of one topic that may fail to decode (counted and dropped); more is an error."""

_READ_ERRORS = (
    AnyReaderError,
    Ros1ReaderError,
    Ros2ReaderError,
    SerdeError,
    TypesysError,
    struct.error,
    KeyError,
    IndexError,
    ValueError,
    EOFError,
    OSError,
    OverflowError,  # mcap: a damaged record length seeks past any file (found by fuzzing)
    AssertionError,  # ROS1: rosbags asserts that a chunk's index matches its messages
    MemoryError,  # a damaged length field asks for more memory than there is
    apsw.Error,  # sqlite3 bags: a damaged database page (e.g. apsw.NoMemError)
)
"""What a damaged bag makes rosbags (or this module's fast paths) raise.

Found by inverting 1-64 bytes at random places of mcap, ROS1 and sqlite3 bags
(``tests/io/test_damaged_bags.py``).
"""


def one_line(text: str, limit: int = 300) -> str:
    """``text`` on one line (a YAML parser's message spans several), at most ``limit`` chars."""
    flat = " ".join(text.split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


def read_bag(
    path: Path,
    msg_dirs: Sequence[Path] = (),
    topics: dict[str, str] | None = None,
    *,
    fast: bool = True,
) -> BagContents:
    """Read every stream of one bag into native streams.

    Three ways, each tried only when the one before could not be sure of the result; all
    give the same streams (``tests/io/test_bagread_fast.py``):

    1. ROS1 bags: :mod:`gnss_ins.io.ros1raw` reads the index and the raw messages, and
       :mod:`gnss_ins.io.columnar` decodes each connection at once;
    2. any bag: rosbags' reader yields the raw messages, decoded per connection as in 1;
    3. the reference: rosbags deserializes every message (also the one that reports damage).

    Args:
        path: a ROS1 ``.bag`` file, a ROS2 ``.mcap`` or ``.db3`` file, or a rosbag2 folder.
        msg_dirs: folders with ``<pkg>/msg/*.msg`` for bags without definitions.
        topics: optional ``{role: topic}`` to read only the chosen topic for a role
            (other candidates of that role are then listed as unused).
        fast: False reads the reference way (3) only.

    Raises:
        BagError: unreadable, truncated or empty bag, or missing message definitions.
    """
    target = _open_target(path)
    is_ros1 = target.suffix == ".bag"
    store = get_typestore(Stores.ROS1_NOETIC if is_ros1 else Stores.ROS2_HUMBLE)
    if msg_dirs:
        store.register(register_msg_dirs(msg_dirs, [] if is_ros1 else _bag_msgtypes(target)))
    chosen = topics or {}
    if fast and is_ros1 and target.is_file():
        with contextlib.suppress(FastPathError, *_READ_ERRORS):
            return _read_ros1_raw(path, target, chosen)
    if fast:
        with (
            contextlib.suppress(FastPathError, *_READ_ERRORS),
            AnyReader([target], default_typestore=store) as reader,
        ):
            return _read_open(path, reader, chosen, batched=True)
    try:
        with AnyReader([target], default_typestore=store) as reader:
            return _read_open(path, reader, chosen, batched=False)
    except BagError:
        raise
    except FileNotFoundError:
        raise BagError(f"{path}: no such file or folder") from None
    except _READ_ERRORS as err:
        detail = one_line(str(err)) or type(err).__name__
        repair = (
            "rosbag reindex"
            if is_ros1
            else "mcap recover"
            if target.suffix == ".mcap" or any(target.glob("*.mcap"))
            else "ros2 bag reindex"
        )
        raise BagError(
            f"{path}: cannot read the bag ({detail}); it may be truncated or corrupted: "
            f"copy it again, or repair it ({repair})"
        ) from None


class _Conn(Protocol):
    """What planning needs of a connection (rosbags' or :mod:`gnss_ins.io.ros1raw`'s)."""

    @property
    def id(self) -> int: ...
    @property
    def topic(self) -> str: ...
    @property
    def msgtype(self) -> str: ...


C = TypeVar("C", bound=_Conn)


def _plan_all(
    path: Path, connections: Sequence[C], defs: Fielddefs, topics: dict[str, str]
) -> tuple[list[tuple[C, _Plan]], list[str], list[str]]:
    """(connections that play a role with their plans, unused topics, missing types)."""
    planned: list[tuple[C, _Plan]] = []
    other: list[str] = []
    missing: list[str] = []
    for conn in connections:
        if conn.msgtype not in defs:
            missing.append(f"{conn.topic} ({conn.msgtype})")
            continue
        try:
            plan = plan_for(defs, conn.msgtype)
        except KeyError as err:
            missing.append(f"{conn.topic} ({conn.msgtype} needs {err})")
            continue
        if plan is None:
            other.append(f"{conn.topic} ({conn.msgtype})")
            continue
        chosen = topics.get(plan.role)
        if chosen is not None and chosen != conn.topic:
            other.append(f"{conn.topic} ({conn.msgtype}, {plan.role} not chosen)")
            continue
        planned.append((conn, plan))
    return planned, other, missing


def _missing_error(path: Path, missing: list[str]) -> BagError:
    near = _nearby_msg_dir(path)
    hint = f" (a msg folder exists at {near})" if near else ""
    return BagError(
        f"{path}: no message definition for {', '.join(missing)}; the bag does not embed "
        f"its types: pass --msg-dir DIR with DIR/<pkg>/msg/<Type>.msg or DIR/<Type>.msg{hint}"
    )


def _one_by_one(
    plan: _Plan,
    origin: StreamOrigin,
    recv: np.ndarray[Any, np.dtype[np.int64]],
    batch: MessageBatch,
    deserialize: Callable[[bytes], Any],
) -> NativeStream:
    collector = _Collector(plan, origin)
    for i, stamp in enumerate(recv.tolist()):
        collector.add_data(stamp, batch.message(i), deserialize)
    return collector.native()


def _ros1_typestore(connections: Sequence[Ros1Connection]) -> Typestore:
    """The typestore AnyReader builds for a ROS1 bag: its embedded definitions, checked."""
    types: dict[str, Any] = {}
    digests: dict[str, str] = {}
    for conn in connections:
        types.update(get_types_from_msg(conn.msgdef, conn.msgtype))
        if conn.md5sum:
            digests[conn.msgtype] = conn.md5sum
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    for msgtype, digest in digests.items():
        if store.generate_msgdef(msgtype)[1] != digest:
            raise FastPathError(f"{msgtype}: md5sum mismatch")
    return store


def _decode_runs(
    bag: Ros1Bag, planned: Sequence[tuple[Ros1Connection, _Plan]], store: Typestore
) -> dict[int, dict[str, Column] | None]:
    """Each planned connection's columns in rosbags' order, decoded a run of chunks at a
    time (only the columns are kept); None for a connection the columnar decoder cannot
    take."""
    wants = {c.id: (c.msgtype, _wanted(p)) for c, p in planned if len(bag.recv_ns[c.id])}
    parts: dict[int, list[dict[str, Column]] | None] = {i: [] for i in wants}
    for segment in bag.segments():
        for conn_id, (msgtype, want) in wants.items():
            mine, batch = parts[conn_id], segment.get(conn_id)
            if mine is None or batch is None:
                continue
            try:
                mine.append(
                    decode_columns(
                        store.fielddefs,
                        msgtype,
                        batch,
                        cdr=False,
                        want=want,
                        max_sequence=store.max_sequence_length,
                    )
                )
            except FastPathError:
                parts[conn_id] = None
    return {i: _in_order(p, bag.order[i]) if p else None for i, p in parts.items()}


def _read_ros1_raw(path: Path, target: Path, topics: dict[str, str]) -> BagContents:
    """Way 1 of :func:`read_bag`: no rosbags reader at all."""
    bag = read_ros1(target)
    if not bag.connections:
        raise FastPathError("no connections")
    store = _ros1_typestore(bag.connections)
    planned, other, missing = _plan_all(path, bag.connections, store.fielddefs, topics)
    if missing or not any(len(r) for r in bag.recv_ns.values()):
        raise FastPathError("missing definitions or no messages: rosbags reports those")
    decoded = _decode_runs(bag, planned, store)
    streams: list[NativeStream] = []
    for conn, plan in planned:
        recv = bag.recv_ns[conn.id]
        if not len(recv):
            continue
        origin = StreamOrigin(str(path), conn.topic, conn.msgtype)
        got = decoded[conn.id]
        try:
            if got is None:
                raise FastPathError("decoded message by message")
            streams.append(_columns_native(plan, origin, recv, got))
        except FastPathError:
            deserialize = functools.partial(store.deserialize_ros1, typename=conn.msgtype)
            streams.append(_one_by_one(plan, origin, recv, bag.batch(conn.id), deserialize))
    return BagContents(streams, other)


def _read_open(
    path: Path, reader: AnyReader, topics: dict[str, str], *, batched: bool
) -> BagContents:
    defs: Fielddefs = reader.typestore.fielddefs
    planned, other, missing = _plan_all(path, reader.connections, defs, topics)
    if missing:
        raise _missing_error(path, missing)
    if reader.message_count == 0:
        raise BagError(f"{path}: the bag holds no messages; record again or pick another file")
    conns = [c for c, _ in planned]
    if not batched:
        collectors = {
            c.id: _Collector(p, StreamOrigin(str(path), c.topic, c.msgtype)) for c, p in planned
        }
        for conn, stamp, data in reader.messages(connections=conns):
            deserialize = functools.partial(reader.deserialize, typ=conn.msgtype)
            collectors[conn.id].add_data(int(stamp), data, deserialize)
        return BagContents(
            [c.native() for c in collectors.values() if c.recv or c.undecodable], other
        )

    stamps: dict[int, list[int]] = {c.id: [] for c in conns}
    datas: dict[int, list[bytes]] = {c.id: [] for c in conns}
    for conn, stamp, data in reader.messages(connections=conns):
        stamps[conn.id].append(int(stamp))
        datas[conn.id].append(bytes(data))
    streams: list[NativeStream] = []
    for conn, plan in planned:
        if not stamps[conn.id]:
            continue
        origin = StreamOrigin(str(path), conn.topic, conn.msgtype)
        recv = np.asarray(stamps[conn.id], dtype=np.int64)
        batch = MessageBatch.from_messages(datas[conn.id])
        try:
            stream = _columnar_native(
                plan, origin, defs, recv, batch, reader.is2, reader.typestore.max_sequence_length
            )
        except FastPathError:
            deserialize = functools.partial(reader.deserialize, typ=conn.msgtype)
            stream = _one_by_one(plan, origin, recv, batch, deserialize)
        streams.append(stream)
    return BagContents(streams, other)
