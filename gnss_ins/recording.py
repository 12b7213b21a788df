"""A read recording: the plain series plus the report of how they were read.

The report holds every decision (units, frame, time base) with its evidence, and every
count of what was dropped, repaired or suspicious, so nothing is lost silently.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from gnss_ins.series import AttitudeSeries, GnssSeries, ImuSeries, MagSeries


@dataclass(frozen=True)
class Decision:
    """One inference the reader made, its value, and why."""

    name: str  # "time_base", "mag_unit", "imu_frame", ...
    value: str
    evidence: str
    overridden: bool = False  # True when the config forced the value


@dataclass
class StreamReport:
    """What was read for one role (imu, mag, gps, attitude)."""

    role: str
    source: str
    topic: str
    msgtype: str
    messages: int  # messages / rows in the file for this stream
    samples: int  # samples kept in the series
    duration_s: float = 0.0
    rate_hz: float = 0.0
    gaps: dict[str, Any] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)  # dropped / repaired / suspicious
    decisions: list[Decision] = field(default_factory=list)
    raw_field: str = ""


@dataclass
class ReadReport:
    """Everything a reader has to say about the inputs."""

    sources: list[str]
    streams: list[StreamReport] = field(default_factory=list)
    other_topics: list[str] = field(default_factory=list)  # topics not used, with types
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  # data the estimators may not suit
    nmea: list[dict[str, Any]] = field(default_factory=list)  # raw NMEA streams: sentences, sky

    def stream(self, role: str) -> StreamReport | None:
        for s in self.streams:
            if s.role == role:
                return s
        return None


@dataclass(frozen=True)
class Recording:
    """The plain series of one drive and the report of how they were read."""

    imu: ImuSeries | None
    mag: MagSeries | None
    gnss: GnssSeries | None
    attitude: AttitudeSeries | None
    report: ReadReport


INFORMATIVE_COUNTS = ("raw_ok",)
"""Counts that say nothing went wrong (every raw line checked out): in ``summary.json``,
left off the console."""


def reading_summary(report: ReadReport) -> dict[str, Any]:
    """Every count, note and warning of the read, for an estimator's ``summary.json``.

    The one copy of a :class:`ReadReport` that every command using a recording carries
    (``smooth``, ``baseline``, ``calibrate``, ``allan``, ``tune``, ``study``; ``eval`` from
    the run's summary): per stream its messages, samples, rate, time base and counts; ``dropped``
    the messages or rows of each role that did not become samples (messages − samples:
    every count of a drop adds up to it); the reader's notes and warnings as they are.
    """
    streams = []
    dropped: dict[str, int] = {}
    for s in report.streams:
        if s.role != "attitude":
            dropped[s.role] = dropped.get(s.role, 0) + max(s.messages - s.samples, 0)
        streams.append(
            {
                "role": s.role,
                "source": s.source,
                "topic": s.topic,
                "messages": s.messages,
                "samples": s.samples,
                "rate_hz": s.rate_hz,
                "decisions": {d.name: d.value for d in s.decisions},
                "counts": dict(s.counts),
            }
        )
    return {
        "streams": streams,
        "dropped": dropped,
        "notes": list(report.notes),
        "warnings": list(report.warnings),
    }


def reading_dropped(reading: dict[str, Any]) -> int:
    """The messages or rows of every role that did not become samples, in all (the sum of
    :func:`reading_summary`'s ``dropped``): a study's ``read_dropped`` column."""
    return int(sum(reading.get("dropped", {}).values()))


def reading_lines(reading: dict[str, Any], of: str = "") -> list[str]:
    """The console's lines for :func:`reading_summary`: each stream with something counted,
    and each note (the warnings go with the estimator's own). ``of``: the recording's name,
    for a command that reads several one by one (``allan``, a study's drives)."""
    lines = []
    where = f" (of {of})" if of else ""
    for s in reading.get("streams", []):
        shown = {k: v for k, v in s["counts"].items() if v and k not in INFORMATIVE_COUNTS}
        if shown:
            counts = ", ".join(f"{k} {v}" for k, v in sorted(shown.items()))
            lines.append(
                f"  read {s['role']} {s['topic']}{where}: {s['samples']} samples of "
                f"{s['messages']} messages; {counts}"
            )
    lines += [f"  read note{where}: {n}" for n in reading.get("notes", [])]
    return lines


CIRCLES = "the circles"
"""How the console and the reports name the circles a run calibrated from (``--calib-from``),
whose read is ``calibration_reading`` beside the drive's ``reading``."""


def circles_warnings(reading: dict[str, Any]) -> list[str]:
    """:func:`reading_warnings` of the circles a run calibrated from."""
    return [f"reading {CIRCLES}: {w}" for w in reading.get("warnings", [])]


def reading_warnings(reading: dict[str, Any]) -> list[str]:
    """The reader's warnings, as an estimator's summary lists them (said to be the read's)."""
    return [f"reading: {w}" for w in reading.get("warnings", [])]
