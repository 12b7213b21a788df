"""Write a :class:`~gnss_ins.recording.Recording` as a bag of standard ROS messages.

One function, :func:`write_bag`, used by the recorder, the simulator and the demo. The bag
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

import heapq
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from gnss_ins.conventions import NS_PER_S, enu_R_flu_from_vn_ypr
from gnss_ins.errors import OutputError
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

    ros1 = fmt == "ros1"
    typestore = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_JAZZY)
    typestore.register(get_types_from_msg(RAW_LINE_MSGDEF, RAW_LINE_MSGTYPE))
    topics = _topics(recording, _Messages(typestore))

    # Write into a hidden staging folder beside the target, then move the result in place.
    staging = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent))
    try:
        tmp = staging / path.name
        if ros1:
            _write_ros1(tmp, topics, typestore)
        else:
            plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
            _write_ros2(tmp, topics, typestore, plugin)
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)  # overwrite=True was checked; a file is replaced atomically
        tmp.replace(path)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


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
    if (path.exists() or path.is_symlink()) and not overwrite:
        raise OutputError(
            f"{path} exists already; pass overwrite=True to replace it, or choose another name"
        )
    if not path.parent.is_dir():
        raise OutputError(f"the folder of {path} does not exist; create it first")


@dataclass
class _Topic:
    name: str
    msgtype: str
    messages: Iterator[tuple[int, Msg]]  # (stamp_ns, message), stamps increasing


def _topics(recording: Recording, msgs: _Messages) -> list[_Topic]:
    topics: list[_Topic] = []
    if (imu := recording.imu) is not None:
        topics.append(_Topic("/imu/data", "sensor_msgs/msg/Imu", msgs.imu(imu, recording.attitude)))
        if any(imu.raw):
            topics.append(
                _Topic("/imu/raw", RAW_LINE_MSGTYPE, msgs.raw(imu.stamp_ns, imu.raw, IMU_FRAME_ID))
            )
    if recording.mag is not None:
        topics.append(_Topic("/imu/mag", "sensor_msgs/msg/MagneticField", msgs.mag(recording.mag)))
    if (gnss := recording.gnss) is not None:
        topics.append(_Topic("/gps/fix", "sensor_msgs/msg/NavSatFix", msgs.navsat(gnss)))
        if any(gnss.raw):
            topics.append(
                _Topic(
                    "/gps/raw", RAW_LINE_MSGTYPE, msgs.raw(gnss.stamp_ns, gnss.raw, GPS_FRAME_ID)
                )
            )
    return topics


def _in_time_order(topics: list[_Topic]) -> Iterator[tuple[int, int, Msg]]:
    """(stamp_ns, topic index, message) of all topics, merged by stamp."""

    def tagged(i: int, messages: Iterator[tuple[int, Msg]]) -> Iterator[tuple[int, int, Msg]]:
        for stamp_ns, msg in messages:
            yield stamp_ns, i, msg

    streams = [tagged(i, t.messages) for i, t in enumerate(topics)]
    return heapq.merge(*streams, key=lambda item: (item[0], item[1]))


def _write_ros1(path: Path, topics: list[_Topic], typestore: Typestore) -> None:
    with Ros1Writer(path) as writer:
        conns = [writer.add_connection(t.name, t.msgtype, typestore=typestore) for t in topics]
        for stamp_ns, i, msg in _in_time_order(topics):
            writer.write(conns[i], stamp_ns, typestore.serialize_ros1(msg, topics[i].msgtype))


def _write_ros2(
    path: Path, topics: list[_Topic], typestore: Typestore, plugin: StoragePlugin
) -> None:
    # Both metadata versions rosbags writes (8, 9) store the definitions: mcap as schema
    # records, sqlite3 in its message_definitions table (database schema 4).
    with Ros2Writer(path, version=Ros2Writer.VERSION_LATEST, storage_plugin=plugin) as writer:
        conns = [writer.add_connection(t.name, t.msgtype, typestore=typestore) for t in topics]
        for stamp_ns, i, msg in _in_time_order(topics):
            writer.write(conns[i], stamp_ns, typestore.serialize_cdr(msg, topics[i].msgtype))


class _Messages:
    """Builds the messages of one typestore (ROS1 headers have ``seq``, ROS2 ones do not)."""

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

    def imu(self, imu: ImuSeries, attitude: AttitudeSeries | None) -> Iterator[tuple[int, Msg]]:
        quat, has_att = _orientation_at(imu.stamp_ns, attitude)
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

    def mag(self, mag: MagSeries) -> Iterator[tuple[int, Msg]]:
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
    ) -> Iterator[tuple[int, Msg]]:
        seq = 0
        for stamp, line in zip(stamp_ns.tolist(), lines, strict=True):
            if line:
                header = self.header(stamp, frame_id, seq)
                yield stamp, self.types[RAW_LINE_MSGTYPE](header=header, line=line)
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
    quat[found] = _quat_xyzw_from_matrix(enu_R_flu)
    return quat, found


def _quat_xyzw_from_matrix(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternions (x, y, z, w), w >= 0, of rotation matrices of shape (N, 3, 3).

    Shepperd's method: each row is computed from the largest of the trace and the diagonal
    elements, so it stays accurate near 180° rotations.
    """
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    d21, d02, d10 = R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]
    s01, s02, s12 = R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1]
    trace = m00 + m11 + m22
    candidates = np.stack(
        [  # each row: the quaternion scaled by 4w, 4x, 4y or 4z
            np.stack([d21, d02, d10, 1.0 + trace], axis=1),
            np.stack([1.0 + m00 - m11 - m22, s01, s02, d21], axis=1),
            np.stack([s01, 1.0 - m00 + m11 - m22, s12, d02], axis=1),
            np.stack([s02, s12, 1.0 - m00 - m11 + m22, d10], axis=1),
        ]
    )
    best = np.argmax(np.stack([trace, m00, m11, m22], axis=1), axis=1)
    q: NDArray[np.float64] = candidates[best, np.arange(len(R))]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1.0
    return q
