"""From native streams to plain series: every decision a reader makes, with its evidence.

Given the streams the bag and CSV readers found (:mod:`gnss_ins.io.native`), this module

1. picks one stream per role (IMU, magnetometer, GPS), failing when two candidates exist;
2. chooses each stream's **time base**: the header stamps when they are present and within
   ``max_header_offset_s`` of the receive time, else the receive time (header stamps that are
   zero, UTC seconds-of-day or hours off are common in the lab recordings); and when the
   receive time is regular, the header's intervals must agree with it (median step within a
   factor 2, not many more gaps): a driver that scaled the nanoseconds wrong gives stamps
   that stay near the receive time but step 0.25 ms and jump 0.99 s;
3. checks time order (backwards stamps are an error unless ``time_order = "sort"``), drops
   exact duplicate messages, non-finite samples and samples beyond the sensor's range
   (:mod:`gnss_ins.limits`), single-sample IMU glitches inside the range
   (:mod:`gnss_ins.glitches`), GPS positions outside ±90°/±180°, counting each;
4. decides the **IMU frame** (FRD or FLU) from the sign of gravity on z at rest and converts
   to body FLU;
5. decides the **magnetometer unit** (gauss or tesla) from the field's magnitude (Earth's field
   is 0.2–0.7 G = 20–70 µT), cross-checked with the raw ``$VNYMR`` line (always gauss), and
   refuses a unit that makes the median field implausible (outside 5–150 µT);
6. parses the raw ``$VNYMR`` / ``$GPGGA`` lines, validates checksums and counts lines whose
   fields disagree with the decoded message; takes the sensor's attitude, and the GPS fix
   quality, satellites and HDOP, from them;
7. measures rates and gaps; refuses an IMU slower than the estimators support when the IMU
   is required, and warns outside the recommended rates (:mod:`gnss_ins.limits`).

Nothing is dropped without a count in the :class:`~gnss_ins.recording.StreamReport`.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from gnss_ins.config.common import Config
from gnss_ins.conventions import GAUSS_TO_TESLA, frd_to_flu
from gnss_ins.errors import InputError, RawLineError, TimestampError, TopicError
from gnss_ins.glitches import imu_glitch_mask
from gnss_ins.io.lines import (
    GgaLine,
    GllLine,
    LineStatus,
    fix_quality_text,
    parse_gga,
    parse_gll,
    parse_gsv,
    parse_vnymr_many,
    split_sentence,
    unwrap_raw,
    unwrap_raw_many,
)
from gnss_ins.io.native import (
    NativeGps,
    NativeImu,
    NativeMag,
    NativeRawLines,
    NativeStream,
    StreamOrigin,
)
from gnss_ins.limits import (
    ACCEL_RANGE_MPS2,
    EARTH_FIELD_T,
    GLITCH_ACCEL_MPS2,
    GLITCH_GYRO_RADPS,
    GNSS_RATE_HZ,
    GYRO_RANGE_RADPS,
    IMU_MAX_RATE_HZ,
    IMU_MIN_RATE_HZ,
    IMU_RECOMMENDED_RATE_HZ,
    MAG_UNIT_FIELD_T,
    MAX_FIELD_T,
)
from gnss_ins.recording import Decision, ReadReport, Recording, StreamReport
from gnss_ins.series import AttitudeSeries, GnssSeries, ImuSeries, MagSeries
from gnss_ins.stationary import stationary_mask

Int64Array = NDArray[np.int64]
FloatArray = NDArray[np.float64]

ROLE_OPTION = {"imu": "--imu-topic", "mag": "--mag-topic", "gps": "--gps-topic"}
_TOL_ACCEL = 1.5e-3  # m/s²: $VNYMR prints 3 decimals
_TOL_GYRO = 1.5e-5  # rad/s: 6 decimals (teams' drivers round differently)
_TOL_MAG_G = 1.5e-4  # gauss: 4 decimals
_TOL_DEG = 1e-5  # degrees of latitude/longitude (~1 m; float32 messages hold ~4e-6)


# ---------------------------------------------------------------------------------------
# Selection


S = TypeVar("S", NativeImu, NativeMag, NativeGps, NativeImu | NativeMag)


def _select(role: str, cands: Sequence[S]) -> S | None:
    if len(cands) > 1:
        listed = "; ".join(c.origin.label() for c in cands)
        topics = [c.origin.topic for c in cands]
        if len(set(topics)) == len(topics):
            how = f"{ROLE_OPTION[role]} TOPIC (e.g. {ROLE_OPTION[role]} {topics[0]})"
        else:  # the same topic in two files: only the file tells them apart
            first = cands[0].origin
            how = (
                f"{ROLE_OPTION[role]} FILE:TOPIC (e.g. {ROLE_OPTION[role]} "
                f"{first.source}:{first.topic})"
            )
        raise TopicError(f"{len(cands)} candidate {role} streams: {listed}; choose one with {how}")
    return cands[0] if cands else None


def _attach_raw(stream: NativeImu | NativeGps, raws: list[NativeRawLines]) -> str:
    """Give a stream without raw lines the lines of a raw-line stream with equal stamps."""
    if stream.raw is not None or not raws:
        return ""
    own = stream.header_ns if stream.header_ns is not None else stream.recv_ns
    for r in raws:
        key = r.header_ns if r.header_ns is not None else r.recv_ns
        lookup = dict(zip(key.tolist(), r.lines, strict=True))
        lines = [lookup.get(int(t), "") for t in own]
        if any(lines):
            stream.raw = lines
            stream.raw_field = f"{r.origin.topic}.line"
            return r.origin.topic
    return ""


# ---------------------------------------------------------------------------------------
# Time


def choose_time_base(
    label: str, recv_ns: Int64Array, header_ns: Int64Array | None, cfg: Config
) -> tuple[Int64Array, Decision]:
    """Pick header stamps or receive time for one stream (see module docstring)."""
    mode = cfg.read.time_base
    if header_ns is None:
        if mode == "header":
            raise TimestampError(
                f"{label}: read.time_base = 'header' but this layout has no header stamps; "
                "use 'receive' or 'auto'"
            )
        return recv_ns, Decision("time_base", "receive", "the layout has no header stamps")
    if mode != "auto":
        value = header_ns if mode == "header" else recv_ns
        return value, Decision("time_base", mode, "forced by read.time_base", overridden=True)
    zeros = int(np.count_nonzero(header_ns == 0))
    if zeros > 0:
        return recv_ns, Decision(
            "time_base", "receive", f"{zeros} of {len(header_ns)} header stamps are zero"
        )
    offset_s = float(np.median(header_ns - recv_ns)) / 1e9
    if abs(offset_s) > cfg.read.max_header_offset_s:
        kind = (
            "UTC seconds-of-day"
            if int(np.max(header_ns)) < 86_400 * 10**9
            else f"{offset_s / 3600:+.2f} h from receive time"
        )
        return recv_ns, Decision(
            "time_base",
            "receive",
            f"header stamps are {kind} (median offset {offset_s:+.3f} s, "
            f"limit {cfg.read.max_header_offset_s} s)",
        )
    if len(header_ns) > 3 and not np.any(header_ns % 10**9) and np.any(recv_ns % 10**9):
        return recv_ns, Decision(
            "time_base", "receive", "header stamps are whole seconds (nanoseconds all zero)"
        )
    backwards = int(np.count_nonzero(np.diff(header_ns) < 0))
    if backwards and not np.any(np.diff(recv_ns) < 0):
        return recv_ns, Decision(
            "time_base", "receive", f"header stamps go backwards {backwards} times"
        )
    clustered = _header_clusters(header_ns, recv_ns, cfg)
    if clustered:
        return recv_ns, Decision("time_base", "receive", clustered)
    disagree = _intervals_disagree(header_ns, recv_ns, cfg)
    if disagree:
        return recv_ns, Decision("time_base", "receive", disagree)
    return header_ns, Decision(
        "time_base",
        "header",
        f"header stamps are within {offset_s * 1e3:+.1f} ms (median) of receive time",
    )


def _header_clusters(header_ns: Int64Array, recv_ns: Int64Array, cfg: Config) -> str:
    """Why header stamps that come in bunches cannot be the sensor's clock; or "".

    A driver that scaled the nanoseconds wrong steps 0.25 ms and jumps 0.99 s: the header's
    median step is a small fraction of the recording's mean step (duration / count), and
    the jumps are gaps in every bunch. Compared with the header's own mean, so this holds
    when the receive time is bursty too (a bag recorded in bursts), where
    :func:`_intervals_disagree` cannot judge.
    """
    b = bunched(header_ns)
    if b is None:
        return ""
    med, mean = b
    dh = np.diff(header_ns).astype(np.float64) / 1e9
    gaps = int(np.count_nonzero(dh > cfg.read.gap_factor * max(med, 1e-9)))
    if gaps <= 0.01 * len(header_ns):  # one long pause in a regular stream
        return ""
    n, dur = len(header_ns), float(header_ns[-1] - header_ns[0]) / 1e9
    hz = f"{1 / med:.0f} Hz" if med > 0 else "repeated stamps"
    recv = bunched(recv_ns)
    also = (
        "; the receive time comes in bunches too: the stamps are not the sensor's clock"
        if recv is not None
        else ""
    )
    return (
        f"header stamps cluster: median step {med * 1e3:.3g} ms ({hz}) but {n} stamps over "
        f"{dur:.1f} s step {mean * 1e3:.3g} ms on average ({1 / mean:.1f} Hz), with {gaps} "
        f"gaps; the header stamps are mis-scaled{also}"
    )


def _intervals_disagree(header_ns: Int64Array, recv_ns: Int64Array, cfg: Config) -> str:
    """Why the header's intervals cannot be right, when the receive time is regular; or "".

    Receive time is regular when its median step is within a factor 1.5 of its mean step (a
    buffered driver delivers in bursts: median far below mean, and then the header is the
    better clock). Against a regular receive time the header must step at the same median
    interval (within a factor 2) and show not many more gaps.
    """
    n = len(header_ns)
    if n < 10 or len(recv_ns) != n:
        return ""
    dr = np.diff(recv_ns).astype(np.float64)
    dh = np.diff(header_ns).astype(np.float64)
    med_r, mean_r = float(np.median(dr)), float(recv_ns[-1] - recv_ns[0]) / (n - 1)
    if med_r <= 0 or not med_r / 1.5 <= mean_r <= med_r * 1.5:
        return ""
    med_h = float(np.median(dh))
    gaps_h = int(np.count_nonzero(dh > cfg.read.gap_factor * max(med_h, 1.0)))
    gaps_r = int(np.count_nonzero(dr > cfg.read.gap_factor * med_r))
    ratio = med_h / med_r
    if 0.5 <= ratio <= 2.0 and not (gaps_h > 5 * (gaps_r + 1) and gaps_h > 0.01 * n):
        return ""
    hz_h = f"{1e9 / med_h:.0f} Hz" if med_h > 0 else "repeated stamps"
    return (
        f"header intervals disagree with receive time: median step {med_h / 1e6:.3g} ms "
        f"({hz_h}) vs {med_r / 1e6:.3g} ms ({1e9 / med_r:.0f} Hz) received, {gaps_h} gaps vs "
        f"{gaps_r} (> {cfg.read.gap_factor} median steps); the header stamps are mis-scaled"
    )


def order_index(
    label: str, stamp_ns: Int64Array, rows: FloatArray, cfg: Config, counts: Counter[str]
) -> NDArray[np.intp]:
    """Indices that put a stream in strictly increasing time order.

    Exact duplicate messages (equal stamp and equal values) are dropped and counted.
    Backwards steps and equal stamps with different values are a
    :class:`TimestampError` unless ``read.time_order = "sort"``, which sorts (stable) and
    keeps the first sample of each stamp, counting both.
    """
    idx = np.arange(len(stamp_ns))
    d = np.diff(stamp_ns)
    backwards = int(np.count_nonzero(d < 0))
    if backwards:
        i = int(np.argmax(d < 0)) + 1
        if cfg.read.time_order == "error":
            raise TimestampError(
                f"{label}: time stamps go backwards {backwards} times (first at row {i}: "
                f'{stamp_ns[i]} after {stamp_ns[i - 1]} ns); set read.time_order = "sort" '
                "(or pass --time-order sort) to sort them, counted in the report"
            )
        idx = np.argsort(stamp_ns, kind="stable")
        counts["reordered"] += backwards
    s = stamp_ns[idx]
    same = np.flatnonzero(np.diff(s) == 0) + 1
    if same.size:
        r = rows[idx]
        identical = np.all(
            (r[same] == r[same - 1]) | (np.isnan(r[same]) & np.isnan(r[same - 1])), axis=1
        )
        n_ident = int(np.count_nonzero(identical))
        n_diff = int(same.size - n_ident)
        if n_diff and cfg.read.time_order == "error":
            j = int(same[~identical][0])
            raise TimestampError(
                f"{label}: {n_diff} samples share a time stamp with a different sample "
                f'(first at row {int(idx[j])}: {s[j]} ns); set read.time_order = "sort" '
                "(or pass --time-order sort) to keep the first of each, counted"
            )
        if n_ident:
            counts["duplicate_messages_dropped"] += n_ident
        if n_diff:
            counts["same_stamp_dropped"] += n_diff
        keep = np.ones(len(idx), dtype=bool)
        keep[same] = False
        idx = idx[keep]
    return idx


BUNCHED_FACTOR = 4.0
"""Stamps whose median step is below 1/4 of their mean step (duration / count) come in
bunches: a rate read from the median would be the bunches' inner spacing, not the stream's
(a 40 Hz IMU whose header nanoseconds were scaled by 1/100 reads as 4000 Hz)."""


def bunched(stamp_ns: Int64Array) -> tuple[float, float] | None:
    """(median step s, mean step s) when the stamps come in bunches (:data:`BUNCHED_FACTOR`),
    else None. The mean step is the recording's duration over its intervals."""
    n = len(stamp_ns)
    if n < 10:
        return None
    med = float(np.median(np.diff(stamp_ns))) / 1e9
    mean = float(stamp_ns[-1] - stamp_ns[0]) / 1e9 / (n - 1)
    return (med, mean) if med * BUNCHED_FACTOR < mean else None


