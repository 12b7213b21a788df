"""Checks on GPS outage windows (``--gps-outage START_S:DURATION_S``) that need the drive,
for both estimators; the window type and its parser are :mod:`gnss_ins.fixes`' (one for
both).

A window is in seconds from the first message of any stream of the drive. One that starts
after the drive ends is refused (it would withhold nothing without a word), and one that
withholds no fix inside the drive is reported by the estimators as a warning.
"""

from __future__ import annotations

from collections.abc import Sequence

from gnss_ins.errors import InputError
from gnss_ins.fixes import Outage, parse_outage


def _text(o: Outage) -> str:
    return f"{o.start_s:g}:{o.duration_s:g}"


def outage(start_s: float, duration_s: float) -> Outage:
    """A window given as numbers, checked as ``--gps-outage`` is (finite, start ≥ 0,
    duration > 0)."""
    return parse_outage(f"{start_s!r}:{duration_s!r}")


def check_within_drive(outages: Sequence[Outage], end_s: float) -> None:
    """Refuse windows that start after the drive's last message (``end_s`` from the first).

    Raises:
        InputError: naming the window and the drive's length.
    """
    for o in outages:
        if o.start_s >= end_s:
            raise InputError(
                f"--gps-outage {_text(o)}: starts after the drive ends (its last message is "
                f"{end_s:.1f} s after the first); choose a window inside the drive"
            )


def empty_window_warnings(outages: Sequence[Outage], withheld: Sequence[int]) -> list[str]:
    """A warning for each window that withholds no fix (a gap in the GPS already?)."""
    return [
        f"--gps-outage {_text(o)} withholds no fix (the GPS has none in that window): it "
        "tests nothing"
        for o, n in zip(outages, withheld, strict=True)
        if n == 0
    ]
