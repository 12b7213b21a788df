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
