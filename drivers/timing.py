"""Host time stamps of received lines: monotonic, mapped once to the epoch.

Every line is stamped when its bytes are read, from ``time.monotonic_ns()``. The monotonic
clock is mapped to the Unix epoch once, when the recording starts (``time.time_ns()``), so an
NTP step or a manual clock change during a drive can neither reorder samples nor open a
false gap: stamps keep the host's steady time from the first one on (a slow drift of the
monotonic clock against UTC, a few ppm, is not corrected).

A read returns every byte that has arrived since the last one, possibly several lines.
Each line is then stamped at the estimated arrival of its last byte: the read time minus the
wire time of the bytes that followed it in the chunk (10 bits a byte at 8N1). Those bytes
all arrived after the previous read (or after the port was opened), so when the wire times
reach back further (bytes delivered in a burst, as a pty or a USB adapter does), the
read's stamps are compressed, keeping their order and proportions, into the interval
between the previous read and this one. Within one device, stamps increase strictly: a
stamp that still would not is set 1 ns after the previous one and counted
(``stamps_repaired``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import NamedTuple

from gnss_ins.conventions import NS_PER_S

BITS_PER_BYTE_8N1 = 10
"""Start bit, 8 data bits, stop bit."""


class TimedLine(NamedTuple):
    """A received sentence and its host stamp (ns since the epoch)."""

    stamp_ns: int
    line: bytes


class HostClock:
    """The recording's time base: ``monotonic_ns`` mapped once to epoch nanoseconds."""

    def __init__(
        self,
        monotonic_ns: Callable[[], int] = time.monotonic_ns,
        time_ns: Callable[[], int] = time.time_ns,
    ) -> None:
        self.monotonic_ns = monotonic_ns
        self.mono0_ns = monotonic_ns()
        self.epoch0_ns = time_ns()

    def epoch_ns(self, mono_ns: int) -> int:
        """The epoch stamp of a ``monotonic_ns`` reading."""
        return self.epoch0_ns + (mono_ns - self.mono0_ns)

    def elapsed_s(self, mono_ns: int | None = None) -> float:
        """Seconds since the clock was made (now, or at ``mono_ns``)."""
        now = self.monotonic_ns() if mono_ns is None else mono_ns
        return (now - self.mono0_ns) / NS_PER_S


class LineStamper:
    """Stamps for the lines of each read of one device (see the module docstring)."""

    def __init__(self, clock: HostClock, baud: int) -> None:
        self.clock = clock
        self.baud = baud
        self.last_ns = -1
        self.repaired = 0
        self._since_mono_ns: int | None = None

    def opened(self, mono_ns: int) -> None:
        """The port was (re)opened at ``mono_ns``: nothing read later arrived before."""
        self._since_mono_ns = mono_ns

    def stamps(self, read_mono_ns: int, chunk_len: int, ends: Sequence[int]) -> list[int]:
        """Epoch stamps of lines ending at byte offsets ``ends`` of a chunk of ``chunk_len``.

        Args:
            read_mono_ns: ``monotonic_ns`` right after the read returned.
            chunk_len: bytes the read returned.
            ends: for each line, the offset just past its line end within the chunk.
        """
        ns_per_byte = BITS_PER_BYTE_8N1 * NS_PER_S / self.baud
        back_ns = [round((chunk_len - end) * ns_per_byte) for end in ends]
        since = self._since_mono_ns
        self._since_mono_ns = read_mono_ns
        if since is not None and back_ns and read_mono_ns - back_ns[0] < since:
            room = max(read_mono_ns - since, 0)
            scale = room / back_ns[0]
            back_ns = [round(b * scale) for b in back_ns]
        out = []
        for back in back_ns:
            stamp = self.clock.epoch_ns(read_mono_ns - back)
            if stamp <= self.last_ns:
                stamp = self.last_ns + 1
                self.repaired += 1
            self.last_ns = stamp
            out.append(stamp)
        return out
