"""GPS outage windows (``--gps-outage START_S:DURATION_S``): one parser and one check for
both estimators.

A window is in seconds from the first message of any stream of the drive; its fixes are
withheld from the estimate and the errors are read at them. The start must be a finite
number ≥ 0 and the duration a finite number > 0; a window that starts after the drive
ends is refused (it would withhold nothing without a word), and one that withholds no fix
inside the drive is reported by the estimators as a warning.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.errors import InputError

EXAMPLE = "120:30"


@dataclass(frozen=True)
class Outage:
    """A window of withheld GPS fixes, seconds from the first message."""

    start_s: float
    duration_s: float

    def covers(self, t_s: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Which of the times (s from the first message) lie inside the window."""
        out: NDArray[np.bool_] = (t_s >= self.start_s) & (t_s < self.start_s + self.duration_s)
        return out

    @property
    def text(self) -> str:
        return f"{self.start_s:g}:{self.duration_s:g}"


def parse_outage(text: str) -> Outage:
    """``START_S:DURATION_S`` (seconds) as an :class:`Outage`.

    Raises:
        InputError: not two numbers, not finite, a negative start or a duration ≤ 0.
    """
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        start, duration = float(parts[0]), float(parts[1])
    except ValueError:
        raise InputError(
            f"--gps-outage {text!r}: expected START_S:DURATION_S in seconds, e.g. {EXAMPLE}"
        ) from None
    return outage(start, duration, f"--gps-outage {text!r}")


def outage(start_s: float, duration_s: float, what: str | None = None) -> Outage:
    """A checked :class:`Outage` (the library's entry for windows given as numbers)."""
    name = what or f"--gps-outage {start_s:g}:{duration_s:g}"
    if not (math.isfinite(start_s) and math.isfinite(duration_s)):
        raise InputError(f"{name}: the start and the duration must be finite numbers of seconds")
    if start_s < 0 or duration_s <= 0:
        raise InputError(f"{name}: the start must be ≥ 0 and the duration > 0 seconds")
    return Outage(float(start_s), float(duration_s))


def check_within_drive(outages: Sequence[Outage], end_s: float) -> None:
    """Refuse windows that start after the drive's last message (``end_s`` from the first).

    Raises:
        InputError: naming the window and the drive's length.
    """
    for o in outages:
        if o.start_s >= end_s:
            raise InputError(
                f"--gps-outage {o.text}: starts after the drive ends (its last message is "
                f"{end_s:.1f} s after the first); choose a window inside the drive"
            )


def empty_window_warnings(outages: Sequence[Outage], withheld: Sequence[int]) -> list[str]:
    """A warning for each window that withholds no fix (a gap in the GPS already?)."""
    return [
        f"--gps-outage {o.text} withholds no fix (the GPS has none in that window): it "
        "tests nothing"
        for o, n in zip(outages, withheld, strict=True)
        if n == 0
    ]
