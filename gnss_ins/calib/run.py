"""``gnss-ins calibrate``: read a circles drive, fit the magnetometer, write ``calib.json``.

One library call (:func:`run_calibrate`) for the command; it never prints. The figure
(raw and corrected field with the fitted ellipse) goes to ``--plots DIR`` when asked.
What the reader counted of the circles (dropped, repaired, suspicious; its notes and
warnings: :func:`gnss_ins.recording.reading_summary`) is written in ``calib.json`` as
``reading`` and printed as ``smooth`` prints it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins.calib.magcal import MagCalibration, calibrate_magnetometer
from gnss_ins.config.calib import CalibConfig, load_calibrate_config
from gnss_ins.config.common import Config, StationaryConfig
from gnss_ins.conventions import NS_PER_S
from gnss_ins.errors import CalibrationError, OutputError
from gnss_ins.geomag import earth_field
from gnss_ins.io.jsonfile import write_json
from gnss_ins.io.output import StagedFiles, check_file_target
from gnss_ins.progress import silent
from gnss_ins.recording import Recording, reading_lines, reading_summary, reading_warnings
from gnss_ins.report.settings import FigureSettings
from gnss_ins.series import GnssSeries, ImuSeries
from gnss_ins.stationary import stationary_mask

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

CALIB_FIGURE = "calibration"  # .png, .svg or .pdf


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


@dataclass(frozen=True)
class CalibrateResult:
    """What ``gnss-ins calibrate`` computed and wrote."""

    calibration: MagCalibration
    output: Path
    figures: tuple[Path, ...]

    def summary(self) -> str:
        """A short human summary for the command line."""
        c = self.calibration
        d = c.details
        fit = d["fit"]
        sg = d.get("sigma", {})
        hs = sg.get("hard_iron_t") or [None] * 3
        ss = sg.get("soft_iron") or [[None, None], [None, None]]

        def pm(v: float, sd: Any, scale: float, dec: int) -> str:
            ok = isinstance(sd, int | float) and math.isfinite(sd)
            return f"{v * scale:.{dec}f}" + (f" ± {sd * scale:.{dec}f}" if ok else "")

        lines = [
            f"magnetometer calibration ({c.method}) from {len(c.sources)} file(s) -> {self.output}",
            *reading_lines(d.get("reading", {})),
            f"  hard iron [{pm(c.hard_iron_t[0], hs[0], 1e6, 2)}, "
            f"{pm(c.hard_iron_t[1], hs[1], 1e6, 2)}] µT; soft iron "
            f"[[{pm(c.soft_iron[0, 0], ss[0][0], 1, 3)}, {pm(c.soft_iron[0, 1], ss[0][1], 1, 3)}], "
            f"[{pm(c.soft_iron[1, 0], ss[1][0], 1, 3)}, {pm(c.soft_iron[1, 1], ss[1][1], 1, 3)}]]",
            f"  fit residual {c.residual_rms_t * 1e6:.2f} µT RMS "
            f"({c.residual_rms_t / c.radius_t:.1%} of {c.radius_t * 1e6:.2f} µT)",
        ]
        if fit.get("axis_ratio") is not None:
            lines.append(
                f"  raw ellipse axes {fit['semi_axes_t'][0] * 1e6:.2f} / "
                f"{fit['semi_axes_t'][1] * 1e6:.2f} µT (ratio {fit['axis_ratio']:.3f}), major axis "
                f"at {fit['rotation_deg']:.1f}°; corrected ratio {fit['corrected_axis_ratio']:.3f}"
            )
        he = d["heading_error_removed"]
        removed = pm(he["rms_deg"], sg.get("heading_error_removed_rms_deg"), 1, 1)
        lines.append(
            f"  heading error removed: {removed}° RMS, {he['max_deg']:.1f}° max; "
            f"turned {d['rotation_turned_deg'] or float('nan'):.0f}°, "
            f"coverage {d['heading_coverage']:.0%}; samples used {d['samples']['used']} of "
            f"{d['samples']['total']} ({d['samples']['left_out_at_rest']} at rest, "
            f"{d['samples']['left_out_outliers']} outliers left out)"
        )
        other = "min-max" if c.method != "min-max" else "ellipse"
        cmp = d["comparison"][other]
        lines.append(
            f"  {other} method: axis ratio {cmp['axis_ratio']:.3f}, residual "
            f"{cmp['residual_rms_t'] * 1e6:.2f} µT, heading differs by "
            f"{cmp['heading_difference_to_chosen']['rms_deg']:.1f}° RMS"
        )
        if sg.get("method"):
            lines.append(f"  σ: {sg['method']}")
        lines += [f"warning: {w}" for w in reading_warnings(d.get("reading", {}))]
        lines += [f"  figure: {p}" for p in self.figures]
        return "\n".join(lines)


def run_calibrate(
    paths: Sequence[Path],
    output: Path,
    *,
    plots_dir: Path | None = None,
    config: Path | None = None,
    msg_dirs: Sequence[Path] = (),
    topics: dict[str, str] | None = None,
    time_order: str | None = None,
    overwrite: bool = False,
    figures: FigureSettings | None = None,
    progress: Callable[[str], None] | None = None,
) -> CalibrateResult:
    """``gnss-ins calibrate``: calibrate from circles files and write ``calib.json``.

    Args:
        paths: the circles drive's files (IMU and GPS may be apart).
        output: the ``calib.json`` to write (refused when it exists, unless ``overwrite``).
        plots_dir: folder for ``calibration.png`` (created when missing).
        config: a calibrate TOML file (sections ``[read]``, ``[stationary]``, ``[calib]``).
        msg_dirs, topics, time_order: reading options, as for ``gnss-ins inspect``.
        figures: how the figure is written (format, DPI).
        progress: called with a line at each stage.
    """
    say = progress or silent
    from gnss_ins.io.load import load_recording

    cfg = load_calibrate_config(config)
    if time_order:
        cfg = dataclasses.replace(cfg, read=dataclasses.replace(cfg.read, time_order=time_order))
    fmt = figures.fmt if figures is not None else "png"
    figure = plots_dir / f"{CALIB_FIGURE}.{fmt}" if plots_dir is not None else None
    if plots_dir is not None and plots_dir.exists() and not plots_dir.is_dir():
        raise OutputError(f"--plots {plots_dir}: is not a folder; choose a folder for the figure")
    check_file_target(output, overwrite=overwrite)  # its folder must exist
    targets = [output] + ([figure] if figure is not None else [])
    with StagedFiles(targets, overwrite=overwrite, create_folders=figure is not None) as staged:
        say(f"reading {', '.join(p.name for p in paths)}")
        rec = load_recording(
            paths, Config(cfg.read, cfg.stationary), msg_dirs, topics, require=("mag",)
        )
        say(f"fitting the magnetometer ({len(rec.mag) if rec.mag is not None else 0} samples)")
        cal = calibrate_circles(rec, cfg.calib, cfg.stationary, [str(p) for p in paths])
        field = rec.mag.field_t if rec.mag is not None else np.zeros((0, 3))
        with staged.writing() as tmp:
            write_json(tmp[0], cal.to_dict())
            if figure is not None:
                from gnss_ins.report.figures import magcal_figure, save_figure

                say("drawing the figure")
                save_figure(magcal_figure(field, cal, "the circles drive"), tmp[1], figures)
    return CalibrateResult(cal, output, (figure,) if figure is not None else ())
