"""One progress helper for every command: stage lines and bars over runs, on stderr.

Library functions take a plain ``progress: Callable[[str], None] | None`` for stage lines
(they never print); the command layer passes a :class:`Progress`, which writes them to
stderr and is silent with ``--quiet``. Loops over many items (study runs, files) use
:meth:`Progress.bar`, a tqdm bar with the ETA and a failure count (tqdm: well kept, handles
terminals and pipes, rate and ETA smoothing; no hand-written bar).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import NoReturn, TextIO

from tqdm import tqdm


class Bar:
    """A bar over ``total`` items: :meth:`advance` after each, counting failures."""

    def __init__(self, bar: tqdm[NoReturn] | None) -> None:
        self._bar = bar
        self.failed = 0

    def advance(self, n: int = 1, *, failed: bool = False) -> None:
        if failed:
            self.failed += n
        if self._bar is not None:
            if failed:
                self._bar.set_postfix_str(f"{self.failed} failed", refresh=False)
            self._bar.update(n)

    def note(self, text: str) -> None:
        """A line above the bar (it stays drawn below)."""
        if self._bar is not None:
            self._bar.write(text, file=self._bar.fp)


class Progress:
    """Stage lines (``progress("reading drive.bag")``) and bars, or nothing when quiet."""

    def __init__(self, *, quiet: bool = False, stream: TextIO | None = None) -> None:
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self._t0 = time.monotonic()

    def __call__(self, line: str) -> None:
        if self.quiet:
            return
        self.stream.write(f"  [{time.monotonic() - self._t0:5.1f} s] {line}\n")
        self.stream.flush()

    @contextmanager
    def bar(self, total: int, desc: str, unit: str = "run") -> Iterator[Bar]:
        """A tqdm bar over ``total`` items (ETA, rate, failures); none when quiet."""
        if self.quiet:
            yield Bar(None)
            return
        with tqdm(total=total, desc=desc, unit=unit, file=self.stream, dynamic_ncols=True) as t:
            yield Bar(t)


def silent(_line: str) -> None:
    """The ``progress`` of a library call nobody watches."""
