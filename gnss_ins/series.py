"""Plain sample series: what every reader produces and every estimator consumes.

All series are frozen dataclasses of numpy arrays (nothing heavier than numpy is imported
here). Frames and units follow :mod:`gnss_ins.conventions`: body FLU, SI, tesla, integer
nanosecond stamps, strictly increasing within a series. ``raw`` keeps the sensor's own
line for each sample (``""`` where the recording has none), so a parse can always be
checked against its source.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FIX_UNKNOWN = -1
"""``fix_quality`` when the recording does not say (no GGA line, no status)."""


def _check_len(name: str, n: int, **arrays: NDArray[np.generic] | tuple[str, ...]) -> None:
    for key, arr in arrays.items():
        if len(arr) != n:
            raise ValueError(f"{name}.{key} has {len(arr)} rows, expected {n} (one per stamp)")


def _check_stamps(name: str, stamp_ns: NDArray[np.int64]) -> None:
    if stamp_ns.dtype != np.int64 or stamp_ns.ndim != 1:
        raise ValueError(f"{name}.stamp_ns must be a 1-D int64 array, got {stamp_ns.dtype}")
    if stamp_ns.size > 1 and np.any(np.diff(stamp_ns) <= 0):
        i = int(np.argmax(np.diff(stamp_ns) <= 0))
        raise ValueError(
            f"{name}.stamp_ns must increase strictly; row {i + 1} ({stamp_ns[i + 1]}) "
            f"follows {stamp_ns[i]}"
        )


def _check_vec3(name: str, key: str, arr: NDArray[np.float64]) -> None:
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name}.{key} must have shape (N, 3), got {arr.shape}")


@dataclass(frozen=True, eq=False)
class ImuSeries:
    """Accelerometer and gyro samples in body FLU.

    Attributes:
        stamp_ns: (N,) int64, ns since the Unix epoch.
        accel_mps2: (N, 3) specific force, m/s² (at rest z ≈ +9.8).
        gyro_radps: (N, 3) angular rate, rad/s.
        raw: N sensor lines (``$VNYMR...``), ``""`` where absent.
    """

    stamp_ns: NDArray[np.int64]
    accel_mps2: NDArray[np.float64]
    gyro_radps: NDArray[np.float64]
    raw: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        _check_stamps("ImuSeries", self.stamp_ns)
        _check_vec3("ImuSeries", "accel_mps2", self.accel_mps2)
        _check_vec3("ImuSeries", "gyro_radps", self.gyro_radps)
        if not self.raw:
            object.__setattr__(self, "raw", ("",) * len(self.stamp_ns))
        _check_len(
            "ImuSeries",
            len(self.stamp_ns),
            accel_mps2=self.accel_mps2,
            gyro_radps=self.gyro_radps,
            raw=self.raw,
        )

    def __len__(self) -> int:
        return len(self.stamp_ns)


@dataclass(frozen=True, eq=False)
class MagSeries:
    """Magnetometer samples in body FLU, tesla (uncalibrated: hard/soft iron included)."""

    stamp_ns: NDArray[np.int64]
    field_t: NDArray[np.float64]

    def __post_init__(self) -> None:
        _check_stamps("MagSeries", self.stamp_ns)
        _check_vec3("MagSeries", "field_t", self.field_t)
        _check_len("MagSeries", len(self.stamp_ns), field_t=self.field_t)

    def __len__(self) -> int:
        return len(self.stamp_ns)


@dataclass(frozen=True, eq=False)
class GnssSeries:
    """GNSS fixes of the antenna.

    Attributes:
        stamp_ns: (N,) int64.
        lat_deg, lon_deg: (N,) WGS-84 degrees (north, east positive).
        alt_m: (N,) metres above mean sea level (as GGA gives it); NaN where absent.
        fix_quality: (N,) int GGA fix indicator (0 none, 1 GPS, 2 DGPS, 4 RTK fixed,
            5 RTK float, 6 dead reckoning); ``FIX_UNKNOWN`` (-1) where not recorded.
        hdop: (N,) horizontal dilution of precision; NaN where absent.
        num_sats: (N,) satellites used; -1 where absent.
        raw: N sentences (``$GPGGA...``), ``""`` where absent.
    """

    stamp_ns: NDArray[np.int64]
    lat_deg: NDArray[np.float64]
    lon_deg: NDArray[np.float64]
    alt_m: NDArray[np.float64]
    fix_quality: NDArray[np.int64]
    hdop: NDArray[np.float64]
    num_sats: NDArray[np.int64]
    raw: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        _check_stamps("GnssSeries", self.stamp_ns)
        if not self.raw:
            object.__setattr__(self, "raw", ("",) * len(self.stamp_ns))
        _check_len(
            "GnssSeries",
            len(self.stamp_ns),
            lat_deg=self.lat_deg,
            lon_deg=self.lon_deg,
            alt_m=self.alt_m,
            fix_quality=self.fix_quality,
            hdop=self.hdop,
            num_sats=self.num_sats,
            raw=self.raw,
        )

    def __len__(self) -> int:
        return len(self.stamp_ns)


@dataclass(frozen=True, eq=False)
class AttitudeSeries:
    """The sensor's own attitude estimate (VN-100 AHRS), as the sensor states it.

    3-2-1 Euler angles of the FRD sensor frame relative to NED, yaw from magnetic north
    (see :func:`gnss_ins.conventions.enu_R_flu_from_vn_ypr` to get ``enu_R_body``).
    """

    stamp_ns: NDArray[np.int64]
    yaw_deg: NDArray[np.float64]
    pitch_deg: NDArray[np.float64]
    roll_deg: NDArray[np.float64]

    def __post_init__(self) -> None:
        _check_stamps("AttitudeSeries", self.stamp_ns)
        _check_len(
            "AttitudeSeries",
            len(self.stamp_ns),
            yaw_deg=self.yaw_deg,
            pitch_deg=self.pitch_deg,
            roll_deg=self.roll_deg,
        )

    def __len__(self) -> int:
        return len(self.stamp_ns)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A trajectory of the IMU: what estimators produce and the simulator's truth.

    Attributes:
        stamp_ns: (N,) int64.
        enu_m: (N, 3) IMU position in the local ENU frame of the origin below.
        lat_deg, lon_deg, alt_m: (N,) the same positions, geodetic.
        vel_enu_mps: (N, 3) IMU velocity in ENU.
        heading_deg: (N,) body x clockwise from true north, [0, 360).
        pitch_deg, roll_deg: (N,) nose-up and right-side-down positive.
        origin: (lat_deg, lon_deg, alt_m) of the ENU origin.
    """

    stamp_ns: NDArray[np.int64]
    enu_m: NDArray[np.float64]
    lat_deg: NDArray[np.float64]
    lon_deg: NDArray[np.float64]
    alt_m: NDArray[np.float64]
    vel_enu_mps: NDArray[np.float64]
    heading_deg: NDArray[np.float64]
    pitch_deg: NDArray[np.float64]
    roll_deg: NDArray[np.float64]
    origin: tuple[float, float, float]

    def __post_init__(self) -> None:
        _check_stamps("Trajectory", self.stamp_ns)
        _check_vec3("Trajectory", "enu_m", self.enu_m)
        _check_vec3("Trajectory", "vel_enu_mps", self.vel_enu_mps)
        _check_len(
            "Trajectory",
            len(self.stamp_ns),
            enu_m=self.enu_m,
            lat_deg=self.lat_deg,
            lon_deg=self.lon_deg,
            alt_m=self.alt_m,
            vel_enu_mps=self.vel_enu_mps,
            heading_deg=self.heading_deg,
            pitch_deg=self.pitch_deg,
            roll_deg=self.roll_deg,
        )

    def __len__(self) -> int:
        return len(self.stamp_ns)