def gap_summary(stamp_ns: Int64Array, cfg: Config) -> tuple[float, float, dict[str, object]]:
    """(duration s, rate Hz, gaps) of a strictly increasing stamp array: the rate of the
    median step, or of the mean step where the stamps come in bunches (:func:`bunched`);
    gaps are steps longer than ``read.gap_factor`` times that step."""
    if len(stamp_ns) < 2:
        return 0.0, 0.0, {"count": 0, "largest": []}
    d = np.diff(stamp_ns).astype(np.float64) / 1e9
    bunch = bunched(stamp_ns)
    med = float(np.median(d)) if bunch is None else bunch[1]
    big = np.flatnonzero(d > cfg.read.gap_factor * med)
    order = big[np.argsort(d[big])[::-1]][:3]
    largest = [
        {
            "at_s": round(float(stamp_ns[i] - stamp_ns[0]) / 1e9, 3),
            "length_s": round(float(d[i]), 3),
        }
        for i in order
    ]
    return (
        float(stamp_ns[-1] - stamp_ns[0]) / 1e9,
        1.0 / med if med > 0 else 0.0,
        {
            "count": int(big.size),
            "threshold_s": round(cfg.read.gap_factor * med, 4),
            "largest": largest,
        }
        | ({} if bunch is None else {"bunched": {"median_step_s": bunch[0], "mean_step_s": med}}),
    )


