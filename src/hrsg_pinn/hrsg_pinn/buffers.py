"""Fixed-width float64 row buffers of the online PINN and its residual peers (numpy only).

:class:`RowRing` keeps the last ``cap`` rows as one contiguous numpy view; :class:`RowFifo` is a
bounded or unbounded FIFO with the same view. Their checkpoint form (torch tensors) is in
:mod:`hrsg_pinn.tensor_rows`.
"""
from __future__ import annotations

import numpy as np


class RowRing:
    """The last ``cap`` rows appended, as a contiguous (n, width) numpy view, oldest first,
    without copying: each row is written twice, at ``i % cap`` and ``i % cap + cap``."""

    def __init__(self, cap: int, width: int) -> None:
        self.cap = cap
        self.buf = np.empty((2 * cap, width))
        self.n = 0

    def clear(self) -> None:
        self.n = 0

    def append(self, row: tuple[float, ...]) -> None:
        p = self.n % self.cap
        self.buf[p] = row
        self.buf[p + self.cap] = row
        self.n += 1

    def view(self) -> np.ndarray:
        """The rows, oldest first (no copy)."""
        if self.n <= self.cap:
            return self.buf[:self.n]
        start = self.n % self.cap
        return self.buf[start:start + self.cap]


class RowFifo:
    """FIFO of fixed-width rows in one numpy array (``view()`` = the rows, oldest first, no
    copy); ``maxlen`` drops the oldest on append like a bounded deque."""

    def __init__(self, width: int, maxlen: int | None = None) -> None:
        self.buf = np.empty((64 if maxlen is None else maxlen + 1, width))
        self.start = self.end = 0
        self.maxlen = maxlen

    def __len__(self) -> int:
        return self.end - self.start

    def clear(self) -> None:
        self.start = self.end = 0

    def popleft(self) -> None:
        if self.end > self.start:
            self.start += 1

    def append(self, row: tuple[float, ...]) -> None:
        if self.maxlen is not None and len(self) >= self.maxlen:
            self.start += 1
        if self.end == len(self.buf):
            n = len(self)
            if n >= len(self.buf) // 2:
                grown = np.empty((2 * len(self.buf), self.buf.shape[1]))
                grown[:n] = self.buf[self.start:self.end]
                self.buf = grown
            else:
                self.buf[:n] = self.buf[self.start:self.end].copy()
            self.start, self.end = 0, n
        self.buf[self.end] = row
        self.end += 1

    def view(self) -> np.ndarray:
        """The rows, oldest first (no copy)."""
        return self.buf[self.start:self.end]
