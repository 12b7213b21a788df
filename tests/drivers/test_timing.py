"""Host stamps: monotonic-based (a wall-clock step changes nothing), strictly increasing."""

from __future__ import annotations

from drivers.timing import HostClock, LineStamper

EPOCH0 = 1_711_303_183_000_000_000


class FakeClocks:
    def __init__(self) -> None:
        self.mono = 5_000_000_000
        self.wall = EPOCH0

    def monotonic_ns(self) -> int:
        return self.mono

    def time_ns(self) -> int:
        return self.wall


def test_a_wall_clock_step_does_not_move_stamps() -> None:
    c = FakeClocks()
    clock = HostClock(c.monotonic_ns, c.time_ns)
    c.mono += 1_000_000_000
    before = clock.epoch_ns(c.mono)
    c.wall -= 3600 * 10**9  # NTP steps the wall clock back an hour
    c.mono += 1_000_000_000
    after = clock.epoch_ns(c.mono)
    assert before == EPOCH0 + 1_000_000_000
    assert after == EPOCH0 + 2_000_000_000
    assert clock.elapsed_s() == 2.0


def test_lines_of_one_read_are_back_dated_by_wire_time() -> None:
    c = FakeClocks()
    clock = HostClock(c.monotonic_ns, c.time_ns)
    stamper = LineStamper(clock, baud=10_000)  # 1 ms a byte at 8N1
    read = c.mono + 1_000_000_000
    # Lines end at bytes 100 and 250 of a 300-byte read: 200 and 50 bytes arrived after them.
    stamps = stamper.stamps(read, 300, [100, 250])
    assert stamps == [EPOCH0 + 800_000_000, EPOCH0 + 950_000_000]
    assert stamper.repaired == 0


def test_stamps_increase_strictly_and_repairs_are_counted() -> None:
    c = FakeClocks()
    clock = HostClock(c.monotonic_ns, c.time_ns)
    stamper = LineStamper(clock, baud=10_000)
    first = stamper.stamps(c.mono + 1_000_000_000, 10, [10])
    # A late read whose first line would be stamped before the previous line.
    second = stamper.stamps(c.mono + 1_000_000_000, 2000, [100, 2000])
    assert second[0] == first[0] + 1 and second[1] == first[0] + 2
    assert stamper.repaired == 2


def test_a_burst_is_compressed_between_the_previous_read_and_this_one() -> None:
    c = FakeClocks()
    clock = HostClock(c.monotonic_ns, c.time_ns)
    stamper = LineStamper(clock, baud=10_000)  # 1 ms a byte
    stamper.opened(c.mono)
    first = stamper.stamps(c.mono + 100_000_000, 50, [50])  # 100 ms after the open
    # 10 ms later a 300-byte read ends lines at 100, 200, 300: by wire time they would
    # reach back 200 ms, before the previous read; they are fitted into those 10 ms.
    burst = stamper.stamps(c.mono + 110_000_000, 300, [100, 200, 300])
    assert first == [EPOCH0 + 100_000_000]
    assert burst == [EPOCH0 + 100_000_000 + 1, EPOCH0 + 105_000_000, EPOCH0 + 110_000_000]
    assert stamper.repaired == 1  # only the line that lands exactly on the previous read


def test_the_open_time_bounds_the_first_read() -> None:
    c = FakeClocks()
    clock = HostClock(c.monotonic_ns, c.time_ns)
    stamper = LineStamper(clock, baud=10_000)
    stamper.opened(c.mono + 50_000_000)
    stamps = stamper.stamps(c.mono + 60_000_000, 1000, [500, 1000])
    # By wire time the first line would have ended 500 ms before the read: at the earliest
    # it ended when the port opened.
    assert stamps == [EPOCH0 + 50_000_000, EPOCH0 + 60_000_000] and stamper.repaired == 0
