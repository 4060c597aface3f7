"""The one open list of every compiled search: an indexed binary min-heap over node ids.

Keys are ``(f, h, node)``, compared in that order, and live in the heap's own slot
arrays (``hf``, ``hh``, ``hn``; ``pos[v]`` is v's slot or -1), so comparisons read
contiguous memory instead of chasing node arrays. A key decrease sifts up in place, so
a node is in the heap at most once, and the pop order is fully determined. The
secondary key ``h`` is the caller's tie-break at equal f, smaller first:

* A* and Theta* pass the heuristic, so ties go to the node nearer the goal; the
  distance field's Dijkstra passes 0 (ties to the lower id);
* the exact planner (:mod:`planners.anyangle.visibility.search`, :mod:`planners.anyangle.visgraph`, Polyanya, the
  bound's rectangle A*) passes ``-g``, so ties go to the deeper node (larger g), then
  to the lower id: the order its determinism rests on. Negation is exact, so this is
  the order ``g[a] > g[b]`` gives.

:func:`heap_arrays` allocates the four arrays for callers outside numba.

:func:`lazy_push` / :func:`lazy_pop` are the same heap without ``pos``: a node may sit in
it many times and the caller skips stale pops. For searches whose node ids grow during
the search (Polyanya's interval nodes) or that re-push instead of lowering a key (the
guidance Dijkstra of :mod:`planners.metaheuristics.roadmap`). Same key order.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import DTypeLike, NDArray

__all__ = ["heap_arrays", "heap_pop", "heap_push", "lazy_pop", "lazy_push"]


def heap_arrays(
    n: int, index: DTypeLike = np.int64
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.integer], NDArray[np.integer]]:
    """Arrays ``(hf, hh, hn, pos)`` of an empty heap over node ids ``0 .. n - 1`` (``index``: their dtype)."""
    return np.empty(n), np.empty(n), np.empty(n, dtype=index), np.full(n, -1, dtype=index)


@njit(cache=True, nogil=True)
def _before(f1: float, h1: float, n1: int, f2: float, h2: float, n2: int) -> bool:
    return f1 < f2 or (f1 == f2 and (h1 < h2 or (h1 == h2 and n1 < n2)))


@njit(cache=True, nogil=True)
def _put(hf, hh, hn, pos, i, f, h, node):
    """Write an entry into slot ``i``; ``pos`` None is the lazy heap (numba prunes the branch at compile time)."""
    hf[i] = f
    hh[i] = h
    hn[i] = node
    if pos is not None:
        pos[node] = i


@njit(cache=True, nogil=True)
def _sift_up(hf, hh, hn, pos, i, f, h, node):
    while i > 0:
        p = (i - 1) >> 1
        if not _before(f, h, node, hf[p], hh[p], hn[p]):
            break
        _put(hf, hh, hn, pos, i, hf[p], hh[p], hn[p])
        i = p
    _put(hf, hh, hn, pos, i, f, h, node)


@njit(cache=True, nogil=True)
def _sift_down(hf, hh, hn, pos, size, f, h, node):
    """Put ``(f, h, node)`` into the hole at the root of a heap of ``size`` entries."""
    i = 0
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and _before(hf[c + 1], hh[c + 1], hn[c + 1], hf[c], hh[c], hn[c]):
            c += 1
        if not _before(hf[c], hh[c], hn[c], f, h, node):
            break
        _put(hf, hh, hn, pos, i, hf[c], hh[c], hn[c])
        i = c
    _put(hf, hh, hn, pos, i, f, h, node)


@njit(cache=True, nogil=True)
def heap_push(hf, hh, hn, pos, size, node, f, h):
    """Insert ``node`` with key ``(f, h)`` or lower its key; returns the new heap size."""
    i = pos[node]
    if i >= 0:
        _sift_up(hf, hh, hn, pos, i, f, h, node)
        return size
    _sift_up(hf, hh, hn, pos, size, f, h, node)
    return size + 1


@njit(cache=True, nogil=True)
def heap_pop(hf, hh, hn, pos, size):
    """Remove the minimum; returns ``(node, new size)``."""
    top = hn[0]
    pos[top] = -1
    size -= 1
    if size == 0:
        return top, size
    _sift_down(hf, hh, hn, pos, size, hf[size], hh[size], hn[size])
    return top, size


@njit(cache=True, nogil=True)
def lazy_push(hf, hh, hn, size, node, f, h):
    """Add an entry ``(f, h, node)`` (duplicates allowed); returns the new heap size."""
    _sift_up(hf, hh, hn, None, size, f, h, node)
    return size + 1


@njit(cache=True, nogil=True)
def lazy_pop(hf, hh, hn, size):
    """Remove the minimum entry; returns ``(node, its f, new size)``."""
    top, top_f = hn[0], hf[0]
    size -= 1
    if size == 0:
        return top, top_f, size
    _sift_down(hf, hh, hn, None, size, hf[size], hh[size], hn[size])
    return top, top_f, size
