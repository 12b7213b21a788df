"""The magnetometer calibration of one recording: the circles found, the reference field, the fit.

:func:`calibrate_recording` fits a recording's circles (the car turning in place, at rest
between, :mod:`gnss_ins.calib.magcal`); :func:`calibrate_circles` reads them first. What
``gnss-ins calibrate`` writes is :mod:`gnss_ins.runs.calibrate`'s.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins.calib.magcal import MagCalibration, calibrate_magnetometer
from gnss_ins.config.calib import CalibConfig
from gnss_ins.config.common import StationaryConfig
from gnss_ins.conventions import NS_PER_S
from gnss_ins.errors import CalibrationError
from gnss_ins.geomag import earth_field
from gnss_ins.recording import Recording, reading_summary
from gnss_ins.series import GnssSeries, ImuSeries
from gnss_ins.stationary import stationary_mask

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def nearest_index(stamp_from: NDArray[Any], stamp_to: NDArray[Any]) -> NDArray[np.int64]:
    """Index into the sorted ``stamp_from`` (≥ 2 samples) of the sample nearest each of
    ``stamp_to`` (integer nanoseconds or float seconds alike)."""
    i = np.clip(np.searchsorted(stamp_from, stamp_to), 1, len(stamp_from) - 1)
    left_closer = (stamp_to - stamp_from[i - 1]) <= (stamp_from[i] - stamp_to)
    out: NDArray[np.int64] = np.where(left_closer, i - 1, i).astype(np.int64)
    return out


def rotation_span_deg(imu: ImuSeries, rest: BoolArray) -> float:
    """How far the data turn: max − min of the integrated yaw rate about the vertical, degrees.

    The vertical is the mean specific-force direction at rest (the whole drive when it never
    rests); the rate's bias is its mean at rest.
    """
    accel = imu.accel_mps2[rest] if rest.any() else imu.accel_mps2
    up = accel.mean(axis=0)
    up = up / np.linalg.norm(up)
    rate = imu.gyro_radps @ up
    if rest.any():
        rate = rate - rate[rest].mean()
    t = (imu.stamp_ns - imu.stamp_ns[0]).astype(np.float64) / NS_PER_S
    yaw = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])
    return float(np.degrees(yaw.max() - yaw.min()))


def reference_field(
    gnss: GnssSeries | None, stamp_ns: int
) -> tuple[float | None, float | None, str]:
    """WMM horizontal and total intensity (tesla) at the median GPS position, and a note."""
    if gnss is None or len(gnss) == 0:
        return None, None, "no GPS position: soft iron scaled to unit area"
    good = np.isfinite(gnss.lat_deg) & np.isfinite(gnss.lon_deg)
    if not good.any():
        return None, None, "no GPS position: soft iron scaled to unit area"
    lat, lon = float(np.median(gnss.lat_deg[good])), float(np.median(gnss.lon_deg[good]))
    alt = float(np.nanmedian(gnss.alt_m)) if np.isfinite(gnss.alt_m).any() else 0.0
    when = datetime.fromtimestamp(stamp_ns / NS_PER_S, tz=UTC)
    f = earth_field(lat, lon, alt, when)
    return (
        float(np.hypot(f.enu_t[0], f.enu_t[1])),
        f.total_t,
        f"WMM ({f.model}) at {lat:.5f}, {lon:.5f} on {when.date()}",
    )


def calibrate_recording(
    rec: Recording, cfg: CalibConfig, stationary: StationaryConfig, sources: Sequence[str]
) -> MagCalibration:
    """Calibrate the magnetometer of a read circles recording (see :mod:`.magcal`)."""
    if rec.mag is None:
        raise CalibrationError(f"no magnetometer stream in {', '.join(sources)}")
    mag = rec.mag
    use = np.ones(len(mag), dtype=bool)
    rotation = None
    if rec.imu is not None and len(rec.imu) > 2:
        rest = stationary_mask(rec.imu.stamp_ns, rec.imu.accel_mps2, rec.imu.gyro_radps, stationary)
        rotation = rotation_span_deg(rec.imu, rest)
        if cfg.moving_only:
            use = ~rest[nearest_index(rec.imu.stamp_ns, mag.stamp_ns)]
    horizontal, total, note = reference_field(rec.gnss, int(mag.stamp_ns[0]))
    cal = calibrate_magnetometer(
        mag.field_t,
        cfg,
        use=use,
        rotation_deg=rotation,
        horizontal_t=horizontal,
        total_t=total,
        sources=sources,
    )
    details = dict(cal.details)
    details["reference_field"] = note
    return dataclasses.replace(cal, details=details)


def calibrate_circles(
    rec: Recording, cfg: CalibConfig, stationary: StationaryConfig, sources: Sequence[str]
) -> MagCalibration:
    """:func:`calibrate_recording` of a circles drive read for it, with what the reader
    counted of it in ``details["reading"]`` (:func:`gnss_ins.recording.reading_summary`):
    ``calibrate``'s ``calib.json``, and ``--calib-from`` in ``smooth``, ``baseline`` and
    ``study``."""
    cal = calibrate_recording(rec, cfg, stationary, sources)
    return dataclasses.replace(cal, details={**cal.details, "reading": reading_summary(rec.report)})
