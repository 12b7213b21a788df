"""``gnss-ins inspect``: what a recording holds, and what the reader decided about it.

For each input: the streams found (topic, type, role), counts, rates, duration, largest
gaps, the detected units / frame / time base with their evidence, every count of dropped
or suspicious data, the GPS fix-quality histogram, and the stationary intervals.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gnss_ins import __version__
from gnss_ins.config.common import Config
from gnss_ins.errors import TopicError
from gnss_ins.io.assemble import ROLE_OPTION
from gnss_ins.io.lines import fix_quality_text
from gnss_ins.io.load import load_recording, split_choice
from gnss_ins.recording import Recording
from gnss_ins.stationary import stationary_intervals


def summarize(rec: Recording, cfg: Config) -> dict[str, Any]:
    """The inspect report of one read recording, as plain JSON-ready data."""
    out: dict[str, Any] = {
        "sources": rec.report.sources,
        "streams": [dataclasses.asdict(s) for s in rec.report.streams],
        "other_topics": rec.report.other_topics,
        "notes": rec.report.notes,
        "warnings": rec.report.warnings,
        "nmea": rec.report.nmea,
    }
    physical: dict[str, Any] = {}
    if rec.imu is not None:
        t0 = int(rec.imu.stamp_ns[0])
        iv = stationary_intervals(
            rec.imu.stamp_ns, rec.imu.accel_mps2, rec.imu.gyro_radps, cfg.stationary
        )
        out["stationary_intervals"] = [
            {
                "start_s": round((a - t0) / 1e9, 2),
                "end_s": round((b - t0) / 1e9, 2),
                "duration_s": round((b - a) / 1e9, 2),
            }
            for a, b in iv
        ]
        mask = np.zeros(len(rec.imu), dtype=bool)
        for a, b in iv:
            mask |= (rec.imu.stamp_ns >= a) & (rec.imu.stamp_ns <= b)
        sel = rec.imu.accel_mps2[mask] if mask.any() else rec.imu.accel_mps2
        physical["gravity_mps2"] = round(float(np.linalg.norm(sel.mean(axis=0))), 3)
        physical["gravity_from"] = "stationary intervals" if mask.any() else "whole recording"
    if rec.mag is not None:
        b = np.linalg.norm(rec.mag.field_t, axis=1) * 1e6
        physical["mag_field_ut"] = {
            "median": round(float(np.median(b)), 2),
            "p5": round(float(np.percentile(b, 5)), 2),
            "p95": round(float(np.percentile(b, 95)), 2),
        }
    if rec.gnss is not None:
        g = rec.gnss
        fixes = Counter(int(f) for f in g.fix_quality)
        out["gps_fix_histogram"] = {str(k): v for k, v in sorted(fixes.items())}
        physical["position_deg"] = {
            "lat_median": round(float(np.median(g.lat_deg)), 6),
            "lon_median": round(float(np.median(g.lon_deg)), 6),
        }
        if np.isfinite(g.hdop).any():
            physical["hdop_median"] = round(float(np.nanmedian(g.hdop)), 2)
    out["physical"] = physical
    return out


def inspect_inputs(
    paths: Sequence[Path | str],
    cfg: Config | None = None,
    msg_dirs: Sequence[Path | str] = (),
    topics: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Read each input on its own and summarise it (see module docstring)."""
    cfg = cfg or Config()
    chosen = topics or {}
    inputs = []
    found: set[tuple[str, str]] = set()
    unused: list[str] = []
    for p in paths:
        mine = {}
        for role, value in chosen.items():
            file, topic = split_choice(value)
            if file is None or Path(file).resolve() == Path(p).resolve():
                mine[role] = topic
        rec = load_recording([p], cfg, msg_dirs, mine, require=(), check_topics=False)
        found |= {(s.role, s.topic) for s in rec.report.streams}
        unused += [f"{s.source}:{s.topic} ({s.msgtype})" for s in rec.report.streams]
        unused += rec.report.other_topics
        inputs.append(summarize(rec, cfg) | {"path": str(p)})
    for role, value in chosen.items():
        topic = split_choice(value)[1]
        if (role, topic) not in found:
            listed = list(dict.fromkeys(unused))
            raise TopicError(
                f"{ROLE_OPTION[role]} {value}: no {role} stream on topic {topic} in "
                f"{', '.join(str(p) for p in paths)}; the topics there are: "
                f"{'; '.join(listed) or 'none'}"
            )
    return {"gnss_ins_version": __version__, "inputs": inputs}


