"""frozen_heap: the objects alive on entry are out of the collector's passes until exit."""

from __future__ import annotations

import gc

from gnss_ins.heap import frozen_heap


def test_the_heap_is_frozen_inside_and_given_back_after() -> None:
    assert gc.get_freeze_count() == 0
    with frozen_heap():
        frozen = gc.get_freeze_count()
        assert frozen > 0
        with frozen_heap():  # nested: changes nothing
            assert gc.get_freeze_count() == frozen
        assert gc.get_freeze_count() == frozen
    assert gc.get_freeze_count() == 0


def test_cycles_made_inside_are_collected() -> None:
    class Node:
        other: Node

    with frozen_heap():
        a, b = Node(), Node()
        a.other, b.other = b, a
        del a, b
        assert gc.collect() >= 2


def test_the_heap_is_given_back_when_the_block_raises() -> None:
    try:
        with frozen_heap():
            raise RuntimeError("a failed stage")
    except RuntimeError:
        pass
    assert gc.get_freeze_count() == 0