def stream_report(
    role: str,
    origin: StreamOrigin,
    messages: int,
    stamp_ns: Int64Array,
    cfg: Config,
    counts: Counter[str] | dict[str, int],
    decisions: list[Decision],
    raw_field: str = "",
) -> StreamReport:
    """The report of one role's series: counts, rate, duration and gaps from its stamps."""
    dur, rate, gaps = gap_summary(stamp_ns, cfg)
    return StreamReport(
        role=role,
        source=origin.source,
        topic=origin.topic,
        msgtype=origin.msgtype,
        messages=messages,
        samples=len(stamp_ns),
        duration_s=dur,
        rate_hz=rate,
        gaps=gaps,
        counts={k: v for k, v in counts.items() if v},
        decisions=decisions,
        raw_field=raw_field,
    )


# ---------------------------------------------------------------------------------------
# Raw lines


def _raw_status_counts(statuses: list[LineStatus]) -> Counter[str]:
    c: Counter[str] = Counter()
    for s in statuses:
        c[f"raw_{s.value}"] += 1
    return c


def _check_fraction(label: str, what: str, bad: int, total: int, limit: float, key: str) -> None:
    if total and bad / total > limit and bad > 2:  # a single glitch is counted, not fatal
        raise RawLineError(
            f"{label}: {bad} of {total} raw lines {what} ({100 * bad / total:.1f} %, limit "
            f"{100 * limit:.1f} %); the raw field may not hold sensor lines or the data are "
            f"corrupted: check the file, or raise read.{key} to accept it"
        )


# ---------------------------------------------------------------------------------------
# IMU


def _decide_frame(
    label: str, stamps: Int64Array, accel: FloatArray, gyro: FloatArray, cfg: Config
) -> tuple[str, Decision]:
    if cfg.read.imu_frame != "auto":
        return cfg.read.imu_frame, Decision(
            "imu_frame", cfg.read.imu_frame, "forced by read.imu_frame", overridden=True
        )
    rest = stationary_mask(stamps, accel, gyro, cfg.stationary)
    where = "at rest" if rest.any() else "over the whole recording (no rest detected)"
    z = float(np.mean(accel[rest, 2] if rest.any() else accel[:, 2]))
    if z < -5.0:
        return "frd", Decision("imu_frame", "frd", f"mean accel z {z:+.2f} m/s² {where}")
    if z > 5.0:
        return "flu", Decision("imu_frame", "flu", f"mean accel z {z:+.2f} m/s² {where}")
    raise InputError(
        f"{label}: cannot tell the IMU axes: mean accel z is {z:+.2f} m/s² {where} (expected "
        'about -9.8 for FRD or +9.8 for FLU); set read.imu_frame = "frd" or "flu"'
    )