def _fmt_counts(counts: dict[str, int]) -> str:
    shown = {k: v for k, v in counts.items() if v}
    return ", ".join(f"{k} {v}" for k, v in sorted(shown.items())) or "none"


def plural(n: int, word: str) -> str:
    """``1 interval``, ``3 intervals``."""
    return f"{n} {word}{'' if n == 1 else 's'}"


def physical_lines(phys: dict[str, Any]) -> list[str]:
    """The physical checks (gravity, field, position) as lines with units."""
    out = []
    if "gravity_mps2" in phys:
        out.append(f"  gravity: {phys['gravity_mps2']:.3f} m/s² (from the {phys['gravity_from']})")
    if "mag_field_ut" in phys:
        b = phys["mag_field_ut"]
        out.append(
            f"  magnetic field: median {b['median']:.1f} µT "
            f"(5th–95th percentile {b['p5']:.1f}–{b['p95']:.1f} µT)"
        )
    if "position_deg" in phys:
        p = phys["position_deg"]
        hdop = f"; HDOP median {phys['hdop_median']:.1f}" if "hdop_median" in phys else ""
        out.append(
            f"  position (median lat, lon): {p['lat_median']:.6f}°, {p['lon_median']:.6f}°{hdop}"
        )
    return out


def format_text(report: dict[str, Any]) -> str:
    """The inspect report as text for a terminal."""
    lines: list[str] = []
    for inp in report["inputs"]:
        lines.append(f"== {inp['path']}")
        for s in inp["streams"]:
            lines.append(
                f"  {s['role']:<8} {s['topic']} ({s['msgtype']}): {s['samples']} samples "
                f"of {s['messages']} messages, {s['rate_hz']:.2f} Hz, {s['duration_s']:.1f} s"
            )
            gaps = s.get("gaps") or {}
            if gaps.get("count"):
                big = ", ".join(f"{g['length_s']} s at {g['at_s']} s" for g in gaps["largest"])
                lines.append(
                    f"           gaps: {gaps['count']} > {gaps['threshold_s']} s (largest: {big})"
                )
            if s.get("raw_field"):
                lines.append(f"           raw lines: field '{s['raw_field']}'")
            for d in s["decisions"]:
                forced = " [forced]" if d["overridden"] else ""
                lines.append(f"           {d['name']}: {d['value']}{forced} ({d['evidence']})")
            if s["role"] != "attitude":
                lines.append(f"           counts: {_fmt_counts(s['counts'])}")
        if "gps_fix_histogram" in inp:
            hist = {int(k): v for k, v in inp["gps_fix_histogram"].items()}
            lines.append(f"  GPS fix quality: {fix_quality_text(hist)}")
        if "stationary_intervals" in inp:
            iv = inp["stationary_intervals"]
            shown = ", ".join(f"{i['start_s']:.1f}–{i['end_s']:.1f} s" for i in iv[:8])
            more = f" (+{len(iv) - 8} more)" if len(iv) > 8 else ""
            lines.append(
                f"  stationary: {plural(len(iv), 'interval')}{': ' + shown if iv else ''}{more}"
            )
        for nm in inp.get("nmea", []):
            kinds = ", ".join(f"{k} {v}" for k, v in nm["sentences"].items())
            lines.append(f"  NMEA {nm['topic']}: {kinds or 'no sentences'}")
            sky = nm.get("satellites_in_view")
            if sky:
                lo, hi = sky["in_view_range"]
                snr = (
                    f"SNR median {sky['snr_dbhz_median']:.0f} dB-Hz, max {sky['snr_dbhz_max']:.0f}"
                    if sky["snr_dbhz_median"] is not None
                    else "no SNR"
                )
                lines.append(
                    f"           satellites in view (GSV, {sky['sets']} sets): median "
                    f"{sky['in_view_median']:.0f} ({lo}-{hi}), tracked "
                    f"{sky['tracked_median']:.0f}, {snr}"
                )
        lines += physical_lines(inp["physical"])
        for t in inp["other_topics"]:
            lines.append(f"  unused topic: {t}")
        for n in inp["notes"]:
            lines.append(f"  note: {n}")
        for w in inp.get("warnings", []):
            lines.append(f"  warning: {w}")
    return "\n".join(lines)
