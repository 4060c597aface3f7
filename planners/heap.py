"""The indexed binary min-heaps of the compiled searches.

Two flavours for now: the slot-keyed heap of the grid searches (A*, Theta*, the
distance field's Dijkstra), whose keys live in the heap's own slot arrays, and the
node-keyed heap of the exact planner (its corner search, the prepared graph's search
and the upper bound's rectangle A*), whose keys are node arrays the caller holds.
"""

from __future__ import annotations

from numba import njit

__all__ = ["heap_pop", "heap_push", "node_heap_pop", "node_heap_push"]


# ------------------------------------------------------------ slot-keyed heap
# An indexed binary min-heap over node ids: keys (f, h, node) compared in that order, so
# ties go to the smaller h (A*: the node nearer the goal), then to the lower id: the pop
# order is fully determined. pos[v] is v's slot or -1; a key decrease sifts up in place,
# so a node is in the heap at most once.


@njit(cache=True, nogil=True)
def _before(f1: float, h1: float, n1: int, f2: float, h2: float, n2: int) -> bool:
    return f1 < f2 or (f1 == f2 and (h1 < h2 or (h1 == h2 and n1 < n2)))


@njit(cache=True, nogil=True)
def _put(hf, hh, hn, pos, i, f, h, node):  # type: ignore[no-untyped-def]
    hf[i] = f
    hh[i] = h
    hn[i] = node
    pos[node] = i


@njit(cache=True, nogil=True)
def _sift_up(hf, hh, hn, pos, i, f, h, node):  # type: ignore[no-untyped-def]
    while i > 0:
        p = (i - 1) >> 1
        if not _before(f, h, node, hf[p], hh[p], hn[p]):
            break
        _put(hf, hh, hn, pos, i, hf[p], hh[p], hn[p])
        i = p
    _put(hf, hh, hn, pos, i, f, h, node)


@njit(cache=True, nogil=True)
def heap_push(hf, hh, hn, pos, size, node, f, h):  # type: ignore[no-untyped-def]
    """Insert ``node`` with key ``(f, h)`` or lower its key; returns the new heap size."""
    i = pos[node]
    if i >= 0:
        _sift_up(hf, hh, hn, pos, i, f, h, node)
        return size
    _sift_up(hf, hh, hn, pos, size, f, h, node)
    return size + 1


@njit(cache=True, nogil=True)
def heap_pop(hf, hh, hn, pos, size):  # type: ignore[no-untyped-def]
    """Remove the minimum; returns ``(node, new size)``."""
    top = hn[0]
    pos[top] = -1
    size -= 1
    if size == 0:
        return top, size
    f, h, node = hf[size], hh[size], hn[size]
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
    return top, size


# ------------------------------------------------------------ node-keyed heap
# Keys are the node arrays fk and g: smaller f first, then larger g, then smaller id.

@njit(cache=True)
def _node_before(a, b, fk, g):
    """Heap order: smaller f first, then larger g (deeper first), then smaller id."""
    if fk[a] != fk[b]:
        return fk[a] < fk[b]
    if g[a] != g[b]:
        return g[a] > g[b]
    return a < b


@njit(cache=True)
def _node_sift_up(heap, hpos, i, fk, g):
    v = heap[i]
    while i > 0:
        p = (i - 1) >> 1
        w = heap[p]
        if not _node_before(v, w, fk, g):
            break
        heap[i] = w
        hpos[w] = i
        i = p
    heap[i] = v
    hpos[v] = i


@njit(cache=True)
def _node_sift_down(heap, hpos, i, size, fk, g):
    v = heap[i]
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and _node_before(heap[c + 1], heap[c], fk, g):
            c += 1
        w = heap[c]
        if not _node_before(w, v, fk, g):
            break
        heap[i] = w
        hpos[w] = i
        i = c
    heap[i] = v
    hpos[v] = i


@njit(cache=True)
def node_heap_push(v, heap, hpos, state, fk, g):
    """Insert v, or restore order after its key decreased."""
    if hpos[v] < 0:
        size = state[0]
        heap[size] = v
        hpos[v] = size
        state[0] = size + 1
        _node_sift_up(heap, hpos, size, fk, g)
    else:
        _node_sift_up(heap, hpos, hpos[v], fk, g)


@njit(cache=True)
def node_heap_pop(heap, hpos, state, fk, g):
    v = heap[0]
    hpos[v] = -1
    size = state[0] - 1
    state[0] = size
    if size > 0:
        w = heap[size]
        heap[0] = w
        hpos[w] = 0
        _node_sift_down(heap, hpos, 0, size, fk, g)
    return v
