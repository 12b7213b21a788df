"""gnss-ins: smoothing low-cost IMU + GNSS car drives with GTSAM, against the classic baseline."""

__version__ = "0.1.0"