def _decide_mag_unit(
    label: str, mag: FloatArray, raw_gauss: FloatArray | None, cfg: Config, report: ReadReport
) -> Decision:
    """The magnetometer unit, checked against the Earth's field (:mod:`gnss_ins.limits`)."""
    norm = np.linalg.norm(mag, axis=1)
    med = float(np.median(norm)) if norm.size else 0.0
    decision = _mag_unit_from(label, med, raw_gauss, cfg)
    field_t = med * (GAUSS_TO_TESLA if decision.value == "gauss" else 1.0)
    lo, hi = MAG_UNIT_FIELD_T
    if not lo <= field_t <= hi:
        raise InputError(
            f"{label}: the magnetometer unit {decision.value} ({decision.evidence}) gives a "
            f"median |B| of {field_t * 1e6:.4g} µT; the Earth's field is 20-70 µT, so the "
            f"unit is wrong (µT or nT written as {decision.value}?): convert the file, or set "
            'read.mag_unit = "gauss" or "tesla" to the unit that gives 20-70 µT'
        )
    e_lo, e_hi = EARTH_FIELD_T
    if not e_lo <= field_t <= e_hi:
        report.warnings.append(
            f"{label}: median |B| {field_t * 1e6:.1f} µT is outside the Earth's 20-70 µT "
            "(a strongly disturbed or uncalibrated magnetometer): check its heading"
        )
    return decision


def _mag_unit_from(label: str, med: float, raw_gauss: FloatArray | None, cfg: Config) -> Decision:
    if cfg.read.mag_unit != "auto":
        return Decision("mag_unit", cfg.read.mag_unit, "forced by read.mag_unit", overridden=True)
    lo, hi = MAG_UNIT_FIELD_T
    g_lo, g_hi = lo / GAUSS_TO_TESLA, hi / GAUSS_TO_TESLA
    by_size = "gauss" if g_lo <= med <= g_hi else "tesla" if lo <= med <= hi else ""
    if raw_gauss is not None and len(raw_gauss):
        raw_norm = float(np.median(np.linalg.norm(raw_gauss, axis=1)))
        if raw_norm > 0:
            ratio = med / raw_norm
            by_raw = "gauss" if 0.5 < ratio < 2 else "tesla" if 0.5e-4 < ratio < 2e-4 else ""
            if by_raw:
                agree = "agrees" if by_raw == by_size else f"says {by_size or 'neither unit'}"
                return Decision(
                    "mag_unit",
                    by_raw,
                    f"median |B| {med:.4g} in the file vs {raw_norm:.4g} G in $VNYMR "
                    f"(ratio {ratio:.3g}); the magnitude alone {agree}",
                )
    if not by_size:
        raise InputError(
            f"{label}: cannot tell the magnetometer unit: median |B| = {med:.3g} is neither "
            f"gauss ({g_lo:g}-{g_hi:g}) nor tesla ({lo:g}-{hi:g}) for the Earth's 20-70 µT; "
            'convert the file, or set read.mag_unit = "gauss" or "tesla"'
        )
    return Decision("mag_unit", by_size, f"median |B| = {med:.4g} (Earth: 0.2-0.7 G, 20-70 µT)")


def _mag_in_range(
    label: str, field_t: FloatArray, counts: Counter[str], report: ReadReport, key: str
) -> NDArray[np.bool_]:
    """Samples whose |B| a magnetometer can read (NaN rows count as in range: handled apart)."""
    norm = np.linalg.norm(field_t, axis=1)
    beyond = norm > MAX_FIELD_T
    if beyond.any():
        n = int(np.count_nonzero(beyond))
        counts[key] += n
        report.notes.append(
            f"{label}: {n} magnetometer samples beyond {MAX_FIELD_T * 1e6:.0f} µT dropped "
            f"(largest {float(np.max(norm[beyond])) * 1e6:.3g} µT; Earth: 20-70 µT)"
        )
    out: NDArray[np.bool_] = ~beyond
    return out


def imu_glitches(
    label: str,
    stamp_ns: Int64Array,
    accel: FloatArray,
    gyro: FloatArray,
    cfg: Config,
    counts: Counter[str],
    report: ReadReport,
) -> NDArray[np.bool_]:
    """The IMU samples to keep: all but the single-sample glitches (:mod:`gnss_ins.glitches`)
    when ``read.imu_glitches = "drop"``; counted and noted either way.

    A glitch is dropped, not replaced by the mean of its neighbours: the estimators
    integrate between consecutive samples (the smoother's increments take the midpoint of
    each pair, the baseline interpolates), so a missing sample already is the neighbours'
    linear interpolation (measured on a 10-min simulated drive: both give the same errors
    to 0.1 mm), without the series holding a value the sensor never gave; and a dropped
    sample is counted where the reader counts every other (``reading.dropped``: messages −
    samples). The sample's magnetometer field and attitude are kept: they are not glitched.
    """
    acc, gyr = imu_glitch_mask(accel, gyro)
    bad = acc | gyr
    if not bad.any():
        return np.ones(len(stamp_ns), dtype=bool)
    n = int(np.count_nonzero(bad))
    drop = cfg.read.imu_glitches == "drop"
    counts["imu_glitches_dropped" if drop else "imu_glitches_kept"] += n
    t_s = (stamp_ns[bad] - stamp_ns[0]) / 1e9
    at = ", ".join(f"{t:.2f}" for t in t_s[:5]) + (", …" if n > 5 else "")
    largest = []
    for mask, v, unit in ((acc, accel, "m/s²"), (gyr, gyro, "rad/s")):
        k = np.flatnonzero(mask)  # never the first or last sample
        if k.size:
            jump = float(np.abs(v[k] - 0.5 * (v[k - 1] + v[k + 1])).max())
            largest.append(f"{jump:.3g} {unit}")
    report.notes.append(
        f"{label}: {n} single-sample IMU glitches {'dropped' if drop else 'kept'} "
        f"({int(np.count_nonzero(acc))} accelerometer, {int(np.count_nonzero(gyr))} gyro: a "
        f"jump from both agreeing neighbours of more than {GLITCH_ACCEL_MPS2:.0f} m/s² or "
        f"{GLITCH_GYRO_RADPS:g} rad/s; largest {' and '.join(largest)} from the neighbours' "
        f"mean) at {at} s" + ("" if drop else '; kept because read.imu_glitches = "keep"')
    )
    out: NDArray[np.bool_] = ~bad if drop else np.ones(len(stamp_ns), dtype=bool)
    return out


