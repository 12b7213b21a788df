"""The baseline's configuration: ``configs/baseline.toml`` loaded into frozen dataclasses.

One file configures ``gnss-ins calibrate`` and ``gnss-ins baseline``. It is a superset of
``configs/default.toml``: the ``[read]`` and ``[stationary]`` sections mean the same there,
so any file valid for ``inspect`` is valid here. Unknown keys and bad values are
:class:`~gnss_ins.errors.ConfigError`\\ s naming the file and the key (via
:func:`gnss_ins.config.common.dataclass_from_dict`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gnss_ins.config.calib import CalibConfig
from gnss_ins.config.common import ReadConfig, StationaryConfig, dataclass_from_dict, read_toml


def span(lo: float, hi: float) -> dict[str, Any]:
    """Field metadata: the sane range of a number (outside it: a typo or a unit mistake)."""
    return {"min": lo, "max": hi}


@dataclass(frozen=True)
class YawConfig:
    """Heading: magnetometer, gyro and the complementary filter.

    Both filters are first-order Butterworth, run forwards and backwards (zero phase); the
    high-pass is one minus the low-pass at its cut-off. With equal cut-offs the two add up
    to exactly one at every frequency (a true complementary filter): the magnetometer sets
    the heading below the cut-off, the gyro above it.
    """

    mag_lowpass_hz: float = field(default=0.002, metadata=span(1e-5, 10.0))
    gyro_highpass_hz: float = field(default=0.002, metadata=span(1e-5, 10.0))
    # True heading = magnetic + declination: from the World Magnetic Model at the first fix
    # and the drive's date ("wmm"), or declination_deg as given ("config").
    declination: str = field(default="wmm", metadata={"choices": ("wmm", "config")})
    declination_deg: float = field(default=0.0, metadata=span(-180.0, 180.0))
    # The car's forward axis in the IMU frame (degrees, counter-clockwise about z up):
    # estimated from the accelerometer on straight stretches ("estimate") or given ("config").
    mount_yaw: str = field(default="estimate", metadata={"choices": ("estimate", "config")})
    mount_yaw_deg: float = field(default=0.0, metadata=span(-180.0, 180.0))
    # |yaw rate| below this counts as straight
    straight_max_rate_degps: float = field(default=3.0, metadata=span(0.01, 90.0))


@dataclass(frozen=True)
class VelocityConfig:
    """Forward velocity from the accelerometer, corrected on stationary intervals."""

    # slower than this does not count as driving
    moving_min_speed_mps: float = field(default=1.0, metadata=span(0.0, 100.0))
    # Cut this much from both ends of every stationary interval before using it (the rest
    # test's centred window marks the first and last half window of motion as rest).
    rest_trim_s: float = field(default=1.0, metadata=span(0.0, 60.0))
    # ... and keep only the part where the low-passed horizontal acceleration stays this
    # close to the interval's median (a smooth straight start passes the rest test).
    rest_accel_tol_mps2: float = field(default=0.1, metadata=span(1e-4, 10.0))
    # shorter quiet stretches are not used as rest
    rest_min_s: float = field(default=0.5, metadata=span(0.0, 600.0))


@dataclass(frozen=True)
class DynamicsConfig:
    """ω·Ẋ against the observed lateral acceleration, and x_c."""

    lowpass_hz: float = field(default=0.5, metadata=span(0.01, 20.0))  # accel and rate filter
    # samples slower than this are left out
    min_speed_mps: float = field(default=2.0, metadata=span(0.0, 100.0))
    velocity: str = field(default="imu", metadata={"choices": ("imu", "gps")})  # Ẋ from
    # residual correlation allowed for in x_c's standard error
    se_lag_s: float = field(default=10.0, metadata=span(0.0, 600.0))


@dataclass(frozen=True)
class GpsConfig:
    """Which fixes are used, and how they are compared."""

    # fixes below are left out (counted); -1 (unknown) is kept
    min_fix_quality: int = field(default=1, metadata=span(-1, 9))
    # between fixes further apart, dead reckoning bridges the gap
    max_gap_s: float = field(default=2.5, metadata=span(0.01, 600.0))
    # a fix this far from dead reckoning since the last one is left out (0: no gate)
    gate_m: float = field(default=10.0, metadata=span(0.0, 1e5))
    # ... the gate grows by this much per second since the last accepted fix
    gate_mps: float = field(default=1.0, metadata=span(0.0, 100.0))
    # this many consecutive left-out fixes that agree with each other re-acquire the GPS
    # (dead reckoning drifted, not the GPS); 0: never
    reacquire_fixes: int = field(default=5, metadata=span(0, 1000))
    # faster fixes are thinned to this rate (counted): speed and course are differences of
    # successive fixes, which at 20 Hz are the receiver's noise
    max_rate_hz: float = field(default=1.0, metadata=span(0.01, 100.0))
    # more of the available fixes left out by the gate than this: a warning
    max_left_out_fraction: float = field(default=0.05, metadata=span(0.0, 1.0))
    # GPS course (heading check) only above this speed
    course_min_speed_mps: float = field(default=3.0, metadata=span(0.0, 100.0))
    # The fixes' stamps are late (receiver and USB latency): "estimate" finds the lag from
    # GPS speed changes against the IMU's forward acceleration; "config" uses latency_s.
    latency: str = field(default="estimate", metadata={"choices": ("estimate", "config")})
    latency_s: float = field(default=0.0, metadata=span(-2.0, 5.0))


@dataclass(frozen=True)
class DeadReckoningConfig:
    """Dead reckoning: alignment with GPS and the 2-m time."""

    # first straight segment used for the heading alignment
    straight_min_s: float = field(default=6.0, metadata=span(0.1, 600.0))
    straight_min_speed_mps: float = field(default=3.0, metadata=span(0.0, 100.0))
    apply_scale: bool = False  # multiply the speed by the GPS / DR distance ratio
    within_m: float = field(default=2.0, metadata=span(0.01, 1e5))  # the "within 2 m" radius
    # a longer IMU gap is refused, naming where (nothing to integrate across it)
    max_imu_gap_s: float = field(default=10.0, metadata=span(0.01, 600.0))


@dataclass(frozen=True)
class OutputConfig:
    """What the run folder holds."""

    rate_hz: float = field(default=10.0, metadata=span(1.0, 1000.0))  # trajectory.csv rows per s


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
