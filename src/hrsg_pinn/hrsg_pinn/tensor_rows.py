"""Checkpoint form of the PINN's buffered rows: :func:`rows_tensor` / :func:`rows_of` convert
rows to and from one (n, width) float64 tensor, :func:`clone_tree` deep copies nested
containers of tensors.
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