def _imu(
    imu: NativeImu, cfg: Config, report: ReadReport
) -> tuple[ImuSeries, MagSeries | None, AttitudeSeries | None, Decision | None]:
    """The IMU stream: ordered, unusable samples dropped and counted, glitches, the frame,
    the raw lines checked against the decoded fields, the magnetometer and attitude in it."""
    label = imu.origin.label()
    counts: Counter[str] = Counter(imu.skipped)
    stamps, tdec = choose_time_base(label, imu.recv_ns, imu.header_ns, cfg)
    n_msgs = len(stamps)
    mag = imu.mag if imu.mag is not None else np.full((n_msgs, 3), np.nan)
    ypr = imu.ypr_deg if imu.ypr_deg is not None else np.full((n_msgs, 3), np.nan)
    rows = np.hstack([imu.accel, imu.gyro, mag, ypr])
    idx = _usable_imu(label, imu, order_index(label, stamps, rows, cfg, counts), counts, report)
    st = stamps[idx]
    accel, gyro = imu.accel[idx], imu.gyro[idx]
    raw = [imu.raw[i] for i in idx] if imu.raw is not None else None
    keep = imu_glitches(label, st, accel, gyro, cfg, counts, report)

    frame, fdec = _decide_frame(label, st[keep], accel[keep], gyro[keep], cfg)

    # Raw lines: parse, count, and convert the decoded values to the file's frame.
    lines = unwrap_raw_many(raw) if raw is not None else []
    raw_vals, statuses = parse_vnymr_many(lines)
    if raw is None:
        raw_vals = np.full((len(idx), 12), np.nan)
    counts.update(_raw_status_counts(statuses))
    good = np.array([s.usable for s in statuses], dtype=bool)
    n_raw = int(sum(1 for s in statuses if s != LineStatus.EMPTY))
    _check_fraction(
        label,
        "fail their checksum",
        counts["raw_bad_checksum"],
        n_raw,
        cfg.read.max_bad_checksum_fraction,
        "max_bad_checksum_fraction",
    )
    mag_out, mdec = None, None
    if imu.mag is not None:
        mag_out, mdec = _imu_mag(label, mag[idx], st, frame, raw_vals, good, cfg, counts, report)
    if good.any():
        _check_raw_motion(label, accel, gyro, frame, raw_vals[good], good, cfg, counts)
    att, att_src = _imu_attitude(imu, idx, st, raw_vals, good)

    accel_flu = accel if frame == "flu" else frd_to_flu(accel)
    gyro_flu = gyro if frame == "flu" else frd_to_flu(gyro)
    raw_kept = tuple(line for line, k in zip(lines, keep, strict=True) if k) if lines else ()
    series = ImuSeries(st[keep], accel_flu[keep], gyro_flu[keep], raw_kept)
    report.streams.append(
        stream_report(
            "imu",
            imu.origin,
            n_msgs + sum(imu.skipped.values()),
            series.stamp_ns,
            cfg,
            counts,
            [tdec, fdec],
            imu.raw_field,
        )
    )
    if mag_out is not None and mdec is not None:
        mag_counts = {k: v for k, v in counts.items() if k.startswith(("mag", "raw_mismatch_mag"))}
        report.streams.append(
            stream_report(
                "mag", imu.origin, n_msgs, mag_out.stamp_ns, cfg, mag_counts, [tdec, fdec, mdec]
            )
        )
    if att is not None:  # every usable sample's (the attitude is not glitched)
        source = Decision("attitude_source", att_src, "VN-100 yaw/pitch/roll, NED, magnetic north")
        report.streams.append(
            stream_report("attitude", imu.origin, len(st), att.stamp_ns, cfg, {}, [source])
        )
    return series, mag_out, att, fdec


def _usable_imu(
    label: str, imu: NativeImu, idx: NDArray[np.intp], counts: Counter[str], report: ReadReport
) -> NDArray[np.intp]:
    """``idx`` without the samples no IMU reads: non-finite, all zero (a driver's failed
    parse), beyond the sensor's range (each kind counted, the last one noted)."""
    finite = np.all(np.isfinite(imu.accel[idx]), axis=1) & np.all(
        np.isfinite(imu.gyro[idx]), axis=1
    )
    if not finite.all():
        counts["nonfinite_dropped"] += int(np.count_nonzero(~finite))
    idx = idx[finite]
    # A driver that failed to parse a line publishes zeros: no real IMU reads zero specific
    # force and zero rate at once.
    zero = np.all(imu.accel[idx] == 0, axis=1) & np.all(imu.gyro[idx] == 0, axis=1)
    if zero.any():
        counts["all_zero_dropped"] += int(np.count_nonzero(zero))
        idx = idx[~zero]
    beyond = np.any(np.abs(imu.accel[idx]) > ACCEL_RANGE_MPS2, axis=1) | np.any(
        np.abs(imu.gyro[idx]) > GYRO_RANGE_RADPS, axis=1
    )
    if beyond.any():
        n_beyond = int(np.count_nonzero(beyond))
        counts["beyond_sensor_range_dropped"] += n_beyond
        worst = float(np.max(np.abs(imu.accel[idx][beyond])))
        report.notes.append(
            f"{label}: {n_beyond} samples beyond the sensor's range dropped (|accel| > "
            f"{ACCEL_RANGE_MPS2:.0f} m/s² or |gyro| > {GYRO_RANGE_RADPS:.1f} rad/s: ±16 g, "
            f"±2000 °/s; largest |accel| {worst:.3g} m/s²)"
        )
        idx = idx[~beyond]
    if idx.size == 0:
        raise InputError(
            f"{label}: no IMU sample has finite, non-zero accel and gyro values within the "
            "sensor's range"
        )
    out: NDArray[np.intp] = idx
    return out


