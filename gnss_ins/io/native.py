"""Streams as a recording holds them, before any decision: the readers' common output.

Bag and CSV readers turn each stream they find into one of these, in the sensor's own
frame and units (which are not known yet) and with every time base the file offers.
:mod:`gnss_ins.io.assemble` then decides units, frame and time base, cross-checks raw lines,
and produces the plain series of :mod:`gnss_ins.series`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


@dataclass
class StreamOrigin:
    """Where a stream came from: file, topic (or CSV column group) and message type."""

    source: str
    topic: str
    msgtype: str

    def label(self) -> str:
        return f"{self.source}:{self.topic} ({self.msgtype})"


@dataclass
class NativeImu:
    """IMU samples as recorded (frame, units unknown).

    ``recv_ns`` is the bag receive time (or the CSV's logging time column); ``header_ns``
    the message's own header stamp, None when the layout has none. ``mag`` is set when
    the same message carries the magnetometer (the lab's composite message), in unknown
    units. ``ypr_deg`` is the sensor's yaw/pitch/roll when a layout keeps them as columns.
    """

    origin: StreamOrigin
    recv_ns: NDArray[np.int64]
    header_ns: NDArray[np.int64] | None
    accel: NDArray[np.float64]
    gyro: NDArray[np.float64]
    mag: NDArray[np.float64] | None = None
    ypr_deg: NDArray[np.float64] | None = None
    raw: list[str] | None = None
    raw_field: str = ""
    skipped: dict[str, int] = field(default_factory=dict)


@dataclass
class NativeMag:
    """A stand-alone magnetometer stream (e.g. ``sensor_msgs/MagneticField``)."""

    origin: StreamOrigin
    recv_ns: NDArray[np.int64]
    header_ns: NDArray[np.int64] | None
    mag: NDArray[np.float64]
    skipped: dict[str, int] = field(default_factory=dict)


@dataclass
class NativeGps:
    """GPS fixes as recorded. NaN where a field is absent or empty; fix -1 when unknown."""

    origin: StreamOrigin
    recv_ns: NDArray[np.int64]
    header_ns: NDArray[np.int64] | None
    lat_deg: NDArray[np.float64]
    lon_deg: NDArray[np.float64]
    alt_m: NDArray[np.float64]
    hdop: NDArray[np.float64]
    fix_quality: NDArray[np.int64]
    raw: list[str] | None = None
    raw_field: str = ""
    skipped: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    invalid: dict[str, int] = field(default_factory=dict)  # fields set to NaN, messages kept


@dataclass
class NativeRawLines:
    """A stream carrying only raw sensor lines (header + one string)."""

    origin: StreamOrigin
    recv_ns: NDArray[np.int64]
    header_ns: NDArray[np.int64] | None
    lines: list[str]
    skipped: dict[str, int] = field(default_factory=dict)


NativeStream = NativeImu | NativeMag | NativeGps | NativeRawLines
