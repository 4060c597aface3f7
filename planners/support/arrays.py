"""Compiled array helpers the searches share: a buffer that grows, a path read back from parent pointers."""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

__all__ = ["BORROWS", "grow", "parent_chain"]

BORROWS: dict[str, Any] = {"_nrt": False}
"""``njit`` options of a function that only borrows arrays (allocates none): compiled without
numba's reference counting, whose increments and decrements per array argument and call cost
hot loops. ``_nrt`` is numba's private flag, absent from its type information, hence a dict."""


@njit(cache=True)
def grow(a, need):
    """``a`` itself when it holds ``need`` items, else a copy of it with room for at least twice as many."""
    if a.shape[0] >= need:
        return a
    out = np.empty(max(need, 2 * a.shape[0]), dtype=a.dtype)
    out[: a.shape[0]] = a
    return out


@njit(cache=True)
def parent_chain(parent, node, root):
    """The nodes from ``root`` to ``node`` along the ``parent`` pointers, ``root`` first (int64)."""
    count = 1
    v = node
    while v != root:
        v = parent[v]
        count += 1
    out = np.empty(count, dtype=np.int64)
    v = node
    for i in range(count - 1, -1, -1):
        out[i] = v
        v = parent[v]
    return out
