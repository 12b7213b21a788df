"""The ``[calib]`` section: how the magnetometer calibration is fitted and when it refuses,
and :class:`CalibrateConfig`, the whole ``gnss-ins calibrate --config`` file.

``[calib]`` is also a section of the baseline's and the smoother's config files (both can
calibrate from circles), so one section means the same in all three.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from gnss_ins.config.common import ReadConfig, StationaryConfig, dataclass_from_dict, read_toml

CALIB_METHODS = ("ellipse", "min-max", "ellipsoid")


@dataclass(frozen=True)
class CalibConfig:
    """Magnetometer hard / soft iron from a circles drive."""

    # "ellipse": direct least-squares conic fit of the horizontal (x, y) components;
    # "min-max": the course lab's (max + min)/2 offsets and axis-ratio scale;
    # "ellipsoid": 3-D fit (only when the samples span all three axes).
    method: str = field(default="ellipse", metadata={"choices": CALIB_METHODS})
    # The data must turn through at least this much (gyro yaw, max − min) ...
    min_rotation_deg: float = field(default=360.0, metadata={"max": 36000.0})
    # ... and the calibrated field must point into at least this fraction of 36 sectors.
    min_coverage: float = field(default=0.9, metadata={"max": 1.0})
    moving_only: bool = True  # leave out samples at rest (they pile up at one heading)
    # Samples whose radial residual is beyond this many robust sigmas (1.4826·MAD) are left
    # out and the fit repeated (counted in calib.json); 0 keeps every sample.
    outlier_mad: float = field(default=5.0, metadata={"max": 1000.0})
    # Scale of the soft iron: "wmm" makes the calibrated circle's radius the World Magnetic
    # Model's horizontal intensity (needs a GPS position); "unit-area" keeps det = 1.
    soft_iron_scale: str = field(default="wmm", metadata={"choices": ("wmm", "unit-area")})
    # The 3-D ellipsoid fit is tried (and reported) when the smallest principal spread of
    # the samples is at least this fraction of the largest.
    ellipsoid_min_spread: float = field(default=0.3, metadata={"max": 1.0})


@dataclass(frozen=True)
class CalibrateConfig:
    """Everything ``gnss-ins calibrate`` uses: reading, rest detection and the fit."""

    read: ReadConfig = field(default_factory=ReadConfig)
    stationary: StationaryConfig = field(default_factory=StationaryConfig)
    calib: CalibConfig = field(default_factory=CalibConfig)


def load_calibrate_config(path: Path | None) -> CalibrateConfig:
    """Load a ``calibrate`` config file (None: the built-in defaults)."""
    if path is None:
        return CalibrateConfig()
    return dataclass_from_dict(CalibrateConfig, read_toml(path), str(path))
