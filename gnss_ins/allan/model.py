"""The IMU noise model from recordings at rest (what ``gnss-ins allan`` computes).

Reads each stationary recording (the whole of it, which must be at rest) and the rest
intervals of each drive given with ``--stationary-from``, pools their Allan variances
(:mod:`gnss_ins.allan.deviation`), and gives the ``[imu]`` section of the smoother config with
each value's origin (written by :mod:`gnss_ins.runs.allan`).

What the reader counted of each recording (:func:`gnss_ins.recording.reading_summary`) is
printed as ``smooth`` prints it and written in ``allan.json`` (``reading``, per file) and
the report. A sample missing inside the rest data (dropped by the reader: a glitch, a
non-finite row, a bad line; or never recorded) leaves a gap in the time series, and the
Allan variance assumes uniform samples: computed over the gap it would take the samples on
either side for neighbours and change the deviation. :func:`~gnss_ins.allan.deviation.segments_of`
splits every segment where an interval exceeds 1.5 sample intervals, so no deviation is
computed across a gap; what a gap costs is length: the pieces are shorter (the longest τ,
and so the bias walk, is seen less well) and a piece under 100 samples is not used. Each
gap inside the rest data is counted and warned with its place (:func:`rest_gaps`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins import __version__
from gnss_ins.allan.deviation import (
    SEGMENT_BREAK,
    TERM_NAMES,
    AxisFit,
    combined,
    combined_shown,
    fit_sensor,
    segments_of,
)
from gnss_ins.allan.inertial import ImuNoiseTerms
from gnss_ins.config.common import Config
from gnss_ins.config.smoother import ImuNoise
from gnss_ins.errors import InputError
from gnss_ins.recording import (
    reading_lines,
    reading_summary,
    reading_warnings,
)
from gnss_ins.stationary import stationary_mask

FloatArray = NDArray[np.float64]

MIN_REST_FRACTION = 0.9  # a "stationary recording" must be at rest this much of the time
MIN_TOTAL_S = 10.0  # less than this at rest cannot give even the white noise
RATE_TOLERANCE = 0.01

# the smoother config's [imu] keys and the Allan term behind each
IMU_KEYS = {
    "gyro_noise_density_radps_rthz": ("gyro", "N"),
    "accel_noise_density_mps2_rthz": ("accel", "N"),
    "gyro_bias_walk_radps_rts": ("gyro", "K"),
    "accel_bias_walk_mps2_rts": ("accel", "K"),
}


@dataclass(frozen=True)
class RestSegment:
    """Samples at rest, contiguous in time: where they came from and the data."""

    source: str
    start_s: float  # from the recording's first IMU sample
    duration_s: float
    gyro_radps: FloatArray
    accel_mps2: FloatArray


@dataclass(frozen=True)
class AllanResult:
    """What ``gnss-ins allan`` found and wrote."""

    rate_hz: float
    segments: tuple[RestSegment, ...]
    gyro: tuple[AxisFit, ...]
    accel: tuple[AxisFit, ...]
    imu: dict[str, float]  # the determined [imu] values
    undetermined: dict[str, str]  # [imu] key -> why it could not be determined
    free_inertial: dict[str, Any]
    output: Path
    figures: tuple[Path, ...] = field(default_factory=tuple)
    shown: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    kalibr: Path | None = None  # Kalibr's imu.yaml beside the TOML
    reading: dict[str, dict[str, Any]] = field(default_factory=dict)  # file -> reading_summary
    gaps: tuple[str, ...] = ()  # samples missing inside the rest data (:func:`rest_gaps`)

    @property
    def warnings(self) -> list[str]:
        """The read's warnings, the gaps in the rest data, and the fits that miss their
        curve (:func:`gnss_ins.allan.deviation.fit_axis`)."""
        read = [f"{w} ({src})" for src, r in self.reading.items() for w in reading_warnings(r)]
        return [*read, *self.gaps, *self.fit_warnings]

    @property
    def fit_warnings(self) -> list[str]:
        """The fits that miss their curve (:func:`gnss_ins.allan.deviation.fit_axis`)."""
        return [w for a in (*self.gyro, *self.accel) for w in a.warnings]

    @property
    def total_s(self) -> float:
        return float(sum(s.duration_s for s in self.segments))

    def text(self) -> str:
        lines = [
            f"gnss-ins allan: {self.total_s:.0f} s at rest in {len(self.segments)} segment(s) "
            f"at {self.rate_hz:.1f} Hz",
        ]
        several = len(self.reading) > 1
        for src, r in self.reading.items():
            lines += reading_lines(r, Path(src).name if several else "")
        for key, value in self.imu.items():
            ci = self.shown.get(key)
            lines.append(
                f"  {key} = {value:.3g}" + (f" (1-σ {ci[1]:.3g} to {ci[2]:.3g})" if ci else "")
            )
        for key, why in self.undetermined.items():
            if key in self.shown:
                v, lo, hi = self.shown[key]
                lines.append(
                    f"  {key} = {v:.3g} (1-σ {lo:.3g} to {hi:.3g}), uncertain: {why}; written "
                    "commented, the default stays"
                )
            else:
                lines.append(f"  {key}: not determined ({why}); the default stays")
        t = self.free_inertial["time_within_s"]
        bias = (
            "" if self.free_inertial["bias_included"] else " (bias instability unknown: left out)"
        )
        lines.append(
            f"  free-inertial: within 2 m for {t['2']:.1f} s, within 10 m for {t['10']:.1f} s{bias}"
        )
        lines += [f"warning: {w}" for w in self.warnings]
        lines.append(f"  wrote {self.output}" + (f" and {self.kalibr}" if self.kalibr else ""))
        if self.figures:
            lines.append(f"  report: {self.figures[-1]}")
        return "\n".join(lines)


def _rest_segments(rec_imu: Any, source: str, mask: NDArray[np.bool_] | None) -> list[RestSegment]:
    stamps = rec_imu.stamp_ns
    t0 = int(stamps[0])
    out = []
    for s, e in segments_of(stamps, mask):
        out.append(
            RestSegment(
                source,
                (int(stamps[s]) - t0) / 1e9,
                (int(stamps[e - 1]) - int(stamps[s])) / 1e9,
                np.asarray(rec_imu.gyro_radps[s:e], dtype=float),
                np.asarray(rec_imu.accel_mps2[s:e], dtype=float),
            )
        )
    return out


def _erode(mask: NDArray[np.bool_], n: int) -> NDArray[np.bool_]:
    """Shrink every run of True by n samples at both ends (motion starts inside a window)."""
    if n <= 0 or not mask.any():
        return mask
    m = mask.astype(np.int64)
    c = np.concatenate([[0], np.cumsum(m)])
    idx = np.arange(len(mask))
    lo, hi = np.clip(idx - n, 0, len(mask)), np.clip(idx + n + 1, 0, len(mask))
    return np.asarray((c[hi] - c[lo]) == (hi - lo), dtype=bool)


def rest_gaps(
    stamp_ns: NDArray[np.int64],
    mask: NDArray[np.bool_] | None,
    source: str,
    read_dropped_imu: int = 0,
) -> str | None:
    """The warning for the samples missing inside the rest data (``mask``; None: all of it),
    or None: where an interval between two samples at rest exceeds SEGMENT_BREAK medians
    (as :func:`~gnss_ins.allan.deviation.segments_of` splits), round(interval / median) − 1
    samples are missing; the places (of each gap's first missing sample) are seconds from the
    recording's first IMU sample. ``read_dropped_imu``: the IMU samples the reader dropped
    of this recording (its ``reading.dropped``), to say where the missing ones went."""
    if len(stamp_ns) < 3:
        return None
    dt = np.diff(stamp_ns)
    med = float(np.median(dt))
    keep = np.ones(len(stamp_ns), dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    at = np.flatnonzero((dt > SEGMENT_BREAK * med) & keep[:-1] & keep[1:])
    if not at.size:
        return None
    missing = np.maximum(np.round(dt[at] / med).astype(np.int64) - 1, 1)
    t_s = (stamp_ns[at] - stamp_ns[0] + med) / 1e9  # the first sample missing
    where = ", ".join(f"{t:.2f}" for t in t_s[:10]) + (" …" if at.size > 10 else "")
    cause = (
        f"the reader dropped {read_dropped_imu} IMU samples of the recording, see its counts"
        if read_dropped_imu
        else "the reader dropped none: missing in the recording"
    )
    return (
        f"{source}: {int(missing.sum())} IMU samples missing inside the rest data, in "
        f"{at.size} gap(s) at {where} s ({cause}); the Allan deviation is not computed "
        "across a gap: its segment is split there, so the pieces are shorter and one under "
        "100 samples is not used"
    )


@dataclass(frozen=True)
class RestRead:
    """The rest segments of the inputs, what the reader counted of each file
    (:func:`gnss_ins.recording.reading_summary`) and the gaps inside the rest data."""

    segments: list[RestSegment]
    reading: dict[str, dict[str, Any]]
    gaps: list[str]


def read_rest(
    stationary: Sequence[Path],
    drives: Sequence[Path],
    cfg: Config,
    msg_dirs: Sequence[Path] = (),
    topics: dict[str, str] | None = None,
    progress: Callable[[str], None] | None = None,
) -> RestRead:
    """The rest segments of stationary recordings (whole) and of drives (their rest parts),
    with what the reader counted and the gaps at rest."""
    from gnss_ins.io.load import load_recording

    say = progress or (lambda _l: None)
    segments: list[RestSegment] = []
    reading: dict[str, dict[str, Any]] = {}
    gaps: list[str] = []
    for path, whole in [(p, True) for p in stationary] + [(p, False) for p in drives]:
        say(f"reading {path}")
        rec = load_recording([path], cfg, msg_dirs, topics, require=("imu",))
        reading[str(path)] = reading_summary(rec.report)
        dropped_imu = int(reading[str(path)]["dropped"].get("imu", 0))
        imu = rec.imu
        if imu is None:  # load_recording requires it; this narrows the type
            raise InputError(f"{path}: no IMU stream")
        if whole:
            # engine vibration shakes the accelerometer of a parked car: only the gyro says
            # whether a recording said to be at rest turns
            still = dataclasses.replace(cfg.stationary, accel_std_max_mps2=math.inf)
            rest = stationary_mask(imu.stamp_ns, imu.accel_mps2, imu.gyro_radps, still)
            frac = float(rest.mean()) if rest.size else 0.0
            if frac < MIN_REST_FRACTION:
                raise InputError(
                    f"{path}: the IMU turns (mean |gyro| above {still.gyro_max_radps} rad/s) in "
                    f"{100 * (1 - frac):.0f} % of the recording (a stationary recording may "
                    f"turn in {100 * (1 - MIN_REST_FRACTION):.0f} % at most); pass a drive as "
                    f"--stationary-from {path} to use its rest intervals"
                )
            segments += _rest_segments(imu, str(path), None)
            gap = rest_gaps(imu.stamp_ns, None, str(path), dropped_imu)
        else:
            rest = stationary_mask(imu.stamp_ns, imu.accel_mps2, imu.gyro_radps, cfg.stationary)
            dt = float(np.median(np.diff(imu.stamp_ns))) / 1e9 if len(imu.stamp_ns) > 1 else 1.0
            mask = _erode(rest, round(cfg.stationary.window_s / dt))
            found = _rest_segments(imu, str(path), mask)
            if not found:
                raise InputError(
                    f"{path}: no rest interval of 100+ samples found in the drive; "
                    "park for a minute or give a stationary recording"
                )
            segments += found
            gap = rest_gaps(imu.stamp_ns, mask, str(path), dropped_imu)
        gaps += [gap] if gap else []
    return RestRead(segments, reading, gaps)


def _rate_of(segments: Sequence[RestSegment], sources: dict[str, float]) -> float:
    rates = sorted(set(sources.values()))
    if rates[-1] > rates[0] * (1 + RATE_TOLERANCE):
        listing = ", ".join(f"{k}: {v:.2f} Hz" for k, v in sources.items())
        raise InputError(
            f"the recordings have different IMU rates ({listing}); give recordings of one "
            "IMU setting"
        )
    return float(np.mean(rates))


def analyse(
    segments: Sequence[RestSegment],
    rate_hz: float,
    progress: Callable[[str], None] | None = None,
) -> tuple[list[AxisFit], list[AxisFit]]:
    """The gyro and accelerometer fits of pooled rest segments (``progress``: a line per
    axis)."""
    gyro = fit_sensor([s.gyro_radps for s in segments], rate_hz, "gyro", "rad/s", progress)
    accel = fit_sensor([s.accel_mps2 for s in segments], rate_hz, "accel", "m/s²", progress)
    return gyro, accel


def shown_values(
    gyro: Sequence[AxisFit], accel: Sequence[AxisFit]
) -> dict[str, tuple[float, float, float]]:
    """Each [imu] key's value and 1-σ interval wherever the curve shows its term."""
    fits = {"gyro": gyro, "accel": accel}
    out = {}
    for key, (sensor, term) in IMU_KEYS.items():
        v = combined_shown(fits[sensor], term)
        if v is not None:
            out[key] = v
    return out


def imu_section(
    gyro: Sequence[AxisFit], accel: Sequence[AxisFit]
) -> tuple[dict[str, float], dict[str, str]]:
    """The determined [imu] values (RMS over axes), and why the others are not."""
    fits = {"gyro": gyro, "accel": accel}
    values: dict[str, float] = {}
    why: dict[str, str] = {}
    for key, (sensor, term) in IMU_KEYS.items():
        v = combined(fits[sensor], term)
        if v is not None:
            values[key] = v
        else:
            reasons = {a.terms[term].reason for a in fits[sensor]} - {""}
            if len(reasons) == 1:
                why[key] = f"every axis: {reasons.pop()}"
            else:
                why[key] = "; ".join(
                    f"{a.label}: {a.terms[term].reason}"
                    for a in fits[sensor]
                    if a.terms[term].reason
                )
    return values, why


def noise_terms(
    gyro: Sequence[AxisFit] | None, accel: Sequence[AxisFit] | None, imu: ImuNoise
) -> ImuNoiseTerms:
    """The free-inertial model: Allan terms where known, else the config's values."""

    def pick(fits: Sequence[AxisFit] | None, term: str, default: float) -> float:
        v = combined(fits, term) if fits is not None else None
        return default if v is None else v

    return ImuNoiseTerms(
        gyro_white_radps_rthz=pick(gyro, "N", imu.gyro_noise_density_radps_rthz),
        accel_white_mps2_rthz=pick(accel, "N", imu.accel_noise_density_mps2_rthz),
        gyro_walk_radps_rts=pick(gyro, "K", imu.gyro_bias_walk_radps_rts),
        accel_walk_mps2_rts=pick(accel, "K", imu.accel_bias_walk_mps2_rts),
        gyro_bias_radps=pick(gyro, "B", 0.0),
        accel_bias_mps2=pick(accel, "B", 0.0),
    )


def imu_toml(
    res_imu: dict[str, float],
    why: dict[str, str],
    total_s: float,
    n_seg: int,
    shown: dict[str, tuple[float, float, float]] | None = None,
) -> str:
    """The ``[imu]`` section of the smoother config, every value with its origin; a value
    the curve shows but too uncertain to set unasked is written commented, with its 1-σ
    interval, for the user to decide."""
    shown = shown or {}
    defaults = ImuNoise()
    lines = [
        f"# IMU noise from the Allan deviation of {total_s:.0f} s at rest in {n_seg} "
        f"segment(s) (gnss-ins allan, version {__version__}).",
        "# Use as the [imu] section of a smoother config (configs/smoother.toml). These are the",
        "# sensor's values at rest: in a moving car, vibration raises the effective white noise",
        "# (a VN-100 on drive1: about 10x; configs/smoother.toml holds such moving values).",
        "# N (white noise) is the deviation at tau = 1 s on the slope -1/2 line; K (bias walk)",
        "# is the deviation at tau = 3 s on the slope +1/2 line (gnss_ins/allan/deviation.py).",
        "[imu]",
    ]
    for key in IMU_KEYS:
        if key in res_imu:
            ci = shown.get(key)
            note = f", 1-σ {ci[1]:.3g} to {ci[2]:.3g}" if ci else ""
            lines.append(f"{key} = {res_imu[key]:.4g}  # from allan{note}")
        elif key in shown:
            v, lo, hi = shown[key]
            lines.append(
                f"# {key} = {v:.4g}  # from allan, 1-σ {lo:.3g} to {hi:.3g}: shown by the "
                f"curve but uncertain ({why[key][:160]}); uncomment to use it (the default "
                f"{getattr(defaults, key):g} stays)"
            )
        else:
            lines.append(
                f"# {key}: not determined, the default {getattr(defaults, key):g} stays "
                f"({why[key][:200]})"
            )
    return "\n".join(lines) + "\n"


KALIBR_KEYS = {
    "accelerometer_noise_density": "accel_noise_density_mps2_rthz",
    "accelerometer_random_walk": "accel_bias_walk_mps2_rts",
    "gyroscope_noise_density": "gyro_noise_density_radps_rthz",
    "gyroscope_random_walk": "gyro_bias_walk_radps_rts",
}
"""Kalibr's imu.yaml keys (what allan_variance_ros writes) and the [imu] key of each."""


def kalibr_yaml(
    res_imu: dict[str, float],
    shown: dict[str, tuple[float, float, float]],
    rate_hz: float,
    topic: str = "/imu",
    defaults: ImuNoise | None = None,
) -> str:
    """Kalibr's ``imu.yaml``: the four noise values (continuous time, as Kalibr and GTSAM take
    them) with their origin, the topic and the rate. A value the curve does not determine is
    the shown one (uncertain) or, not shown, the smoother's default, said in its comment."""
    d = defaults or ImuNoise()
    units = {
        "accelerometer_noise_density": "m/s^2/sqrt(Hz)",
        "accelerometer_random_walk": "m/s^3/sqrt(Hz)",
        "gyroscope_noise_density": "rad/s/sqrt(Hz)",
        "gyroscope_random_walk": "rad/s^2/sqrt(Hz)",
    }
    lines = ["# IMU noise for Kalibr (gnss-ins allan); beside it the [imu] TOML of the smoother"]
    for name, key in KALIBR_KEYS.items():
        if key in res_imu:
            v, origin = res_imu[key], "from allan"
        elif key in shown:
            v, origin = shown[key][0], "from allan, uncertain: check the report"
        else:
            v, origin = getattr(d, key), "not determined: the gnss-ins default"
        lines.append(f"{name}: {v:.6g}  # {units[name]}, {origin}")
    lines += [f"rostopic: {topic}", f"update_rate: {rate_hz:.1f}  # Hz"]
    return "\n".join(lines) + "\n"


def _fit_dict(fits: Sequence[AxisFit]) -> list[dict[str, Any]]:
    return [
        {
            "axis": a.label,
            "unit": a.unit,
            "tau_s": a.curve.tau_s.tolist(),
            "adev": a.curve.adev.tolist(),
            "adev_lo": a.curve.lo.tolist(),
            "adev_hi": a.curve.hi.tolist(),
            "edf": a.curve.edf.tolist(),
            "model_adev": a.model_adev.tolist(),
            "warnings": list(a.warnings),
            "terms": {
                k: {
                    "name": TERM_NAMES[k],
                    "value": t.value,
                    "relative_se": t.relative_se,
                    "interval_1sigma": list(t.interval) if t.interval else None,
                    "correlation_time_s": t.time_s,
                    "determined": t.determined,
                    "undetermined_because": t.reason or None,
                }
                for k, t in a.terms.items()
            },
        }
        for a in fits
    ]
