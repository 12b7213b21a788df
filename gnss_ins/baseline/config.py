"""The baseline's configuration: ``configs/baseline.toml`` loaded into frozen dataclasses.

One file configures ``gnss-ins calibrate`` and ``gnss-ins baseline``. It is a superset of
``configs/default.toml``: the ``[read]`` and ``[stationary]`` sections mean the same there,
so any file valid for ``inspect`` is valid here. Unknown keys and bad values are
:class:`~gnss_ins.errors.ConfigError`\\ s naming the file and the key (via
:func:`gnss_ins.config.dataclass_from_dict`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gnss_ins.calib.config import CalibConfig
from gnss_ins.config import ReadConfig, StationaryConfig, dataclass_from_dict, read_toml

SIGNED: dict[str, Any] = {"signed": True}


@dataclass(frozen=True)
class YawConfig:
    """Heading: magnetometer, gyro and the complementary filter.

    Both filters are first-order Butterworth, run forwards and backwards (zero phase); the
    high-pass is one minus the low-pass at its cut-off. With equal cut-offs the two add up
    to exactly one at every frequency (a true complementary filter): the magnetometer sets
    the heading below the cut-off, the gyro above it.
    """

    mag_lowpass_hz: float = field(default=0.002, metadata={"min": 1e-5})
    gyro_highpass_hz: float = field(default=0.002, metadata={"min": 1e-5})
    # True heading = magnetic + declination: from the World Magnetic Model at the first fix
    # and the drive's date ("wmm"), or declination_deg as given ("config").
    declination: str = field(default="wmm", metadata={"choices": ("wmm", "config")})
    declination_deg: float = field(default=0.0, metadata=SIGNED)
    # The car's forward axis in the IMU frame (degrees, counter-clockwise about z up):
    # estimated from the accelerometer on straight stretches ("estimate") or given ("config").
    mount_yaw: str = field(default="estimate", metadata={"choices": ("estimate", "config")})
    mount_yaw_deg: float = field(default=0.0, metadata=SIGNED)
    straight_max_rate_degps: float = 3.0  # |yaw rate| below this counts as straight


@dataclass(frozen=True)
class VelocityConfig:
    """Forward velocity from the accelerometer, corrected on stationary intervals."""

    moving_min_speed_mps: float = 1.0  # slower than this does not count as driving
    # Cut this much from both ends of every stationary interval before using it (the rest
    # test's centred window marks the first and last half window of motion as rest).
    rest_trim_s: float = 1.0
    # ... and keep only the part where the low-passed horizontal acceleration stays this
    # close to the interval's median (a smooth straight start passes the rest test).
    rest_accel_tol_mps2: float = 0.1
    rest_min_s: float = 0.5  # shorter quiet stretches are not used as rest


@dataclass(frozen=True)
class DynamicsConfig:
    """ω·Ẋ against the observed lateral acceleration, and x_c."""

    lowpass_hz: float = field(default=0.5, metadata={"min": 0.01})  # accel and rate filter
    min_speed_mps: float = 2.0  # samples slower than this are left out
    velocity: str = field(default="imu", metadata={"choices": ("imu", "gps")})  # Ẋ from
    se_lag_s: float = 10.0  # residual correlation allowed for in x_c's standard error


@dataclass(frozen=True)
class GpsConfig:
    """Which fixes are used, and how they are compared."""

    min_fix_quality: int = 1  # fixes below are left out (counted); -1 (unknown) is kept
    max_gap_s: float = 2.5  # between fixes further apart, dead reckoning bridges the gap
    gate_m: float = 10.0  # a fix this far from dead reckoning since the last one is left out
    gate_mps: float = 1.0  # ... the gate grows by this much per second since the last fix
    course_min_speed_mps: float = 3.0  # GPS course (heading check) only above this speed
    # The fixes' stamps are late (receiver and USB latency): "estimate" finds the lag from
    # GPS speed changes against the IMU's forward acceleration; "config" uses latency_s.
    latency: str = field(default="estimate", metadata={"choices": ("estimate", "config")})
    latency_s: float = field(default=0.0, metadata=SIGNED)


@dataclass(frozen=True)
class DeadReckoningConfig:
    """Dead reckoning: alignment with GPS and the 2-m time."""

    straight_min_s: float = 6.0  # first straight segment used for the heading alignment
    straight_min_speed_mps: float = 3.0
    apply_scale: bool = False  # multiply the speed by the GPS / DR distance ratio
    within_m: float = 2.0  # the "within 2 m of GPS" radius


@dataclass(frozen=True)
class OutputConfig:
    """What the run folder holds."""

    rate_hz: float = field(default=10.0, metadata={"min": 1.0})  # trajectory.csv rows per s


@dataclass(frozen=True)
class BaselineConfig:
    """The whole baseline configuration."""

    read: ReadConfig = field(default_factory=ReadConfig)
    stationary: StationaryConfig = field(default_factory=StationaryConfig)
    calib: CalibConfig = field(default_factory=CalibConfig)
    yaw: YawConfig = field(default_factory=YawConfig)
    velocity: VelocityConfig = field(default_factory=VelocityConfig)
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    gps: GpsConfig = field(default_factory=GpsConfig)
    dead_reckoning: DeadReckoningConfig = field(default_factory=DeadReckoningConfig)
    output: OutputConfig = field(default_factory=OutputConfig)


def load_baseline_config(path: Path | None) -> BaselineConfig:
    """Load a baseline TOML file (None: the built-in defaults)."""
    if path is None:
        return BaselineConfig()
    return dataclass_from_dict(BaselineConfig, read_toml(path), str(path))


def with_time_order(cfg: BaselineConfig, time_order: str | None) -> BaselineConfig:
    """The config with ``read.time_order`` replaced (the ``--time-order`` option)."""
    if not time_order:
        return cfg
    return dataclasses.replace(cfg, read=dataclasses.replace(cfg.read, time_order=time_order))
