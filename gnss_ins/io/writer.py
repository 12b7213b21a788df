"""Write a :class:`~gnss_ins.recording.Recording` as a bag of standard ROS messages.

:func:`write_bag` writes a whole recording (the simulator and the demo);
:class:`BagStreamWriter` writes the same topics message by message (the recorder). The bag
is a ROS1 ``.bag`` file, or a ROS2 bag folder stored as mcap or sqlite3, and always embeds
every message definition (including our one custom type), so any ROS tool, and
``rosbags.highlevel.AnyReader`` without a default typestore, can read it.

Topics, each written only when its series exists (a raw topic only when there are raw lines):

* ``/imu/data``, ``sensor_msgs/msg/Imu``: body FLU specific force (m/s²) and rate (rad/s);
  orientation ``enu_R_flu`` (x, y, z, w) from the attitude sample of the same stamp, else
  identity with orientation_covariance[0] = -1 (REP 145: no orientation).
* ``/imu/mag``, ``sensor_msgs/msg/MagneticField``: body FLU, tesla.
* ``/gps/fix``, ``sensor_msgs/msg/NavSatFix``: latitude, longitude, and altitude as the
  series holds it (above mean sea level, as GGA gives it, although NavSatFix documents
  the ellipsoid); status from the GGA fix quality; position covariance from hdop.
* ``/imu/raw`` and ``/gps/raw``, ``gnss_ins_msgs/msg/RawLine``: the ``$VNYMR`` line of each
  IMU sample and the GGA sentence of each fix that has one.

Every header stamp and every bag receive time is the sample's ``stamp_ns``. Accelerometer,
gyro and magnetometer covariances are all zero ("unknown" in sensor_msgs).

The position covariance is diagonal, with a horizontal standard deviation of
``hdop * UERE_M`` and a vertical one twice that (GNSS vertical error is typically 1.5-2
times the horizontal), and type APPROXIMATED; it is all zero, type UNKNOWN, when hdop is
NaN.
"""

from __future__ import annotations

import contextlib
import heapq
import math
import shutil
import sqlite3
import struct
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from gnss_ins.conventions import NS_PER_S, enu_R_flu_from_vn_ypr, quat_xyzw_from_matrix
from gnss_ins.errors import OutputError, OutputWriteError
from gnss_ins.series import FIX_UNKNOWN

if TYPE_CHECKING:
    from rosbags.typesys.store import Msg, Typestore

    from gnss_ins.recording import Recording
    from gnss_ins.series import AttitudeSeries, GnssSeries, ImuSeries, MagSeries

RAW_LINE_MSGTYPE = "gnss_ins_msgs/msg/RawLine"
RAW_LINE_MSGDEF = "std_msgs/Header header\nstring line\n"
"""Our one custom type: a sensor's raw line with the stamp of its sample."""

FORMATS = ("ros1", "mcap", "sqlite3")
"""``ros1``: a ``.bag`` file; ``mcap`` and ``sqlite3``: a ROS2 bag folder in that storage."""

TF_MSGTYPE = "tf2_msgs/msg/TFMessage"
TF_MSGDEF = "geometry_msgs/TransformStamped[] transforms\n"
"""``/tf``'s message (tf2_msgs/TFMessage), registered where the type store lacks it."""

IMU_FRAME_ID = "imu_link"
GPS_FRAME_ID = "gps_link"
UERE_M = 2.5
"""User equivalent range error, m: horizontal standard deviation = hdop * UERE_M."""

# GGA fix quality -> sensor_msgs/NavSatStatus.status. Unknown (-1) and the unlisted qualities
# (3 PPS, 7 manual, 8 simulation) count as a plain fix; 6 (dead reckoning) is no GNSS fix.
_NAVSAT_STATUS = {0: -1, 1: 0, 2: 1, 4: 2, 5: 2, 6: -1, FIX_UNKNOWN: 0}
_NAVSAT_STATUS_DEFAULT = 0
_SERVICE_GPS = 1
_COVARIANCE_TYPE_UNKNOWN = 0
_COVARIANCE_TYPE_APPROXIMATED = 1


