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
from pathlib import Path
from typing import Any

import numpy as np

from gnss_ins.calib.drive import calibrate_circles
from gnss_ins.calib.magcal import MagCalibration
from gnss_ins.config.calib import load_calibrate_config
from gnss_ins.config.common import Config
from gnss_ins.errors import OutputError
from gnss_ins.io.jsonfile import write_json
from gnss_ins.io.output import StagedFiles, check_file_target
from gnss_ins.progress import silent
from gnss_ins.recording import reading_lines, reading_warnings
from gnss_ins.report.settings import FigureSettings

CALIB_FIGURE = "calibration"  # .png, .svg or .pdf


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