def _to_file_frame(v: FloatArray, frame: str) -> FloatArray:
    """Values decoded from the raw (FRD) lines in the frame of the file's fields."""
    return v if frame == "frd" else frd_to_flu(v)


def _imu_mag(
    label: str,
    m: FloatArray,
    st: NDArray[np.int64],
    frame: str,
    raw_vals: FloatArray,
    good: NDArray[np.bool_],
    cfg: Config,
    counts: Counter[str],
    report: ReadReport,
) -> tuple[MagSeries, Decision]:
    """The magnetometer carried in the IMU messages: its unit decided, checked against the
    raw lines, non-finite and out-of-range samples dropped and counted, in FLU tesla."""
    mfin = np.all(np.isfinite(m), axis=1)
    raw_g = _to_file_frame(raw_vals[good, 3:6], frame) if good.any() else None
    mdec = _decide_mag_unit(label, m[mfin], raw_g, cfg, report)
    m_t = m * (GAUSS_TO_TESLA if mdec.value == "gauss" else 1.0)
    if raw_g is not None:
        msg_g = m_t[good] / GAUSS_TO_TESLA
        bad_mag = np.any(np.abs(msg_g - raw_g) > _TOL_MAG_G, axis=1)
        counts["raw_mismatch_mag"] += int(np.count_nonzero(bad_mag))
    if not mfin.all():
        counts["mag_nonfinite_dropped"] += int(np.count_nonzero(~mfin))
    mfin &= _mag_in_range(label, m_t, counts, report, "mag_beyond_range_dropped")
    m_flu = m_t[mfin] if frame == "flu" else frd_to_flu(m_t[mfin])
    return MagSeries(st[mfin], m_flu), mdec


def _check_raw_motion(
    label: str,
    accel: FloatArray,
    gyro: FloatArray,
    frame: str,
    raw_good: FloatArray,
    good: NDArray[np.bool_],
    cfg: Config,
    counts: Counter[str],
) -> None:
    """Count the messages whose accel/gyro fields disagree with their raw line; refuse the
    file when too many of any field do (``read.max_raw_mismatch_fraction``)."""
    da = np.abs(accel[good] - _to_file_frame(raw_good[:, 6:9], frame)) > _TOL_ACCEL
    dg = np.abs(gyro[good] - _to_file_frame(raw_good[:, 9:12], frame)) > _TOL_GYRO
    counts["raw_mismatch_accel"] += int(np.count_nonzero(np.any(da, axis=1)))
    counts["raw_mismatch_gyro"] += int(np.count_nonzero(np.any(dg, axis=1)))
    worst = max(
        counts["raw_mismatch_accel"], counts["raw_mismatch_gyro"], counts["raw_mismatch_mag"]
    )
    _check_fraction(
        label,
        "disagree with the decoded accel/gyro/mag fields",
        worst,
        int(good.sum()),
        cfg.read.max_raw_mismatch_fraction,
        "max_raw_mismatch_fraction",
    )


def _imu_attitude(
    imu: NativeImu,
    idx: NDArray[np.intp],
    st: NDArray[np.int64],
    raw_vals: FloatArray,
    good: NDArray[np.bool_],
) -> tuple[AttitudeSeries | None, str]:
    """The sensor's own attitude: from the raw lines, else from yaw/pitch/roll columns."""
    if good.any():
        att = AttitudeSeries(st[good], raw_vals[good, 0], raw_vals[good, 1], raw_vals[good, 2])
        return att, f"raw $VNYMR ({imu.raw_field})"
    if imu.ypr_deg is not None:
        y = imu.ypr_deg[idx]
        ok = np.all(np.isfinite(y), axis=1)
        return AttitudeSeries(st[ok], y[ok, 0], y[ok, 1], y[ok, 2]), "yaw/pitch/roll columns"
    return None, ""


def _mag(
    mag: NativeMag, frame: str, fdec: Decision | None, cfg: Config, report: ReadReport
) -> MagSeries:
    label = mag.origin.label()
    counts: Counter[str] = Counter(mag.skipped)
    stamps, tdec = choose_time_base(label, mag.recv_ns, mag.header_ns, cfg)
    idx = order_index(label, stamps, mag.mag, cfg, counts)
    fin = np.all(np.isfinite(mag.mag[idx]), axis=1)
    counts["nonfinite_dropped"] += int(np.count_nonzero(~fin))
    idx = idx[fin]
    mdec = _decide_mag_unit(label, mag.mag[idx], None, cfg, report)
    m_t = mag.mag[idx] * (GAUSS_TO_TESLA if mdec.value == "gauss" else 1.0)
    ok = _mag_in_range(label, m_t, counts, report, "beyond_range_dropped")
    idx, m_t = idx[ok], m_t[ok]
    series = MagSeries(stamps[idx], m_t if frame == "flu" else frd_to_flu(m_t))
    decisions = [tdec, mdec] + ([fdec] if fdec else [])
    report.streams.append(
        stream_report("mag", mag.origin, len(stamps), series.stamp_ns, cfg, counts, decisions)
    )
    return series


# ---------------------------------------------------------------------------------------
# GPS


GLL_HEIGHT_RULE = (
    "the estimators take the height of the run's origin (0 m when no fix has one) for "
    "fixes without a height, so the vertical is held level, not measured"
)


def _gga_from_gll(gll: GllLine) -> GgaLine:
    """The GGA a GLL stands for: position, time and fix quality; no height, satellites or DOP."""
    nan = float("nan")
    return GgaLine(
        gll.talker, gll.utc_s_of_day, gll.lat_deg, gll.lon_deg, gll.fix_quality, -1, nan, nan, nan
    )