def write_bag(
    recording: Recording, path: Path, fmt: str = "ros1", *, overwrite: bool = False
) -> None:
    """Write the recording's series as a bag (topics and types: see the module docstring).

    Args:
        recording: the series to write; at least one must be present.
        path: the ``.bag`` file for ``ros1``; the bag folder (no ``.bag`` suffix) for
            ``mcap`` and ``sqlite3``. Its parent folder must exist.
        fmt: one of :data:`FORMATS`.
        overwrite: replace ``path`` if it exists (only once the new bag is complete).

    Raises:
        OutputError: unknown ``fmt``, a path that does not suit it, ``path`` exists and
            ``overwrite`` is False, its folder is missing, or the recording is empty.
        Exception: whatever failed while writing, re-raised after the partial output has
            been removed (an existing ``path`` is then left as it was).
    """
    path = Path(path)
    _check_target(path, fmt, overwrite)
    if all(s is None for s in (recording.imu, recording.mag, recording.gnss)):
        raise OutputError(f"nothing to write to {path}: the recording has no IMU, mag or GPS")
    write_topics(path, fmt, lambda msgs: _topics(recording, msgs), overwrite=overwrite)


def write_topics(
    path: Path,
    fmt: str,
    make_topics: Callable[[BagMessages], list[BagTopic]],
    *,
    overwrite: bool = False,
) -> None:
    """Write the topics ``make_topics`` builds (with this format's messages) as one bag.

    The bag is written in a hidden staging folder beside ``path`` and moved into place when
    complete; its messages are merged by stamp, and each message's receive time is its
    stamp. ``path``, ``fmt`` and ``overwrite`` as for :func:`write_bag` (whose topics are
    built this way); every message definition is embedded.
    """
    path = Path(path)
    _check_target(path, fmt, overwrite)
    ros1 = fmt == "ros1"
    typestore = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_JAZZY)
    typestore.register(get_types_from_msg(RAW_LINE_MSGDEF, RAW_LINE_MSGTYPE))
    if TF_MSGTYPE not in typestore.types:  # ROS1 noetic's store has no tf2_msgs
        typestore.register(get_types_from_msg(TF_MSGDEF, TF_MSGTYPE))
    topics = make_topics(BagMessages(typestore))

    # Write into a hidden staging folder beside the target, then move the result in place.
    staging = _staging_dir(path)
    try:
        tmp = staging / path.name
        try:
            if ros1:
                _write_ros1(tmp, topics, typestore)
            else:
                plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
                _write_ros2(tmp, topics, typestore, plugin)
        except WRITE_ERRORS as err:
            raise OutputWriteError(
                f"cannot write {path} ({_why(err)}); nothing was left there"
            ) from err
        _move_into_place(tmp, path)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


WRITE_ERRORS = (OSError, sqlite3.Error)
"""What writing a bag raises when the disk is full or the folder went away (sqlite3: "database
or disk is full")."""


def _why(err: BaseException) -> str:
    """The reason of a write error, without Python's ``[Errno 28]`` decoration."""
    if isinstance(err, OSError) and err.strerror:
        return err.strerror[0].lower() + err.strerror[1:]
    return str(err)


def _staging_dir(path: Path) -> Path:
    """A new hidden ``.<name>.<random>.partial`` folder beside ``path``.

    Raises:
        OutputError: the folder of ``path`` cannot be written (read-only, no permission,
            full).
    """
    try:
        return Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent))
    except OSError as err:
        raise OutputError(
            f"cannot write in {path.parent} ({_why(err)}); choose a folder you may write to "
            "that has room"
        ) from err


def _move_into_place(tmp: Path, path: Path) -> None:
    """Move the finished ``tmp`` to ``path``, replacing what :func:`_check_target` allowed.

    Raises:
        OutputError: the move failed; ``tmp`` is left where it is, named in the message.
    """
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)  # a ROS2 bag folder (checked); a file is replaced atomically
        tmp.replace(path)
    except OSError as err:
        raise OutputError(
            f"cannot move the finished bag to {path} ({_why(err)}); it is {tmp}: move it yourself"
        ) from err


