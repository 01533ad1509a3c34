"""Per-sample processing of the node shells: input buffer, sample alignment, fail-at-sample hook.

Lockstep nodes never depend on the DDS arrival order ACROSS topics: every input goes into a
:class:`SampleBuffer` keyed by ``sample_index``, and :class:`SampleAligner` hands sample k over
once all its inputs are present, strictly in order.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from hrsg_core import names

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


#: How a realtime sample takes an input: the item of the same sample (the sample waits for it),
#: the newest item of any sample, or the same sample's item if there, else the newest.
SAME, NEWEST, SAME_OR_NEWEST = "same", "newest", "same_or_newest"


@dataclass
class _Input:
    buffer: SampleBuffer[Any]
    lag: int
    first: Callable[[], Any] | None
    realtime: str
    default: Callable[[], Any] | None


class SampleAligner:
    """Lines a node's inputs up by ``sample_index`` and calls ``on_sample(k, items)`` once per
    complete sample (``items``: input name -> item).

    Inputs are registered with :meth:`add`: ``lag`` 0 takes sample k's item, 1 sample k-1's
    (``first()`` stands in for k < lag; None: wait). :meth:`put` stores an item (items of samples
    already handled are dropped) and hands over what became complete.

    * lockstep: sample ``next`` is handed over once every input has its item, in order; the
      items are removed.
    * realtime: the newest item of the ``trigger`` input, if its sample k >= ``next``, is handed
      over once the ``SAME`` inputs have sample k; ``NEWEST`` inputs give their newest item
      (``default()`` if none); older items are forgotten. Only a lag-0 input's item triggers.

    ``next``: the first sample not yet handled; ``on_sample`` returns True when it has handled
    sample k (then ``next`` is k+1). Raises ValueError for an unknown mode, input or lag.
    """

    def __init__(self, mode: str, capacity: int, on_sample: Callable[[int, dict[str, Any]], bool],
                 trigger: str) -> None:
        if mode not in (names.LOCKSTEP, names.REALTIME):
            raise ValueError(f"timing mode {mode!r}: expected {names.LOCKSTEP} or {names.REALTIME}")
        self.mode = mode
        self.capacity = capacity
        self.next = 0
        self._on_sample = on_sample
        self._trigger = trigger
        self._inputs: dict[str, _Input] = {}

    def add(self, name: str, *, lag: int = 0, first: Callable[[], Any] | None = None,
            realtime: str | None = None, default: Callable[[], Any] | None = None) -> None:
        """Register input ``name`` (see the class docstring); ``realtime`` defaults to
        ``SAME`` for lag 0 and ``NEWEST`` for lag 1."""
        if lag not in (0, 1):
            raise ValueError(f"input {name}: lag {lag} must be 0 or 1")
        mode = realtime or (SAME if lag == 0 else NEWEST)
        if mode not in (SAME, NEWEST, SAME_OR_NEWEST):
            raise ValueError(f"input {name}: realtime {mode!r} is not one of "
                             f"{SAME}, {NEWEST}, {SAME_OR_NEWEST}")
        self._inputs[name] = _Input(SampleBuffer(self.capacity), lag, first, mode, default)

    def put(self, name: str, k: int, item: Any) -> None:
        """Store input ``name``'s ``item`` of sample ``k`` and hand over what is complete."""
        inp = self._inputs[name]
        if self.mode == names.REALTIME and inp.lag:
            inp.buffer.put(k, item)          # the newest one is used, however late
            return
        if k + inp.lag < self.next:
            return
        inp.buffer.put(k, item)
        self.drain()

    def drain(self) -> None:
        """Hand over every sample that is complete (lockstep) or the newest one (realtime)."""
        if self.mode == names.REALTIME:
            self._drain_realtime()
            return
        while True:
            k = self.next
            items: dict[str, Any] = {}
            for name, inp in self._inputs.items():
                j = k - inp.lag
                item = (inp.first() if inp.first is not None else None) if j < 0 \
                    else inp.buffer.get(j)
                if item is None:
                    return
                items[name] = item
            for inp in self._inputs.values():
                if k - inp.lag >= 0:
                    inp.buffer.pop(k - inp.lag)   # older ones: never stored (put drops them)
            if not self._on_sample(k, items):     # not handled: wait for new items
                return
            self.next = k + 1

    def _drain_realtime(self) -> None:
        latest = self._inputs[self._trigger].buffer.latest()
        if latest is None or latest[0] < self.next:
            return
        k = latest[0]
        items: dict[str, Any] = {}
        for name, inp in self._inputs.items():
            item = inp.buffer.get(k) if inp.realtime != NEWEST else None
            if item is None and inp.realtime == SAME:
                return
            if item is None:
                newest = inp.buffer.latest()
                item = newest[1] if newest is not None else (
                    inp.default() if inp.default is not None else None)
            items[name] = item
        if self._on_sample(k, items):
            self.next = k + 1
        for inp in self._inputs.values():
            inp.buffer.discard_below(k + 1 - inp.lag)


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
