"""Fixed-width float64 row buffers of the online PINN, and their checkpoint form.

:class:`RowRing` keeps the last ``cap`` rows as one contiguous numpy view; :class:`RowFifo` is a
bounded or unbounded FIFO with the same view. :func:`rows_tensor` / :func:`rows_of` convert
buffered rows to and from one (n, width) tensor (the checkpoint form), :func:`clone_tree` deep
copies nested containers of tensors.
"""
from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
import torch


def rows_tensor(rows: deque[tuple[float, ...]]) -> torch.Tensor:
    """Buffered rows (tuples of floats, oldest first) as one (n, width) float64 tensor."""
    if not rows:
        return torch.zeros((0, 0), dtype=torch.float64)
    return torch.from_numpy(np.array(rows, dtype=np.float64))


def rows_of(rows: Any) -> list[tuple[float, ...]]:
    """Rows from :func:`rows_tensor`'s tensor or from a sequence of rows."""
    if isinstance(rows, torch.Tensor):
        return [tuple(r) for r in rows.tolist()] if rows.numel() else []
    return [tuple(float(v) for v in r) for r in rows]


def clone_tree(obj: Any) -> Any:
    """Deep copy of nested dicts/lists of tensors and plain values (tensors cloned)."""
    if isinstance(obj, torch.Tensor):
        return obj.detach().clone()
    if isinstance(obj, dict):
        return {k: clone_tree(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(clone_tree(v) for v in obj)
    return obj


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