def _check_target(path: Path, fmt: str, overwrite: bool) -> None:
    if fmt not in FORMATS:
        raise OutputError(f"unknown bag format {fmt!r}; expected one of {', '.join(FORMATS)}")
    if fmt == "ros1" and path.suffix != ".bag":
        raise OutputError(f"a ros1 bag must be a file ending in .bag, got {path}")
    if fmt != "ros1" and path.suffix == ".bag":
        raise OutputError(
            f"a {fmt} bag is a ROS2 bag folder, which must not end in .bag (readers take "
            f".bag for ROS1), got {path}; drop the suffix"
        )
    parent = path.parent
    existing = next((p for p in (parent, *parent.parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise OutputError(f"{existing} is not a folder, so {path} cannot be made in it")
    if not parent.is_dir():
        raise OutputError(f"the folder of {path} does not exist; create it first")
    if path.exists() or path.is_symlink():
        if not overwrite:
            raise OutputError(
                f"{path} exists already; choose another name, or pass --overwrite to replace it"
            )
        if path.is_dir() and any(path.iterdir()) and not (path / "metadata.yaml").is_file():
            raise OutputError(
                f"{path} is a folder but not a ROS2 bag (no metadata.yaml); it is never "
                "replaced: choose another name"
            )
        if not path.is_dir() and not path.is_file():
            raise OutputError(
                f"{path} is not a file (a device or a pipe?); a bag must be a file or a folder "
                "of its own: choose another name"
            )


@dataclass
class BagTopic:
    """One topic of a bag: its name, message type, and its (stamp_ns, message) in order."""

    name: str
    msgtype: str
    # (stamp_ns, message), stamps increasing; a ROS1 message may come serialised already
    messages: Iterator[tuple[int, Msg | bytes]]


def _topics(recording: Recording, msgs: BagMessages) -> list[BagTopic]:
    topics: list[BagTopic] = []
    if (imu := recording.imu) is not None:
        topics.append(
            BagTopic("/imu/data", "sensor_msgs/msg/Imu", msgs.imu(imu, recording.attitude))
        )
        if any(imu.raw):
            topics.append(
                BagTopic(
                    "/imu/raw", RAW_LINE_MSGTYPE, msgs.raw(imu.stamp_ns, imu.raw, IMU_FRAME_ID)
                )
            )
    if recording.mag is not None:
        topics.append(
            BagTopic("/imu/mag", "sensor_msgs/msg/MagneticField", msgs.mag(recording.mag))
        )
    if (gnss := recording.gnss) is not None:
        topics.append(BagTopic("/gps/fix", "sensor_msgs/msg/NavSatFix", msgs.navsat(gnss)))
        if any(gnss.raw):
            topics.append(
                BagTopic(
                    "/gps/raw", RAW_LINE_MSGTYPE, msgs.raw(gnss.stamp_ns, gnss.raw, GPS_FRAME_ID)
                )
            )
    return topics


def _in_time_order(topics: list[BagTopic]) -> Iterator[tuple[int, int, Msg | bytes]]:
    """(stamp_ns, topic index, message) of all topics, merged by stamp."""

    def tagged(
        i: int, messages: Iterator[tuple[int, Msg | bytes]]
    ) -> Iterator[tuple[int, int, Msg | bytes]]:
        for stamp_ns, msg in messages:
            yield stamp_ns, i, msg

    streams = [tagged(i, t.messages) for i, t in enumerate(topics)]
    return heapq.merge(*streams, key=lambda item: (item[0], item[1]))


def _write_ros1(path: Path, topics: list[BagTopic], typestore: Typestore) -> None:
    with Ros1Writer(path) as writer:
        conns = [writer.add_connection(t.name, t.msgtype, typestore=typestore) for t in topics]
        for stamp_ns, i, msg in _in_time_order(topics):
            data = (
                msg if isinstance(msg, bytes) else typestore.serialize_ros1(msg, topics[i].msgtype)
            )
            writer.write(conns[i], stamp_ns, data)


def _write_ros2(
    path: Path, topics: list[BagTopic], typestore: Typestore, plugin: StoragePlugin
) -> None:
    # Both metadata versions rosbags writes (8, 9) store the definitions: mcap as schema
    # records, sqlite3 in its message_definitions table (database schema 4).
    with Ros2Writer(path, version=Ros2Writer.VERSION_LATEST, storage_plugin=plugin) as writer:
        conns = [writer.add_connection(t.name, t.msgtype, typestore=typestore) for t in topics]
        for stamp_ns, i, msg in _in_time_order(topics):
            writer.write(conns[i], stamp_ns, typestore.serialize_cdr(msg, topics[i].msgtype))


class BagMessages:
    """Builds the messages of one typestore (ROS1 headers have ``seq``, ROS2 ones do not).

    ``types`` holds the typestore's message classes by name (``nav_msgs/msg/Odometry``, ...).
    For ROS1 (``header_has_seq``) the high-rate topics (:meth:`imu`, :meth:`mag`, :meth:`raw`)
    come as serialised bytes, packed for all messages at once (:func:`_ros1_fixed`,
    :func:`_ros1_raw`); the other topics and ROS2 as messages for the typestore to serialise.
    """

    def __init__(self, typestore: Typestore) -> None:
        self.types = typestore.types
        _, header_fields = typestore.fielddefs["std_msgs/msg/Header"]
        self.header_has_seq = any(name == "seq" for name, _ in header_fields)

    def header(self, stamp_ns: int, frame_id: str, seq: int) -> Msg:
        sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
        stamp = self.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
        if self.header_has_seq:
            return self.types["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id=frame_id)
        return self.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def vector3(self, v: NDArray[np.float64]) -> Msg:
        x, y, z = (float(c) for c in v)
        return self.types["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)

    def imu(
        self, imu: ImuSeries, attitude: AttitudeSeries | None
    ) -> Iterator[tuple[int, Msg | bytes]]:
        quat, has_att = _orientation_at(imu.stamp_ns, attitude)
        if self.header_has_seq:  # ROS1: every message packed at once (_ros1_fixed)
            cov = np.zeros((len(imu), 9))
            cov[~has_att, 0] = -1.0  # orientation unknown where the attitude has none
            zeros = np.zeros((len(imu), 9))
            blocks = [quat, cov, imu.gyro_radps, zeros, imu.accel_mps2, zeros]
            yield from _ros1_fixed(imu.stamp_ns, IMU_FRAME_ID, blocks)
            return
        quaternion = self.types["geometry_msgs/msg/Quaternion"]
        no_orientation = np.zeros(9)
        no_orientation[0] = -1.0
        unknown = np.zeros(9)
        for i, stamp in enumerate(imu.stamp_ns.tolist()):
            x, y, z, w = (float(c) for c in quat[i])
            yield (
                stamp,
                self.types["sensor_msgs/msg/Imu"](
                    header=self.header(stamp, IMU_FRAME_ID, i),
                    orientation=quaternion(x=x, y=y, z=z, w=w),
                    orientation_covariance=unknown if has_att[i] else no_orientation,
                    angular_velocity=self.vector3(imu.gyro_radps[i]),
                    angular_velocity_covariance=unknown,
                    linear_acceleration=self.vector3(imu.accel_mps2[i]),
                    linear_acceleration_covariance=unknown,
                ),
            )

    def mag(self, mag: MagSeries) -> Iterator[tuple[int, Msg | bytes]]:
        if self.header_has_seq:
            yield from _ros1_fixed(
                mag.stamp_ns, IMU_FRAME_ID, [mag.field_t, np.zeros((len(mag), 9))]
            )
            return
        unknown = np.zeros(9)
        for i, stamp in enumerate(mag.stamp_ns.tolist()):
            yield (
                stamp,
                self.types["sensor_msgs/msg/MagneticField"](
                    header=self.header(stamp, IMU_FRAME_ID, i),
                    magnetic_field=self.vector3(mag.field_t[i]),
                    magnetic_field_covariance=unknown,
                ),
            )

    def navsat(self, gnss: GnssSeries) -> Iterator[tuple[int, Msg]]:
        status_type = self.types["sensor_msgs/msg/NavSatStatus"]
        for i, stamp in enumerate(gnss.stamp_ns.tolist()):
            quality = int(gnss.fix_quality[i])
            status = _NAVSAT_STATUS.get(quality, _NAVSAT_STATUS_DEFAULT)
            hdop = float(gnss.hdop[i])
            if np.isfinite(hdop):
                var_h_m2 = (hdop * UERE_M) ** 2
                cov = np.diag([var_h_m2, var_h_m2, 4.0 * var_h_m2]).ravel()
                cov_type = _COVARIANCE_TYPE_APPROXIMATED
            else:
                cov, cov_type = np.zeros(9), _COVARIANCE_TYPE_UNKNOWN
            yield (
                stamp,
                self.types["sensor_msgs/msg/NavSatFix"](
                    header=self.header(stamp, GPS_FRAME_ID, i),
                    status=status_type(status=status, service=_SERVICE_GPS),
                    latitude=float(gnss.lat_deg[i]),
                    longitude=float(gnss.lon_deg[i]),
                    altitude=float(gnss.alt_m[i]),
                    position_covariance=cov,
                    position_covariance_type=cov_type,
                ),
            )

    def raw(
        self, stamp_ns: NDArray[np.int64], lines: tuple[str, ...], frame_id: str
    ) -> Iterator[tuple[int, Msg | bytes]]:
        if self.header_has_seq:
            yield from _ros1_raw(stamp_ns, lines, frame_id)
            return
        seq = 0
        for stamp, line in zip(stamp_ns.tolist(), lines, strict=True):
            if line:
                header = self.header(stamp, frame_id, seq)
                yield stamp, self.types[RAW_LINE_MSGTYPE](header=header, line=line)
                seq += 1


def _ros1_fixed(
    stamp_ns: NDArray[np.int64], frame_id: str, blocks: list[NDArray[np.float64]]
) -> Iterator[tuple[int, bytes]]:
    """ROS1 messages of a header (seq = index, stamp, ``frame_id``) then float64 fields, the
    columns of ``blocks`` (each (N, k)) in order, as ``serialize_ros1`` writes them
    (little-endian, packed, fixed arrays without a length): all N packed in one array."""
    fid = frame_id.encode("utf-8")
    header = [("seq", "<u4"), ("sec", "<u4"), ("nsec", "<u4"), ("flen", "<u4")]
    fields: list[Any] = [*header, ("frame", f"S{len(fid)}")]  # std_msgs/Header
    fields += [(f"b{k}", "<f8", (b.shape[1],)) for k, b in enumerate(blocks)]
    out = np.zeros(len(stamp_ns), dtype=np.dtype(fields))
    sec, nsec = np.divmod(stamp_ns, NS_PER_S)
    out["seq"], out["sec"], out["nsec"] = np.arange(len(stamp_ns)), sec, nsec
    out["flen"], out["frame"] = len(fid), fid
    for k, b in enumerate(blocks):
        out[f"b{k}"] = b
    data, size = out.tobytes(), out.dtype.itemsize
    for i, stamp in enumerate(stamp_ns.tolist()):
        yield stamp, data[i * size : (i + 1) * size]


def _ros1_raw(
    stamp_ns: NDArray[np.int64], lines: tuple[str, ...], frame_id: str
) -> Iterator[tuple[int, bytes]]:
    """ROS1 ``RawLine`` messages (header, then the line as uint32 length + UTF-8) of the
    non-empty lines, seq counting those written."""
    fid = frame_id.encode("utf-8")
    seq = 0
    for stamp, line in zip(stamp_ns.tolist(), lines, strict=True):
        if line:
            sec, nsec = divmod(stamp, NS_PER_S)
            text = line.encode("utf-8")
            head = struct.pack("<IIII", seq, sec, nsec, len(fid))
            yield stamp, head + fid + struct.pack("<I", len(text)) + text
            seq += 1


def _orientation_at(
    stamp_ns: NDArray[np.int64], attitude: AttitudeSeries | None
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Quaternions (x, y, z, w) of ``enu_R_flu`` at each stamp, and where the attitude has one.

    Stamps without an attitude sample of exactly the same stamp get the identity.
    """
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (len(stamp_ns), 1))
    if attitude is None or len(attitude) == 0:
        return quat, np.zeros(len(stamp_ns), dtype=np.bool_)
    j = np.minimum(np.searchsorted(attitude.stamp_ns, stamp_ns), len(attitude) - 1)
    found = attitude.stamp_ns[j] == stamp_ns
    jf = j[found]
    enu_R_flu = enu_R_flu_from_vn_ypr(
        attitude.yaw_deg[jf], attitude.pitch_deg[jf], attitude.roll_deg[jf]
    )
    quat[found] = quat_xyzw_from_matrix(enu_R_flu)
    return quat, found


# ---------------------------------------------------------------------------------------
# Streaming: the recorder's writer, one message at a time.

GPS_VEL_TOPIC = "/gps/vel"
GPS_TIME_TOPIC = "/gps/time_reference"
TOPIC_TYPES = {
    "/imu/data": "sensor_msgs/msg/Imu",
    "/imu/mag": "sensor_msgs/msg/MagneticField",
    "/gps/fix": "sensor_msgs/msg/NavSatFix",
    "/imu/raw": RAW_LINE_MSGTYPE,
    "/gps/raw": RAW_LINE_MSGTYPE,
    GPS_VEL_TOPIC: "geometry_msgs/msg/TwistStamped",
    GPS_TIME_TOPIC: "sensor_msgs/msg/TimeReference",
}
"""Every topic a bag of ours may hold, and its type (the first five are :func:`write_bag`'s)."""

Vec3 = tuple[float, float, float]
QuatXyzw = tuple[float, float, float, float]


def enu_q_flu_from_vn_ypr(yaw_deg: float, pitch_deg: float, roll_deg: float) -> QuatXyzw:
    """The unit quaternion (x, y, z, w), w >= 0, of ``enu_R_flu`` from VN-100 yaw/pitch/roll.

    The same rotation :func:`write_bag` writes for an attitude sample (3-2-1 Euler angles of
    the FRD sensor frame relative to NED, see
    :func:`gnss_ins.conventions.enu_R_flu_from_vn_ypr`), for one sample.
    """
    enu_R_flu = enu_R_flu_from_vn_ypr(yaw_deg, pitch_deg, roll_deg)
    x, y, z, w = (float(c) for c in quat_xyzw_from_matrix(enu_R_flu[np.newaxis])[0])
    return x, y, z, w


class BagStreamWriter:
    """Write a bag message by message, as a recording arrives; always closed complete.

    The topics, types, frames and stamps are those of :func:`write_bag` (see the module
    docstring), so the reader (:func:`gnss_ins.io.load.load_recording`) and any ROS tool
    read the result the same way. Two topics only a live GNSS receiver fills are added:

    * ``/gps/vel``, ``geometry_msgs/msg/TwistStamped``: ``twist.linear.x`` east and
      ``.y`` north (m/s) from the RMC speed and course over ground (as ROS's
      ``nmea_navsat_driver`` publishes it);
    * ``/gps/time_reference``, ``sensor_msgs/msg/TimeReference``: the receiver's UTC time of
      the fix (RMC date and time) against the host stamp of the sentence.

    A topic's connection is added with its first message, so the bag only names topics
    that hold data. The bag is written in a hidden staging folder beside ``path`` and moved
    to ``path`` by :meth:`close`, so ``path`` never holds a half-written bag. Use it as a
    context manager: leaving the block, even by an exception (Ctrl-C, a lost device, a
    failed parse upstream), closes the bag with every message written so far.

    Per-topic stamps should increase (the recorder guarantees it); messages of different
    topics may come in any order: every reader merges topics by time.
    """

    def __init__(self, path: Path | str, fmt: str = "ros1", *, overwrite: bool = False) -> None:
        """Check the target and open the staging bag.

        Args:
            path: as for :func:`write_bag`: a ``.bag`` file for ``ros1``, a bag folder (no
                ``.bag`` suffix) for ``mcap`` and ``sqlite3``; its parent must exist.
            fmt: one of :data:`FORMATS`.
            overwrite: replace an existing ``path`` when the bag is closed.

        Raises:
            OutputError: as :func:`write_bag` (format, suffix, existing path, missing folder).
        """
        self.path = Path(path)
        self.fmt = fmt
        self.overwrite = overwrite
        _check_target(self.path, fmt, overwrite)
        ros1 = fmt == "ros1"
        self._ros1 = ros1
        self._typestore = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_JAZZY)
        self._typestore.register(get_types_from_msg(RAW_LINE_MSGDEF, RAW_LINE_MSGTYPE))
        self._msgs = BagMessages(self._typestore)
        self._types = self._typestore.types
        self.staging_dir = _staging_dir(self.path)
        """Hidden folder beside ``path`` holding the bag until :meth:`close` moves it."""
        self._tmp = self.staging_dir / self.path.name
        self._writer: Ros1Writer | Ros2Writer
        try:
            if ros1:
                self._writer = Ros1Writer(self._tmp)
            else:
                plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
                self._writer = Ros2Writer(
                    self._tmp, version=Ros2Writer.VERSION_LATEST, storage_plugin=plugin
                )
            self._writer.open()
        except WRITE_ERRORS as err:
            shutil.rmtree(self.staging_dir, ignore_errors=True)
            raise OutputError(f"cannot start {self.path} ({_why(err)}); nothing was left") from err
        except BaseException:
            shutil.rmtree(self.staging_dir, ignore_errors=True)
            raise
        self._conns: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        """Messages written per topic."""
        self._closed = False
        self._zeros9 = np.zeros(9)
        self._no_orientation = np.zeros(9)
        self._no_orientation[0] = -1.0

    def __enter__(self) -> BagStreamWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        if exc_type is not None and not self.counts:
            self.abort()  # nothing to keep; let the original exception through
            return
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed

    def _write(self, topic: str, stamp_ns: int, msg: Msg) -> None:
        if self._closed:
            raise OutputError(f"{self.path} is closed; no more messages can be written to it")
        msgtype = TOPIC_TYPES[topic]
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=self._typestore)
            self._conns[topic] = conn
        if self._ros1:
            data = self._typestore.serialize_ros1(msg, msgtype)
        else:
            data = self._typestore.serialize_cdr(msg, msgtype)
        try:
            self._writer.write(conn, int(stamp_ns), data)
        except WRITE_ERRORS as err:
            raise OutputWriteError(f"cannot write {self.path} ({_why(err)})") from err
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def _header(self, topic: str, stamp_ns: int, frame_id: str) -> Msg:
        return self._msgs.header(stamp_ns, frame_id, self.counts.get(topic, 0))

    def _vector3(self, v: Vec3) -> Msg:
        return self._types["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def write_imu(
        self,
        stamp_ns: int,
        accel_mps2: Vec3,
        gyro_radps: Vec3,
        enu_q_flu: QuatXyzw | None = None,
    ) -> None:
        """One ``/imu/data`` message.

        Args:
            stamp_ns: host stamp, ns since the epoch (header and receive time).
            accel_mps2: specific force in body FLU, m/s².
            gyro_radps: angular rate in body FLU, rad/s.
            enu_q_flu: orientation ``enu_R_flu`` as (x, y, z, w), e.g. from
                :func:`enu_q_flu_from_vn_ypr`; None writes the identity flagged as absent
                (orientation_covariance[0] = -1, REP 145).
        """
        x, y, z, w = enu_q_flu if enu_q_flu is not None else (0.0, 0.0, 0.0, 1.0)
        msg = self._types["sensor_msgs/msg/Imu"](
            header=self._header("/imu/data", stamp_ns, IMU_FRAME_ID),
            orientation=self._types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
            orientation_covariance=self._zeros9 if enu_q_flu is not None else self._no_orientation,
            angular_velocity=self._vector3(gyro_radps),
            angular_velocity_covariance=self._zeros9,
            linear_acceleration=self._vector3(accel_mps2),
            linear_acceleration_covariance=self._zeros9,
        )
        self._write("/imu/data", stamp_ns, msg)

    def write_mag(self, stamp_ns: int, field_t: Vec3) -> None:
        """One ``/imu/mag`` message: the field in body FLU, tesla."""
        msg = self._types["sensor_msgs/msg/MagneticField"](
            header=self._header("/imu/mag", stamp_ns, IMU_FRAME_ID),
            magnetic_field=self._vector3(field_t),
            magnetic_field_covariance=self._zeros9,
        )
        self._write("/imu/mag", stamp_ns, msg)

    def write_fix(
        self,
        stamp_ns: int,
        lat_deg: float,
        lon_deg: float,
        alt_m: float,
        fix_quality: int,
        hdop: float,
        vdop: float = math.nan,
    ) -> None:
        """One ``/gps/fix`` message (status and covariance as :func:`write_bag`).

        Args:
            lat_deg, lon_deg: WGS-84 degrees, north and east positive.
            alt_m: metres above mean sea level, as GGA gives it.
            fix_quality: the GGA fix indicator.
            hdop: horizontal dilution of precision, NaN when unknown (covariance UNKNOWN).
            vdop: vertical dilution (from GSA); when finite the vertical standard deviation
                is ``vdop * UERE_M`` instead of twice the horizontal one.
        """
        status = _NAVSAT_STATUS.get(int(fix_quality), _NAVSAT_STATUS_DEFAULT)
        if math.isfinite(hdop):
            var_h_m2 = (hdop * UERE_M) ** 2
            var_v_m2 = (vdop * UERE_M) ** 2 if math.isfinite(vdop) else 4.0 * var_h_m2
            cov = np.diag([var_h_m2, var_h_m2, var_v_m2]).ravel()
            cov_type = _COVARIANCE_TYPE_APPROXIMATED
        else:
            cov, cov_type = self._zeros9, _COVARIANCE_TYPE_UNKNOWN
        msg = self._types["sensor_msgs/msg/NavSatFix"](
            header=self._header("/gps/fix", stamp_ns, GPS_FRAME_ID),
            status=self._types["sensor_msgs/msg/NavSatStatus"](status=status, service=_SERVICE_GPS),
            latitude=float(lat_deg),
            longitude=float(lon_deg),
            altitude=float(alt_m),
            position_covariance=cov,
            position_covariance_type=cov_type,
        )
        self._write("/gps/fix", stamp_ns, msg)

    def write_velocity(self, stamp_ns: int, east_mps: float, north_mps: float) -> None:
        """One ``/gps/vel`` message: horizontal velocity over ground, ENU, m/s."""
        twist = self._types["geometry_msgs/msg/Twist"](
            linear=self._vector3((east_mps, north_mps, 0.0)),
            angular=self._vector3((0.0, 0.0, 0.0)),
        )
        msg = self._types["geometry_msgs/msg/TwistStamped"](
            header=self._header(GPS_VEL_TOPIC, stamp_ns, GPS_FRAME_ID), twist=twist
        )
        self._write(GPS_VEL_TOPIC, stamp_ns, msg)

    def write_time_reference(self, stamp_ns: int, utc_ns: int, source: str = "gps") -> None:
        """One ``/gps/time_reference`` message: receiver UTC ``utc_ns`` seen at ``stamp_ns``."""
        sec, nanosec = divmod(int(utc_ns), NS_PER_S)
        msg = self._types["sensor_msgs/msg/TimeReference"](
            header=self._header(GPS_TIME_TOPIC, stamp_ns, GPS_FRAME_ID),
            time_ref=self._types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
            source=source,
        )
        self._write(GPS_TIME_TOPIC, stamp_ns, msg)

    def write_raw(self, role: str, stamp_ns: int, line: str) -> None:
        """One raw line: ``role`` "imu" (``/imu/raw``) or "gps" (``/gps/raw``)."""
        if role not in ("imu", "gps"):
            raise ValueError(f"raw line role must be 'imu' or 'gps', got {role!r}")
        topic = f"/{role}/raw"
        frame_id = IMU_FRAME_ID if role == "imu" else GPS_FRAME_ID
        msg = self._types[RAW_LINE_MSGTYPE](
            header=self._header(topic, stamp_ns, frame_id), line=line
        )
        self._write(topic, stamp_ns, msg)

    def close(self) -> Path:
        """Finish the bag (index, metadata) and move it to ``path``; idempotent.

        Returns:
            ``path``.

        Raises:
            OutputWriteError: the bag cannot be finished (a full disk): it stays unfinished
                in :attr:`staging_dir`.
            OutputError: nothing was written (the staging folder is removed and no bag is
                left), or ``path`` appeared meanwhile and ``overwrite`` is False, or the
                move failed (the complete bag is then left in :attr:`staging_dir`, named
                in the message).
        """
        if self._closed:
            return self.path
        self._closed = True
        if not self.counts:
            self._abort_writer()
            shutil.rmtree(self.staging_dir, ignore_errors=True)
            raise OutputError(f"no message was written, so no bag was left at {self.path}")
        try:
            self._writer.close()
        except WRITE_ERRORS as err:
            self._abort_writer()  # release the file; the bag stays unfinished
            raise OutputWriteError(
                f"cannot finish {self.path} ({_why(err)}); the unfinished bag is in "
                f"{self.staging_dir}"
            ) from err
        if (self.path.exists() or self.path.is_symlink()) and not self.overwrite:
            raise OutputError(
                f"{self.path} appeared while recording and is not replaced; the complete bag "
                f"is {self._tmp}: move it where you want it"
            )
        _move_into_place(self._tmp, self.path)
        shutil.rmtree(self.staging_dir, ignore_errors=True)
        return self.path

    def _abort_writer(self) -> None:
        with contextlib.suppress(Exception):  # nothing of value is left to save: best effort
            self._writer.abort()

    def abandon(self) -> None:
        """Give the unfinished bag up to free its space, keeping the staging folder.

        For a writer that failed (a full disk): the bag file (or ROS2 bag folder) in
        :attr:`staging_dir` is closed unfinished and removed; whatever else the caller keeps
        in that folder (the recorder's journal) stays. Nothing is ever moved to ``path``.
        """
        if not self._closed:
            self._closed = True
            self._abort_writer()
        if self._tmp.is_dir() and not self._tmp.is_symlink():
            shutil.rmtree(self._tmp, ignore_errors=True)
        else:
            self._tmp.unlink(missing_ok=True)

    def abort(self) -> None:
        """Drop the bag: nothing is left at ``path`` or in the staging folder."""
        if not self._closed:
            self._closed = True
            self._abort_writer()
        shutil.rmtree(self.staging_dir, ignore_errors=True)
