"""Which magnetometer calibration the baseline uses: a file, circles files, or the drive."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from gnss_ins.calib.drive import calibrate_circles, calibrate_recording
from gnss_ins.calib.magcal import MagCalibration, load_calibration
from gnss_ins.config.baseline import BaselineConfig
from gnss_ins.config.common import Config
from gnss_ins.errors import InputError
from gnss_ins.io.load import load_recording
from gnss_ins.recording import Recording

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CalibrationSource:
    """Where the magnetometer calibration came from, and the samples it was fitted to."""

    calibration: MagCalibration
    kind: str  # "file", "circles" or "drive" (the fallback)
    description: str
    fitted_field_t: FloatArray | None  # the samples (N, 3) when fitted here


def circles_source(
    cal: MagCalibration, calib_from: Sequence[Path], circles: Recording
) -> CalibrationSource:
    """A calibration fitted to circles files (``calib_from``, read as ``circles``)."""
    field = circles.mag.field_t if circles.mag is not None else None
    return CalibrationSource(cal, "circles", f"fitted to {', '.join(map(str, calib_from))}", field)


def check_one_source(calib: Path | None, calib_from: Sequence[Path]) -> None:
    """A calibration comes from calib.json or from circles, not both (the one check, made
    before a run folder is opened)."""
    if calib is not None and calib_from:
        raise InputError("give either --calib FILE or --calib-from FILES, not both")


def resolve_calibration(
    drive: Recording,
    cfg: BaselineConfig,
    calib: Path | None,
    calib_from: Sequence[Path],
    msg_dirs: Sequence[Path],
    topics: dict[str, str] | None,
) -> CalibrationSource:
    """The calibration from ``calib.json``, from circles files, or from the drive itself.

    The last is the reported fallback when neither is given: a drive that turns through
    every heading calibrates itself (less well: it is not level circles); one that does not
    is refused by the calibration's rotation and coverage checks.
    """
    check_one_source(calib, calib_from)
    if calib is not None:
        return CalibrationSource(load_calibration(calib), "file", f"from {calib}", None)
    if calib_from:
        rec = load_recording(
            calib_from, Config(cfg.read, cfg.stationary), msg_dirs, topics, require=("mag",)
        )
        cal = calibrate_circles(rec, cfg.calib, cfg.stationary, [str(p) for p in calib_from])
        return circles_source(cal, calib_from, rec)
    sources = [str(s) for s in drive.report.sources]
    cal = calibrate_recording(drive, cfg.calib, cfg.stationary, sources)
    field = drive.mag.field_t if drive.mag is not None else None
    return CalibrationSource(
        cal,
        "drive",
        "fitted to the drive itself (no --calib or --calib-from given): a fallback, less "
        "accurate than level circles",
        field,
    )
