"""StepBuffer: the nodes' reorder buffer releases strictly in index order, whatever the arrival order."""
import itertools

import pytest

from fgs_nodes.nodes.stepbuffer import StepBuffer


@pytest.mark.parametrize("order", list(itertools.permutations(range(4))))
def test_two_slots_release_in_step_order_for_any_arrival_order(order):
    b = StepBuffer(2)
    released = []
    arrivals = [(k, slot) for k in order for slot in (1, 0)]
    for k, slot in arrivals:
        assert b.put(k, (k, slot), slot=slot)
        released += list(b.pop_ready())
    assert [k for k, _ in released] == [0, 1, 2, 3]
    assert all(v == ((k, 0), (k, 1)) for k, v in released)
    assert b.next == 4 and len(b) == 0


def test_released_indices_are_refused_and_take_skips_ahead():
    b = StepBuffer()
    b.put(0, "a")
    assert list(b.pop_ready()) == [(0, ("a",))]
    assert not b.put(0, "late") and 0 not in b
    b.put(3, "d")
    b.put(1, "b")
    assert list(b.pop_ready()) == [(1, ("b",))]            # 2 is missing: 3 waits
    assert b.take(3) == "d" and b.next == 4 and len(b) == 0  # take releases 3 and everything below
    assert b.take(10, default="none") == "none" and b.next == 11


def test_partial_rows_and_views():
    b = StepBuffer(3, start=5)
    b.put(5, "x", slot=2)
    assert b.has(5, slot=2) and not b.has(5, slot=0) and not b.complete(5)
    assert b.get(5, slot=2) == "x" and b.get(5, "d", slot=1) == "d"
    b.put(7, "y")
    assert b.indices() == [5, 7]
    assert b.take_row(5) == (None, None, "x") and b.next == 6
    with pytest.raises(ValueError):
        StepBuffer(0)