def _gps(gps: NativeGps, cfg: Config, report: ReadReport) -> GnssSeries:
    label = gps.origin.label()
    counts: Counter[str] = Counter(gps.skipped)
    counts.update(gps.invalid)
    stamps, tdec = choose_time_base(label, gps.recv_ns, gps.header_ns, cfg)
    n_msgs = len(stamps)
    lat, lon, alt = gps.lat_deg.copy(), gps.lon_deg.copy(), gps.alt_m.copy()
    hdop, fix = gps.hdop.copy(), gps.fix_quality.copy()
    sats = np.full(n_msgs, -1, dtype=np.int64)
    raw = [unwrap_raw(r) for r in gps.raw] if gps.raw is not None else None
    if raw is not None:
        statuses: list[LineStatus] = []
        mism = 0
        for k, text in enumerate(raw):
            gga, status = parse_gga(text)
            if status == LineStatus.WRONG_TYPE:
                gll, gll_status = parse_gll(text)
                if gll is not None:
                    status = gll_status
                    gga = _gga_from_gll(gll)
                    if gll_status.usable:
                        alt[k] = np.nan  # GLL has no height (whatever the message says)
                        counts["fix_from_gll"] += 1
            statuses.append(status)
            if gga is None or not status.usable:
                continue
            fix[k] = gga.fix_quality
            sats[k] = gga.num_sats
            if np.isnan(hdop[k]):
                hdop[k] = gga.hdop
            if np.isnan(lat[k]) and not np.isnan(gga.lat_deg):
                lat[k], lon[k] = gga.lat_deg, gga.lon_deg
                counts["position_from_raw"] += 1
            elif np.isfinite(gga.lat_deg) and (
                abs(gga.lat_deg - lat[k]) > _TOL_DEG or abs(gga.lon_deg - lon[k]) > _TOL_DEG
            ):
                mism += 1
        counts.update(_raw_status_counts(statuses))
        counts["raw_mismatch_position"] += mism
        if counts["fix_from_gll"]:
            report.notes.append(
                f"{label}: {counts['fix_from_gll']} raw lines are GLL, not GGA: 2-D fixes, the "
                f"height unknown (NaN); {GLL_HEIGHT_RULE}"
            )
        n_raw = sum(1 for s in statuses if s != LineStatus.EMPTY)
        _check_fraction(
            label,
            "fail their checksum",
            counts["raw_bad_checksum"],
            n_raw,
            cfg.read.max_bad_checksum_fraction,
            "max_bad_checksum_fraction",
        )
        _check_fraction(
            label,
            "disagree with the decoded latitude/longitude",
            mism,
            n_raw,
            cfg.read.max_raw_mismatch_fraction,
            "max_raw_mismatch_fraction",
        )
    rows = np.column_stack([lat, lon, alt, hdop, fix.astype(np.float64)])
    idx = order_index(label, stamps, rows, cfg, counts)
    has_fix = np.isfinite(lat[idx]) & np.isfinite(lon[idx]) & ~((lat[idx] == 0) & (lon[idx] == 0))
    counts["no_position_dropped"] += int(np.count_nonzero(~has_fix))
    idx = idx[has_fix]
    in_range = (np.abs(lat[idx]) <= 90.0) & (np.abs(lon[idx]) <= 180.0)
    if not in_range.all():
        bad = idx[~in_range]
        counts["position_out_of_range_dropped"] += int(bad.size)
        report.notes.append(
            f"{label}: {bad.size} fixes with latitude beyond ±90° or longitude beyond ±180° "
            f"dropped (first: {lat[bad[0]]:.6g}°, {lon[bad[0]]:.6g}°)"
        )
        idx = idx[in_range]
    for name, values in (("altitude", alt), ("hdop", hdop)):
        inf = np.isinf(values[idx])  # (bags' string altitudes are counted by the reader)
        if inf.any():
            counts[f"{name}_invalid"] += int(np.count_nonzero(inf))
            values[idx[inf]] = np.nan
    if idx.size == 0:
        raise InputError(f"{label}: no GPS message holds a position (no fix in the whole file)")
    series = GnssSeries(
        stamps[idx],
        lat[idx],
        lon[idx],
        alt[idx],
        fix[idx],
        hdop[idx],
        sats[idx],
        tuple(raw[i] for i in idx) if raw is not None else (),
    )
    fixes = Counter(int(f) for f in series.fix_quality)
    decisions = [
        tdec,
        Decision(
            "fix_quality",
            "from raw GGA"
            + (f" and GLL ({counts['fix_from_gll']} fixes)" if counts["fix_from_gll"] else "")
            if raw is not None
            else "from message status"
            if np.any(gps.fix_quality >= 0)
            else "unknown",
            fix_quality_text(dict(fixes)),
        ),
    ]
    report.streams.append(
        stream_report(
            "gps",
            gps.origin,
            n_msgs + sum(gps.skipped.values()),
            series.stamp_ns,
            cfg,
            counts,
            decisions,
            gps.raw_field,
        )
    )
    report.notes.extend(f"{label}: {n}" for n in gps.notes)
    return series


# ---------------------------------------------------------------------------------------


def nmea_summary(raw: NativeRawLines) -> dict[str, object]:
    """What a raw NMEA stream holds: sentences per type, and the satellites in view (GSV).

    The sky is summarised per complete set of GSV sentences (one per talker and second):
    satellites in view, those tracked (SNR given), and their SNR in dB-Hz.
    """
    kinds: Counter[str] = Counter()
    in_view: list[int] = []
    tracked: list[int] = []
    snr: list[float] = []
    current: list[float] = []
    for text in raw.lines:
        fields, status = split_sentence(unwrap_raw(text))
        if not status.usable or not fields or not fields[0]:
            kinds["unusable"] += 1
            continue
        head = fields[0]
        kinds[head[2:] if len(head) == 5 and not head.startswith("P") else head] += 1
        if head[2:] != "GSV":
            continue
        gsv, _ = parse_gsv(text)
        if gsv is None:
            continue
        if gsv.number == 1:
            current = []
        current += [s.snr_dbhz for s in gsv.satellites]
        if gsv.number == gsv.total:
            in_view.append(gsv.in_view)
            seen = [v for v in current if np.isfinite(v) and v > 0]
            tracked.append(len(seen))
            snr += seen
    out: dict[str, object] = {
        "topic": raw.origin.topic,
        "source": raw.origin.source,
        "sentences": dict(sorted(kinds.items())),
    }
    if in_view:
        out["satellites_in_view"] = {
            "sets": len(in_view),
            "in_view_median": float(np.median(in_view)),
            "in_view_range": [int(min(in_view)), int(max(in_view))],
            "tracked_median": float(np.median(tracked)),
            "snr_dbhz_median": float(np.median(snr)) if snr else None,
            "snr_dbhz_max": float(max(snr)) if snr else None,
        }
    return out


