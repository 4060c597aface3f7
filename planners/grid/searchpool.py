"""Reused node arrays for the grid searches (A*, Theta*): no O(cells) setup per query.

A grid search over ``N`` nodes needs some 42 bytes a node (costs, parents, flags, the
heap's slots). Allocating them fresh for every query was a large share of a query's time
(``docs/algorithms.md``, "Measurements behind the code"): numpy backs large arrays with
transparent huge pages, and the first touch of each 2 MB page, zeroed (and sometimes
compacted) by the kernel, stalls the search. So the arrays are kept: a search takes
a clean set here, records every node it touches, and on release only those entries
are reset (:func:`planners.grid.gridgraph.reset_touched`), O(touched) instead of O(N).

Bounded: at most :data:`MAX_POOLED` sets are kept, across all threads, each at most
:data:`MAX_POOLED_BYTES` (a 1024² map's set is 44 MB; a 4096² one, 700 MB, is
allocated per query as before and freed with it). Thread-safe: a set is owned by one
search between :func:`take` and :func:`give_back`; concurrent searches (threads, or
Theta*'s A* fallback) get separate sets. Not a cache of results: a set holds no
information between searches.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["MAX_POOLED", "MAX_POOLED_BYTES", "NodeArrays", "clear", "give_back", "pooled", "take"]

MAX_POOLED = 2
"""Sets kept between searches (the most recently released first)."""

MAX_POOLED_BYTES = 128 * 2**20
"""Larger sets are not kept (freed after their search)."""


@dataclass
class NodeArrays:
    """Per-node arrays of a search over ``n`` nodes, in their clean state between searches.

    Clean means: ``g`` all inf, ``closed`` and ``checked`` all 0, ``pos`` all -1; ``parent``,
    the heap slots ``hf``/``hh``/``hn`` and ``touched`` hold garbage (never read unset).
    """

    n: int
    g: NDArray[np.float64]
    parent: NDArray[np.int32]
    closed: NDArray[np.uint8]
    checked: NDArray[np.uint8]
    pos: NDArray[np.int32]
    hf: NDArray[np.float64]
    hh: NDArray[np.float64]
    hn: NDArray[np.int32]
    touched: NDArray[np.int32]  # nodes whose entries a search changed, in first-touch order

    @classmethod
    def allocate(cls, n: int) -> NodeArrays:
        return cls(
            n=n,
            g=np.full(n, np.inf),
            parent=np.empty(n, dtype=np.int32),
            closed=np.zeros(n, dtype=np.uint8),
            checked=np.zeros(n, dtype=np.uint8),
            pos=np.full(n, -1, dtype=np.int32),
            hf=np.empty(n),
            hh=np.empty(n),
            hn=np.empty(n, dtype=np.int32),
            touched=np.empty(n, dtype=np.int32),
        )

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.g, self.parent, self.closed, self.checked, self.pos, self.hf, self.hh, self.hn, self.touched))


_LOCK = threading.Lock()
_FREE: list[NodeArrays] = []


def take(n: int) -> NodeArrays:
    """A clean set for ``n`` nodes, owned by the caller until :func:`give_back`."""
    with _LOCK:
        for i in range(len(_FREE) - 1, -1, -1):
            if _FREE[i].n == n:
                return _FREE.pop(i)
    return NodeArrays.allocate(n)


def give_back(arrays: NodeArrays) -> None:
    """Return a set that is clean again (the caller reset what it touched)."""
    if arrays.nbytes > MAX_POOLED_BYTES:
        return
    with _LOCK:
        _FREE.append(arrays)
        del _FREE[:-MAX_POOLED]


def pooled() -> list[int]:
    """Node counts of the sets kept now (for tests and diagnostics)."""
    with _LOCK:
        return [a.n for a in _FREE]


def clear() -> None:
    """Drop every kept set (tests; memory pressure)."""
    with _LOCK:
        _FREE.clear()
