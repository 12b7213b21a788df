"""The ``[calib]`` section: how the magnetometer calibration is fitted and when it refuses.

Part of the baseline config (:class:`gnss_ins.baseline.config.BaselineConfig`); the same file
configures ``gnss-ins calibrate`` and ``gnss-ins baseline``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

CALIB_METHODS = ("ellipse", "min-max", "ellipsoid")


@dataclass(frozen=True)
class CalibConfig:
    """Magnetometer hard / soft iron from a circles drive."""

    # "ellipse": direct least-squares conic fit of the horizontal (x, y) components;
    # "min-max": the course lab's (max + min)/2 offsets and axis-ratio scale;
    # "ellipsoid": 3-D fit (only when the samples span all three axes).
    method: str = field(default="ellipse", metadata={"choices": CALIB_METHODS})
    # The data must turn through at least this much (gyro yaw, max − min) ...
    min_rotation_deg: float = 360.0
    # ... and the calibrated field must point into at least this fraction of 36 sectors.
    min_coverage: float = field(default=0.9, metadata={"max": 1.0})
    moving_only: bool = True  # leave out samples at rest (they pile up at one heading)
    # Samples whose radial residual is beyond this many robust sigmas (1.4826·MAD) are left
    # out and the fit repeated (counted in calib.json); 0 keeps every sample.
    outlier_mad: float = 5.0
    # Scale of the soft iron: "wmm" makes the calibrated circle's radius the World Magnetic
    # Model's horizontal intensity (needs a GPS position); "unit-area" keeps det = 1.
    soft_iron_scale: str = field(default="wmm", metadata={"choices": ("wmm", "unit-area")})
    # The 3-D ellipsoid fit is tried (and reported) when the smallest principal spread of
    # the samples is at least this fraction of the largest.
    ellipsoid_min_spread: float = field(default=0.3, metadata={"max": 1.0})