def _check_rates(report: ReadReport, require: Sequence[str]) -> None:
    """Refuse an IMU too slow for the estimators (when required); warn outside the rates."""
    imu = report.stream("imu")
    if imu is not None and imu.samples > 1:
        where = f"{imu.source}:{imu.topic}"
        kind = "mean" if imu.gaps.get("bunched") else "median"
        evidence = (
            f"{kind} rate {imu.rate_hz:.3g} Hz over {imu.duration_s:.0f} s ({imu.samples} samples)"
        )
        if imu.rate_hz < IMU_MIN_RATE_HZ and "imu" in require:
            raise InputError(
                f"{where}: the IMU runs at {evidence}; the estimators need at least "
                f"{IMU_MIN_RATE_HZ:g} Hz (recommended {IMU_RECOMMENDED_RATE_HZ:g} Hz and more): "
                "record the IMU faster"
            )
        if imu.rate_hz > IMU_MAX_RATE_HZ:
            report.warnings.append(
                f"{where}: the IMU runs at {evidence}, faster than any IMU of its kind "
                f"({IMU_MAX_RATE_HZ:g} Hz at most, the VN-100's fastest output): the time "
                "stamps are wrong; check the time_base decision (read.time_base)"
            )
        bunch = imu.gaps.get("bunched")
        if bunch:
            report.warnings.append(
                f"{where}: the IMU's stamps come in bunches (median step "
                f"{bunch['median_step_s'] * 1e3:.3g} ms against {bunch['mean_step_s'] * 1e3:.3g} "
                f"ms on average: {imu.rate_hz:.3g} Hz over {imu.duration_s:.0f} s): the "
                "recording's clocks do not space the samples as the sensor did, and the "
                "estimators assume they do; re-record, or fix the driver's stamps"
            )
        if imu.rate_hz < IMU_RECOMMENDED_RATE_HZ:
            report.warnings.append(
                f"{where}: the IMU runs at {evidence}, below the recommended "
                f"{IMU_RECOMMENDED_RATE_HZ:g} Hz (estimators need {IMU_MIN_RATE_HZ:g} Hz)"
            )
    gps = report.stream("gps")
    lo, hi = GNSS_RATE_HZ
    if gps is not None and gps.samples > 1 and not lo <= gps.rate_hz <= hi:
        report.warnings.append(
            f"{gps.source}:{gps.topic}: GNSS fixes at a median {gps.rate_hz:.3g} Hz, outside "
            f"the {lo:g}-{hi:g} Hz the estimators were tested with"
        )


def assemble(
    streams: Sequence[NativeStream],
    cfg: Config,
    sources: Sequence[str],
    other_topics: Sequence[str] = (),
    require: Sequence[str] = ("imu", "gps"),
    *,
    allow_empty: bool = False,
) -> Recording:
    """Decide, check and convert native streams into a :class:`Recording`.

    Args:
        streams: every stream the readers found in the inputs.
        cfg: the reading configuration.
        sources: the input paths (for the report).
        other_topics: topics that play no role (for the report).
        require: roles that must be present ("imu", "mag", "gps"); missing ones are a
            :class:`TopicError` that lists what was found.
        allow_empty: True returns a recording without series when no stream plays a role
            (else a :class:`TopicError`).
    """
    imus = [s for s in streams if isinstance(s, NativeImu)]
    mags = [s for s in streams if isinstance(s, NativeMag)]
    gpss = [s for s in streams if isinstance(s, NativeGps)]
    raws = [s for s in streams if isinstance(s, NativeRawLines)]
    is_vn = [any(x.lstrip("b'\"[").startswith("$VN") for x in r.lines[:50]) for r in raws]
    vn_raws = [r for r, vn in zip(raws, is_vn, strict=True) if vn]
    # (not ``r not in vn_raws``: dataclasses holding arrays do not compare)
    gp_raws = [r for r, vn in zip(raws, is_vn, strict=True) if not vn]
    imu_n = _select("imu", imus)
    mag_cands: list[NativeImu | NativeMag] = [*mags]
    if imu_n is not None and imu_n.mag is not None:
        mag_cands.append(imu_n)
    mag_n = _select("mag", mag_cands)
    gps_n = _select("gps", gpss)
    found = "; ".join(s.origin.label() for s in streams) or "nothing"
    for role, present in (("imu", imu_n), ("mag", mag_n), ("gps", gps_n)):
        if role in require and present is None:
            raise TopicError(
                f"no {role.upper() if role != 'mag' else 'magnetometer'} stream in "
                f"{', '.join(sources)} (found: {found}); add the file that holds it"
            )
    report = ReadReport(sources=list(sources), other_topics=list(other_topics))
    imu = mag = att = None
    gnss = None
    fdec: Decision | None = None
    frame = "flu"
    if imu_n is not None:
        used = _attach_raw(imu_n, vn_raws)
        imu, mag, att, fdec = _imu(imu_n, cfg, report)
        frame = fdec.value if fdec else "flu"
        if used:
            report.notes.append(f"IMU raw lines taken from {used}")
    if isinstance(mag_n, NativeMag):
        mag = _mag(mag_n, frame, fdec, cfg, report)
    report.nmea.extend(
        nmea_summary(r)
        for r in gp_raws
        if any(x.lstrip("b'\"[").startswith("$G") for x in r.lines[:50])
    )
    if gps_n is not None:
        used = _attach_raw(gps_n, gp_raws)
        if used:
            report.notes.append(f"GPS raw lines taken from {used}")
        gnss = _gps(gps_n, cfg, report)
    if imu is None and mag is None and gnss is None and not allow_empty:
        raise TopicError(f"no IMU, magnetometer or GPS stream in {', '.join(sources)}")
    _check_rates(report, require)
    return Recording(imu=imu, mag=mag, gnss=gnss, attitude=att, report=report)
