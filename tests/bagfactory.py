"""Write small ROS1 bags shaped like the lab's recordings, for reader tests."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from gnss_ins.io.lines import format_gga, format_vnymr

VECTORNAV_MSG = """std_msgs/Header header
sensor_msgs/Imu imu
sensor_msgs/MagneticField mag_field
string vnymr_read
"""
GPS_MSG = """std_msgs/Header header
float64 latitude
float64 longitude
float64 altitude
float64 utm_easting
float64 utm_northing
int64 zone
string letter
float64 hdop
string gpgga_read
"""
GPS_MSG_TEXT_ALT = GPS_MSG.replace("float64 altitude", "string altitude")
T0_NS = 1_711_303_746_000_000_000


@dataclass
class ImuRow:
    recv_ns: int
    header_ns: int
    accel_frd: tuple[float, float, float] = (0.05, 0.1, -9.81)
    gyro_frd: tuple[float, float, float] = (0.001, -0.002, 0.0005)
    mag_gauss: tuple[float, float, float] = (0.21, 0.02, -0.48)
    raw: str | None = None  # None: a valid line built from the values


@dataclass
class GpsRow:
    recv_ns: int
    header_ns: int
    lat_deg: float = 42.3370
    lon_deg: float = -71.0897
    alt_m: float = 10.0
    hdop: float = 1.2
    raw: str | None = None
    alt_text: str | None = None  # with LabBag.alt_as_text: the altitude string (else "10.0,M")


@dataclass
class LabBag:
    imu: list[ImuRow] = field(default_factory=list)
    gps: list[GpsRow] = field(default_factory=list)
    imu_topics: tuple[str, ...] = ("/imu",)
    extra_string_topic: bool = False
    alt_as_text: bool = False  # the altitude field is a string, as some teams' drivers wrote


def lab_rows(n_imu: int = 200, n_gps: int = 5, rate_hz: float = 40.0) -> LabBag:
    """A car at rest: 40 Hz IMU rows and 1 Hz GPS rows with valid raw lines."""
    rng = np.random.default_rng(7)
    bag = LabBag()
    for i in range(n_imu):
        t = T0_NS + round(i * 1e9 / rate_hz)
        noise = rng.normal(0, 0.01, 3)
        accel = (round(0.05 + noise[0], 3), round(0.1 + noise[1], 3), round(-9.81 + noise[2], 3))
        bag.imu.append(ImuRow(t + 300_000, t, accel_frd=accel))
    for k in range(n_gps):
        t = T0_NS + k * 1_000_000_000 + 500_000_000
        bag.gps.append(GpsRow(t + 200_000, t))
    return bag


def imu_raw(row: ImuRow) -> str:
    return format_vnymr((10.0, 0.5, -1.0), row.mag_gauss, row.accel_frd, row.gyro_frd)


def gps_raw(row: GpsRow) -> str:
    utc = (row.header_ns / 1e9) % 86400
    return format_gga(utc, row.lat_deg, row.lon_deg, 1, 9, row.hdop, row.alt_m, minute_decimals=6)


def write_lab_bag(path: Path, bag: LabBag) -> Path:
    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg(VECTORNAV_MSG, "vn_driver/msg/Vectornav"))
    gps_msg = GPS_MSG_TEXT_ALT if bag.alt_as_text else GPS_MSG
    ts.register(get_types_from_msg(gps_msg, "gps_driver/msg/Customgps"))
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Vec, Quat = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]

    def header(ns: int) -> Any:
        return Header(seq=0, stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="imu1")

    zeros = np.zeros(9)
    with Writer(path) as w:
        conns = [
            w.add_connection(t, "vn_driver/msg/Vectornav", typestore=ts) for t in bag.imu_topics
        ]
        gps_conn = w.add_connection("/gps", "gps_driver/msg/Customgps", typestore=ts)
        str_conn = (
            w.add_connection("/note", "std_msgs/msg/String", typestore=ts)
            if bag.extra_string_topic
            else None
        )
        msgs: list[tuple[int, Any, bytes]] = []
        for r in bag.imu:
            imu = T["sensor_msgs/msg/Imu"](
                header=header(0),
                orientation=Quat(x=0, y=0, z=0, w=1),
                orientation_covariance=zeros,
                angular_velocity=Vec(*r.gyro_frd),
                angular_velocity_covariance=zeros,
                linear_acceleration=Vec(*r.accel_frd),
                linear_acceleration_covariance=zeros,
            )
            mag = T["sensor_msgs/msg/MagneticField"](
                header=header(0), magnetic_field=Vec(*r.mag_gauss), magnetic_field_covariance=zeros
            )
            raw = imu_raw(r) if r.raw is None else r.raw
            msg = T["vn_driver/msg/Vectornav"](
                header=header(r.header_ns), imu=imu, mag_field=mag, vnymr_read=raw
            )
            data = ts.serialize_ros1(msg, "vn_driver/msg/Vectornav")
            msgs.extend((r.recv_ns, c, data) for c in conns)
        for g in bag.gps:
            raw = gps_raw(g) if g.raw is None else g.raw
            msg = T["gps_driver/msg/Customgps"](
                header=header(g.header_ns),
                latitude=g.lat_deg,
                longitude=g.lon_deg,
                altitude=(g.alt_text if g.alt_text is not None else f"{g.alt_m},M")
                if bag.alt_as_text
                else g.alt_m,
                utm_easting=0.0,
                utm_northing=0.0,
                zone=19,
                letter="T",
                hdop=g.hdop,
                gpgga_read=raw,
            )
            msgs.append((g.recv_ns, gps_conn, ts.serialize_ros1(msg, "gps_driver/msg/Customgps")))
        if str_conn is not None:
            note = ts.serialize_ros1(T["std_msgs/msg/String"](data="hello"), "std_msgs/msg/String")
            msgs.append((T0_NS, str_conn, note))
        for t, c, data in sorted(msgs, key=lambda m: m[0]):
            w.write(c, t, data)
    return path
