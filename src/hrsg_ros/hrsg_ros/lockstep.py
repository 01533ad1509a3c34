"""Per-sample processing of the node shells: the input buffer and the fail-at-sample test hook.

Lockstep nodes never depend on the DDS arrival order ACROSS topics: every input goes into a
:class:`SampleBuffer` keyed by ``sample_index``, and sample k is processed once all its inputs
are present, strictly in order.
"""
from __future__ import annotations

from typing import Any, Generic, TypeVar

T = TypeVar("T")


class SampleBuffer(Generic[T]):
    """The messages of one input, keyed by ``sample_index`` (bounded: oldest dropped first).

    Lockstep nodes never depend on the DDS arrival order ACROSS topics: they put every message
    here and process sample k once all its inputs for k (or k-1) are present.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self._items: dict[int, T] = {}
        self._latest: tuple[int, T] | None = None
        self.dropped = 0

    def put(self, k: int, item: T) -> None:
        """Store ``item`` for sample ``k`` (a repeated k overwrites)."""
        self._items[k] = item
        if self._latest is None or k >= self._latest[0]:
            self._latest = (k, item)
        while len(self._items) > self.capacity:
            del self._items[min(self._items)]
            self.dropped += 1

    def get(self, k: int) -> T | None:
        """The item of sample ``k`` (None if absent)."""
        return self._items.get(k)

    def pop(self, k: int) -> T | None:
        """Remove and return the item of sample ``k`` (None if absent)."""
        return self._items.pop(k, None)

    def __contains__(self, k: object) -> bool:
        return k in self._items

    def __len__(self) -> int:
        return len(self._items)

    def latest(self) -> tuple[int, T] | None:
        """``(k, item)`` with the highest k ever put (kept even after it was popped)."""
        return self._latest

    def discard_below(self, k: int) -> None:
        """Forget every sample older than ``k``."""
        for old in [i for i in self._items if i < k]:
            del self._items[old]


class FailHook:
    """TEST HOOK (parameter ``fail_at_sample``): raise once sample k is reached.

    Lets the tests check that ``hrsg run`` names a failing node and shows its last log lines.
    Off (-1) in config/graph.yaml.
    """

    def __init__(self, node: Any, fail_at_sample: int) -> None:
        self._node = node
        self._at = fail_at_sample

    def check(self, k: int) -> None:
        """Raise RuntimeError (after an error log line) once ``k >= fail_at_sample >= 0``."""
        if self._at >= 0 and k >= self._at:
            self._node.get_logger().error(f"test hook fail_at_sample={self._at}: "
                                          f"failing at sample {k}")
            raise RuntimeError(f"{self._node.get_name()}: test hook fail_at_sample reached "
                               f"at sample {k}")
