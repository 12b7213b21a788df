"""``gnss-ins allan``: read the rest data, fit the noise terms, write the ``[imu]`` section.

The analysis is :mod:`gnss_ins.allan.model`'s; this writes ``output`` (the config section with
each value's origin), the Kalibr ``imu.yaml`` beside it, and with ``plots_dir`` the log-log
figures, ``allan.json`` and the report.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path

from gnss_ins import __version__
from gnss_ins.allan.deviation import (
    TERM_NAMES,
    AxisFit,
)
from gnss_ins.allan.inertial import prediction
from gnss_ins.allan.model import (
    MIN_TOTAL_S,
    AllanResult,
    _fit_dict,
    _rate_of,
    analyse,
    imu_section,
    imu_toml,
    kalibr_yaml,
    noise_terms,
    read_rest,
    shown_values,
)
from gnss_ins.config.common import Config
from gnss_ins.config.smoother import ImuNoise
from gnss_ins.errors import InputError, OutputError
from gnss_ins.io.jsonfile import write_json
from gnss_ins.io.output import write_text_file
from gnss_ins.recording import (
    reading_dropped,
)


def run_allan(
    stationary: Sequence[Path],
    output: Path,
    *,
    stationary_from: Sequence[Path] = (),
    plots_dir: Path | None = None,
    cfg: Config | None = None,
    imu_defaults: ImuNoise | None = None,
    msg_dirs: Sequence[Path] = (),
    topics: dict[str, str] | None = None,
    overwrite: bool = False,
    progress: Callable[[str], None] | None = None,
) -> AllanResult:
    """``gnss-ins allan``: read, analyse, write ``output`` (and ``plots_dir``)."""
    if not stationary and not stationary_from:
        raise InputError("give stationary recordings, or a drive with --stationary-from DRIVE")
    say = progress or (lambda _l: None)
    cfg = cfg or Config()
    if output.exists() and not overwrite:
        raise OutputError(f"{output}: exists already; choose another name or pass --overwrite")
    read = read_rest(stationary, stationary_from, cfg, msg_dirs, topics, say)
    segments = read.segments
    total = sum(s.duration_s for s in segments)
    if total < MIN_TOTAL_S:
        raise InputError(
            f"only {total:.1f} s at rest in the inputs (at least {MIN_TOTAL_S:.0f} s needed, "
            "1-2 h to see the bias walk); record longer at rest"
        )
    rates = {}
    for s in segments:
        n = len(s.gyro_radps)
        rates[f"{s.source}@{s.start_s:.0f}s"] = (n - 1) / s.duration_s if s.duration_s else 0.0
    rate = _rate_of(segments, rates)
    say(f"Allan deviation of {total:.0f} s at rest ({len(segments)} segments, {rate:.1f} Hz)")
    gyro, accel = analyse(segments, rate, say)
    values, why = imu_section(gyro, accel)
    shown = shown_values(gyro, accel)
    pred = prediction(noise_terms(gyro, accel, imu_defaults or ImuNoise()))
    kalibr = output.parent / "imu.yaml"
    if kalibr.exists() and not overwrite:
        raise OutputError(f"{kalibr}: exists already; choose another -o folder or pass --overwrite")
    toml = imu_toml(values, why, total, len(segments), shown)
    dropped = {src: reading_dropped(r) for src, r in read.reading.items()}
    if any(dropped.values()):  # said where the values are used, beside them
        left = "; ".join(f"{Path(src).name} {n}" for src, n in dropped.items() if n)
        head, rest = toml.split("\n", 1)
        toml = (
            f"{head}\n# Reading left out messages or rows ({left}); the console and "
            f"allan.json (--plots) give every count.\n{rest}"
        )
    write_text_file(output, toml, overwrite=overwrite, create_folder=True)
    topic = (topics or {}).get("imu", "/imu")
    write_text_file(
        kalibr, kalibr_yaml(values, shown, rate, topic, imu_defaults), overwrite=overwrite
    )
    result = AllanResult(
        rate,
        tuple(segments),
        tuple(gyro),
        tuple(accel),
        values,
        why,
        pred,
        output,
        shown=shown,
        kalibr=kalibr,
        reading=read.reading,
        gaps=tuple(read.gaps),
    )
    if plots_dir is None:
        return result
    say(f"drawing the figures and the report in {plots_dir}")
    return dataclasses.replace(result, figures=write_allan_folder(result, plots_dir, overwrite))


def write_allan_folder(res: AllanResult, folder: Path, overwrite: bool) -> tuple[Path, ...]:
    """``allan_gyro.png``, ``allan_accel.png``, ``allan.json`` and ``report.html``."""
    from gnss_ins.report.allan import allan_figure
    from gnss_ins.report.figures import save_figure
    from gnss_ins.report.html import Section, Table, write_report
    from gnss_ins.report.reading import reading_section

    names = ("allan_gyro.png", "allan_accel.png", "allan.json", "report.html")
    clash = [n for n in names if (folder / n).exists()]
    if clash and not overwrite:
        raise OutputError(
            f"{folder}: holds {', '.join(clash)} already; choose another folder or pass --overwrite"
        )
    try:
        folder.mkdir(parents=True, exist_ok=True)
        g = save_figure(allan_figure(res.gyro, "gyroscope"), folder / names[0]).path
        a = save_figure(allan_figure(res.accel, "accelerometer"), folder / names[1]).path
        doc = {
            "version": __version__,
            "rate_hz": res.rate_hz,
            "total_at_rest_s": res.total_s,
            "segments": [
                {"source": s.source, "start_s": s.start_s, "duration_s": s.duration_s}
                for s in res.segments
            ],
            "imu": res.imu,
            "undetermined": res.undetermined,
            "free_inertial": res.free_inertial,
            "gyro": _fit_dict(res.gyro),
            "accel": _fit_dict(res.accel),
            "reading": res.reading,
            "warnings": res.warnings,
        }
        write_json(folder / names[2], doc)
    except OSError as err:
        raise OutputError(f"{folder}: cannot write the figures ({err.strerror})") from None

    def term_rows(fits: Sequence[AxisFit]) -> list[tuple[str, str]]:
        rows = []
        for f in fits:
            for k, t in f.terms.items():
                if t.value is None:
                    text = f"not determined: {t.reason}"
                else:
                    ci = f" (1-σ {t.interval[0]:.3g} to {t.interval[1]:.3g})" if t.interval else ""
                    gm = f", correlation time {t.time_s:.3g} s" if t.time_s else ""
                    text = f"{t.value:.3g} {f.unit}·(s^±½){ci}{gm}" + (
                        f"; {t.reason}" if t.reason else ""
                    )
                rows.append((f"{f.label} {TERM_NAMES[k]}", text))
        return rows

    t = res.free_inertial["time_within_s"]
    sections = [
        Section(
            "Inputs",
            paragraphs=[
                f"{res.total_s:.0f} s at rest in {len(res.segments)} segment(s) at "
                f"{res.rate_hz:.1f} Hz: "
                + "; ".join(
                    f"{s.source} from {s.start_s:.0f} s for {s.duration_s:.0f} s"
                    for s in res.segments[:20]
                )
            ],
            warnings=res.gaps,
        ),
        *(reading_section(r, src, warnings=True) for src, r in res.reading.items()),
        Section(
            "The [imu] section written",
            tables=[
                Table(
                    str(res.output),
                    [(k, f"{v:.4g}") for k, v in res.imu.items()]
                    + [(k, "not determined: default kept") for k in res.undetermined],
                )
            ],
        ),
        Section(
            "How long can this IMU navigate without a fix?",
            paragraphs=[
                f"Free inertial, 1-σ horizontal: within 2 m for {t['2']:.1f} s, within 10 m "
                f"for {t['10']:.1f} s"
                + ("" if res.free_inertial["bias_included"] else " (bias instability unknown)")
                + ". A moving car's vibration and a less exact alignment make it shorter."
            ],
        ),
        Section(
            "Allan deviation",
            warnings=res.fit_warnings,
            tables=[
                Table("gyroscope", term_rows(res.gyro)),
                Table("accelerometer", term_rows(res.accel)),
            ],
            figures=[(g, "gyroscope, per axis, 1-σ bands"), (a, "accelerometer, per axis")],
        ),
    ]
    try:
        report = write_report(folder / names[3], "IMU noise: Allan deviation", sections)
    except OSError as err:
        raise OutputError(f"{folder}: cannot write the report ({err.strerror})") from None
    return (g, a, folder / names[2], report)
