"""A step-indexed reorder buffer (ROS-free): the nodes' one way to put messages back in step order.

Topics deliver in any order across publishers; a lockstep node must process
step k only once everything it needs for step k is in. :class:`StepBuffer`
holds values by index (a step, or a frame sequence number), with one slot per
input stream, and releases them strictly in index order from :attr:`next`.
"""
from __future__ import annotations

from typing import Any, Iterator

_EMPTY = object()


class StepBuffer:
    """Values keyed by index ``k >= next``, released in index order.

    Parameters
    ----------
    slots : int
        Input streams per index (e.g. 2 for the plant: attitude and FSM state); an index is
        complete when every slot holds a value.
    start : int
        The first index to release.
    """

    __slots__ = ("next", "_slots", "_items")

    def __init__(self, slots: int = 1, *, start: int = 0):
        if slots < 1:
            raise ValueError(f"slots: expected >= 1, got {slots}")
        self.next = int(start)
        self._slots = slots
        self._items: dict[int, list] = {}

    def put(self, k: int, value: Any, *, slot: int = 0) -> bool:
        """Hold ``value`` for index ``k`` in ``slot``; False (and nothing held) when ``k`` was released."""
        if k < self.next:
            return False
        row = self._items.get(k)
        if row is None:
            row = self._items[k] = [_EMPTY] * self._slots
        row[slot] = value
        return True

    def has(self, k: int, *, slot: int = 0) -> bool:
        """Whether index ``k`` holds a value in ``slot``."""
        row = self._items.get(k)
        return row is not None and row[slot] is not _EMPTY

    def get(self, k: int, default: Any = None, *, slot: int = 0) -> Any:
        """The value held for ``k`` in ``slot`` (``default`` if none), left in place."""
        row = self._items.get(k)
        return default if row is None or row[slot] is _EMPTY else row[slot]

    def complete(self, k: int) -> bool:
        """Whether every slot of index ``k`` holds a value."""
        row = self._items.get(k)
        return row is not None and all(v is not _EMPTY for v in row)

    def take_row(self, k: int | None = None, default: Any = None) -> tuple:
        """Release index ``k`` (default :attr:`next`) and everything below it; return its values by
        slot (``default`` where a slot held none). :attr:`next` becomes at least ``k + 1``."""
        k = self.next if k is None else k
        row = self._items.pop(k, None)
        for stale in [i for i in self._items if i < k]:
            del self._items[stale]
        self.next = max(self.next, k + 1)
        return tuple(default if row is None or v is _EMPTY else v for v in (row or [_EMPTY] * self._slots))

    def take(self, k: int | None = None, default: Any = None, *, slot: int = 0) -> Any:
        """:meth:`take_row`'s value in ``slot``."""
        return self.take_row(k, default)[slot]

    def indices(self) -> list[int]:
        """The held indices, ascending."""
        return sorted(self._items)

    def pop_ready(self) -> Iterator[tuple[int, tuple]]:
        """Release every complete index from :attr:`next` on, in order: ``(k, values by slot)``."""
        while self.complete(self.next):
            k = self.next
            row = self._items.pop(k)
            self.next = k + 1
            yield k, tuple(row)

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, k: int) -> bool:
        return k in self._items
