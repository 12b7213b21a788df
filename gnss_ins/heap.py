"""The Python heap while the outputs are written: the solve's objects kept out of the
collector's full passes.

After a solve the heap holds ~120 000 objects the output stages never free (the problem, the
solution, the recording). Drawing six figures creates a million short-lived matplotlib
objects, and every so often CPython's collector then walks the whole heap (a full pass of
generation 2: 0.07 s on the 60-minute drive, 10 % of the report). :func:`frozen_heap` moves
the objects alive on entry to the permanent generation (:func:`gc.freeze`), where full passes
skip them, and returns them to the collector on exit (:func:`gc.unfreeze`): nothing is kept
alive longer than without it, and cycles among the objects created inside are collected as
usual.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def frozen_heap() -> Iterator[None]:
    """The objects alive on entry skipped by the collector until exit (inside another
    :func:`frozen_heap`, or with objects frozen by someone else, it changes nothing)."""
    if gc.get_freeze_count():
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
