"""A sparse visibility graph over the convex corners, built once per map and clearance.

Why. A fleet plans thousands of times on one map; the lazy search of
:mod:`planners.anyangle.exact` sweeps the visible area of every corner it expands, on every
query. This module does those sweeps once and keeps only the edges a shortest path can
use, so a query is an A* over a small graph plus the start's and the goal's edges.

Which edges. A shortest path bends only at convex corners, and at a bend the path is
tangent to the obstacle: the neighbour on either side lies in one of the two quadrants
next to the corner's covered quadrant (:func:`planners.anyangle.visibility.angles.corner_tangent`).
So an edge between corners u and v can lie on a shortest path only if it is tangent
at *both* ends: the sparse (tangent) visibility graph of Oh and Leong (ENLSVG, AAAI
2017, before its layering). It is built with the exact planner's ring sweep
(:func:`planners.anyangle.visibility.sweep.sweep`) over the two tangent quadrants of each corner, and
every candidate is confirmed by the exact segment test, so the graph holds exactly the
tangent visible pairs (up to ``ANG_EPS`` slack, which only keeps more).

A query links start and goal to the corners they see (tangent at the corner), then
runs A* with the Euclidean heuristic, expanding a corner only in the directions where
the bend is taut (:func:`planners.anyangle.visibility.angles.corner_allowed_arc`; why that stays exact
is in :mod:`planners.anyangle.exact`). Start and goal are not corners, so for them the sweep
runs on a copy of the arrays with one vertical and one horizontal line added through
the point (splitting rectangles does not change any classification); on large maps
that is cheaper than testing every corner.

The graph is adjacency in CSR form (``int32`` neighbours, ``int64`` offsets); lengths
are recomputed from coordinates. :func:`prepared` keeps built graphs per process in an
LRU bounded in megabytes (:func:`set_cache_limit_mb`).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ..geometry import Geometry
from ..support.arrays import grow
from ..support.heap import heap_pop, heap_push
from ..support.lru import LRU, info_mb
from .visibility import (
    ANG_EPS,
    FULL,
    CornerSearch,
    GridArrays,
    corner_allowed_arc,
    corner_tangent,
    pseudo_angle,
    segment_free,
    sweep,
    wrap_arc,
)

__all__ = [
    "BUILD_CHUNK",
    "BuildStopped",
    "TooLarge",
    "VisGraph",
    "build",
    "cache_info",
    "clear_cache",
    "prepared",
    "set_cache_limit_mb",
]

_Buffers = dict[tuple[bool, bool], tuple[NDArray[np.bool_], NDArray[np.int32]]]
"""The endpoint sweep's scratch arrays (cov, cid) by which lines it adds (x, y)."""

BUILD_CHUNK = 512
"""Corners swept per compiled call while building (between two looks at the deadline)."""

BRUTE_MAX_CORNERS = 1024
"""Up to this many corners, an endpoint's edges are found by testing every corner."""

DEFAULT_CACHE_MB = 1024.0
"""Default bound of the per-process cache of prepared graphs."""


# ------------------------------------------------------------------------ building

@njit(cache=True, nogil=True)
def tangent_edges(c0, c1, cx, cy, q0, ci, cj, xs, ys, bx, by, cov, cid, tol, stamp, max_edges):
    """Edges (u, v), c0 <= u < c1, u < v, visible and tangent at both ends.

    Returns (eu, ev, count, stats); count is -1 once more than ``max_edges`` were found
    (the caller gives up: the graph would be too large to keep).
    """
    m = cx.shape[0]
    cand = np.empty(m + 2, dtype=np.int64)
    stats = np.zeros(3, dtype=np.int64)
    fwork = np.empty((6, 256))
    iwork = np.empty((4, 256), dtype=np.int64)
    eu = np.empty(1024, dtype=np.int32)
    ev = np.empty(1024, dtype=np.int32)
    ne = 0
    for u in range(c0, c1):
        ux = cx[u]
        uy = cy[u]
        for half in range(2):
            # The two quadrants beside the covered one: [q0+1, q0+2] and [q0+3, q0+4].
            lo = q0[u] + 1.0 + 2.0 * half - ANG_EPS
            lo, hi = wrap_arc(lo, lo + 1.0 + 2.0 * ANG_EPS)
            sv = 2 * u + half + 1
            nc = sweep(u, ci[u], cj[u], ux, uy, lo, hi, math.inf, xs, ys, cov, cid, tol, stamp, sv, cand, stats, fwork, iwork)
            for c in range(nc):
                v = cand[c]
                if v <= u:
                    continue
                if not corner_tangent(cx[v], cy[v], q0[v], ux, uy):
                    continue
                if not segment_free(ux, uy, cx[v], cy[v], xs, ys, bx, by, cov, tol):
                    continue
                eu = grow(eu, ne + 1)
                ev = grow(ev, ne + 1)
                eu[ne] = u
                ev[ne] = v
                ne += 1
                if ne > max_edges:
                    return eu[:0], ev[:0], -1, stats
    return eu[:ne], ev[:ne], ne, stats


@njit(cache=True)
def _filter_tangent(cand, nc, px, py, cx, cy, q0, xs, ys, bx, by, cov, tol):
    out = np.empty(nc, dtype=np.int64)
    k = 0
    for c in range(nc):
        v = cand[c]
        if abs(cx[v] - px) <= 1e-12 and abs(cy[v] - py) <= 1e-12:
            continue  # p is this corner: no edge needed (and no direction to test)
        if not corner_tangent(cx[v], cy[v], q0[v], px, py):
            continue
        if not segment_free(px, py, cx[v], cy[v], xs, ys, bx, by, cov, tol):
            continue
        out[k] = v
        k += 1
    return out[:k]


@njit(cache=True)
def _sweep_point(px, py, ip, jp, xs, ys, cov, cid, tol, n):
    """Candidate corners around a free line crossing (ip, jp) at p (full circle)."""
    cand = np.empty(n + 2, dtype=np.int64)
    stamp = np.zeros(n + 2, dtype=np.int64)
    stats = np.zeros(3, dtype=np.int64)
    fwork = np.empty((6, 256))
    iwork = np.empty((4, 256), dtype=np.int64)
    u = cid[jp, ip]  # a corner at p itself is left out of the candidates
    if u < 0:
        u = n
    nc = sweep(u, ip, jp, px, py, 0.0, FULL, math.inf, xs, ys, cov, cid, tol, stamp, 1, cand, stats, fwork, iwork)
    return cand, nc


@njit(cache=True)
def _brute_point(px, py, cx, cy, q0, xs, ys, bx, by, cov, tol):
    """Every corner visible from p and tangent there (small maps: no copies needed)."""
    n = cx.shape[0]
    cand = np.empty(n, dtype=np.int64)
    for v in range(n):
        cand[v] = v
    return _filter_tangent(cand, n, px, py, cx, cy, q0, xs, ys, bx, by, cov, tol)


# -------------------------------------------------------------------------- search

@njit(cache=True)
def graph_search(off, nbr, vx, vy, q0, s_adj, t_adj, g, parent, closed, hf, hh, hn, hpos, state):
    """A* from s = n to t = n + 1 over the corners; True when t was reached.

    ``s_adj`` / ``t_adj``: corners linked to the start / the goal. A corner reached
    from p is expanded only in the taut arc at it (:func:`corner_allowed_arc`). The open
    list is :mod:`planners.support.heap` with keys ``(f, -g)`` (ties to the deeper node), as in
    the lazy search; ``state`` = [heap size, expansions].
    """
    n = vx.shape[0] - 2
    s = n
    t = n + 1
    tmark = np.zeros(n, dtype=np.uint8)
    for k in range(t_adj.shape[0]):
        tmark[t_adj[k]] = 1
    gx = vx[t]
    gy = vy[t]
    g[s] = 0.0
    state[0] = heap_push(hf, hh, hn, hpos, state[0], s, math.hypot(gx - vx[s], gy - vy[s]), -g[s])
    while state[0] > 0:
        u, size = heap_pop(hf, hh, hn, hpos, state[0])
        state[0] = size
        if u == t:
            return True
        closed[u] = 1
        state[1] += 1
        ux = vx[u]
        uy = vy[u]
        gu = g[u]
        if u == s:
            lo = 0.0
            hi = FULL
            k0 = 0
            k1 = s_adj.shape[0]
        else:
            p = parent[u]
            ok, lo, hi = corner_allowed_arc(ux, uy, q0[u], vx[p], vy[p])
            if not ok:
                continue
            k0 = off[u]
            k1 = off[u + 1]
            if tmark[u]:
                k0 -= 1  # k0 - 1 stands for the goal
        for k in range(k0, k1):
            if u == s:
                v = s_adj[k]
            elif k < off[u]:
                v = t
            else:
                v = nbr[k]
            if closed[v]:
                continue
            dx = vx[v] - ux
            dy = vy[v] - uy
            if u != s:
                th = pseudo_angle(dx, dy)
                if not ((lo <= th <= hi) or (lo <= th + FULL <= hi)):
                    continue
            gn = gu + math.hypot(dx, dy)
            if gn >= g[v]:
                continue
            g[v] = gn
            parent[v] = u
            state[0] = heap_push(hf, hh, hn, hpos, state[0], v, gn + math.hypot(gx - vx[v], gy - vy[v]), -gn)
    return False


# --------------------------------------------------------------------------- object

@dataclass
class VisGraph:
    """The prepared structure of one geometry: corners, tangent edges, build figures."""

    arrays: GridArrays
    off: NDArray[np.int64]
    nbr: NDArray[np.int32]
    build_s: float = 0.0
    _buffers: _Buffers = field(default_factory=dict, repr=False)
    """Scratch arrays of the endpoint sweep, kept between queries (guarded by ``_lock``)."""
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    @property
    def n(self) -> int:
        return self.arrays.n

    @property
    def edges(self) -> int:
        return int(len(self.nbr) // 2)

    @property
    def nbytes(self) -> int:
        """Memory held by the graph and the arrays it reads (the geometry's own excluded)."""
        a = self.arrays
        own = self.off.nbytes + self.nbr.nbytes
        scratch = a.cov.nbytes + a.cid.nbytes  # the endpoint sweep's buffers (usually one pair)
        return int(own + a.cx.nbytes + a.cy.nbytes + a.ci.nbytes + a.cj.nbytes + a.q0.nbytes + a.cid.nbytes + scratch)

    # -------------------------------------------------------------- endpoints
    def endpoint_corners(self, p: NDArray[np.float64], sweep: bool | None = None) -> NDArray[np.int64]:
        """Corners visible from free point p and tangent there.

        ``sweep``: True sweeps around p, False tests every corner, None picks by size
        (both are exact; the tests compare them).
        """
        a = self.arrays
        px, py = float(p[0]), float(p[1])
        if sweep is None:
            sweep = a.n > BRUTE_MAX_CORNERS
        if not sweep:
            return _brute_point(px, py, a.cx, a.cy, a.q0, a.xs, a.ys, a.bx, a.by, a.cov, a.tol)
        with self._lock:
            xs2, ys2, cov2, cid2, ip, jp = _with_point_lines(a, px, py, self._buffers)
            # The sweep runs around the crossing itself (within TOL of p); the filter uses p.
            cand, nc = _sweep_point(float(xs2[ip]), float(ys2[jp]), ip, jp, xs2, ys2, cov2, cid2, a.tol, a.n)
        return _filter_tangent(cand, nc, px, py, a.cx, a.cy, a.q0, a.xs, a.ys, a.bx, a.by, a.cov, a.tol)

    def shortest(self, start: NDArray[np.float64], goal: NDArray[np.float64], sweep: bool | None = None) -> tuple[NDArray[np.float64] | None, int]:
        """Shortest start-goal path over the graph (None: the goal is unreachable), expansions.

        The caller has checked that start and goal do not see each other.
        """
        a = self.arrays
        n = a.n
        s_adj = self.endpoint_corners(start, sweep)
        t_adj = self.endpoint_corners(goal, sweep)
        vx, vy, q0 = a.vertices(start, goal)
        cs = CornerSearch.of(n + 2)
        state = np.zeros(2, dtype=np.int64)
        found = graph_search(self.off, self.nbr, vx, vy, q0, s_adj, t_adj, cs.g, cs.parent, cs.closed, cs.hf, cs.hh, cs.hn, cs.hpos, state)
        if not found:
            return None, int(state[1])
        return cs.path(vx, vy, start, goal), int(state[1])


@njit(cache=True)
def _augment(cov, cid, ip, jp, addx, addy, cov2, cid2):
    """cov/cid with rectangle column ip and row jp doubled (a line through them), into cov2/cid2."""
    for j2 in range(cov2.shape[0]):
        j = j2 - 1 if (addy and j2 > jp) else j2
        for i2 in range(cov2.shape[1]):
            i = i2 - 1 if (addx and i2 > ip) else i2
            cov2[j2, i2] = cov[j, i]
    for j2 in range(cid2.shape[0]):
        j = j2 - 1 if (addy and j2 > jp) else j2
        new_row = addy and j2 == jp
        for i2 in range(cid2.shape[1]):
            if new_row or (addx and i2 == ip):
                cid2[j2, i2] = -1
            else:
                i = i2 - 1 if (addx and i2 > ip) else i2
                cid2[j2, i2] = cid[j, i]


def _with_point_lines(
    a: GridArrays, px: float, py: float, buffers: _Buffers | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_], NDArray[np.int32], int, int]:
    """Arrays xs, ys, cov, cid with a vertical and a horizontal line through p.

    Returns the arrays and p's line indices. A line that already runs through p (within
    TOL) is not added. A new line splits a column (row) of rectangles into two equal
    ones, and its crossings are never corners (one covered rectangle out of four cannot
    happen), so every classification stays as it was. ``buffers`` holds the two large
    arrays between calls (a query needs two, for start and goal, one after the other).
    """
    xs, ip, addx = _line_through(a.xs, px, a.tol)
    ys, jp, addy = _line_through(a.ys, py, a.tol)
    bufs = buffers if buffers is not None else {}
    if (addx, addy) not in bufs:
        bufs[(addx, addy)] = (
            np.empty((a.cov.shape[0] + addy, a.cov.shape[1] + addx), dtype=a.cov.dtype),
            np.empty((a.cid.shape[0] + addy, a.cid.shape[1] + addx), dtype=a.cid.dtype),
        )
    cov2, cid2 = bufs[(addx, addy)]
    # Column ip of rectangles lies between lines ip - 1 and ip; the new line is line ip.
    _augment(a.cov, a.cid, ip, jp, addx, addy, cov2, cid2)
    return xs, ys, cov2, cid2, ip, jp


def _line_through(lines: NDArray[np.float64], c: float, tol: float) -> tuple[NDArray[np.float64], int, bool]:
    """``lines`` with one at ``c`` (unless one lies within ``tol`` of it), its index, and whether it was added."""
    k = int(np.searchsorted(lines, c))
    if k < len(lines) and abs(lines[k] - c) <= tol:
        return lines, k, False
    if k > 0 and abs(lines[k - 1] - c) <= tol:
        return lines, k - 1, False
    return np.insert(lines, k, c), k, True


class BuildStopped(Exception):
    """The deadline, a cancel or the build budget came while the graph was being built.

    The work done so far is kept (:data:`_pending`): the next call resumes it.
    """


class TooLarge(Exception):
    """The graph would exceed the cache bound (the caller falls back to the lazy search)."""


@dataclass
class _Build:
    """A graph under construction: corners below ``next`` are done."""

    arrays: GridArrays
    stamp: NDArray[np.int64]
    us: list[NDArray[np.int32]]
    vs: list[NDArray[np.int32]]
    next: int = 0
    edges: int = 0
    seconds: float = 0.0


def _start(geo: Geometry) -> _Build:
    a = GridArrays(geo)
    return _Build(a, np.zeros(a.n + 2, dtype=np.int64), [], [])


def _advance(b: _Build, stop: Callable[[], bool] | None, max_edges: int) -> None:
    """Sweep corner chunks until done (raises BuildStopped, TooLarge)."""
    a = b.arrays
    while b.next < a.n:
        if stop is not None and stop():
            raise BuildStopped
        t0 = time.perf_counter()
        c1 = min(a.n, b.next + BUILD_CHUNK)
        eu, ev, ne, _ = tangent_edges(b.next, c1, a.cx, a.cy, a.q0, a.ci, a.cj, a.xs, a.ys, a.bx, a.by, a.cov, a.cid, a.tol, b.stamp, max_edges - b.edges)
        if ne < 0:
            raise TooLarge
        b.us.append(eu.copy())
        b.vs.append(ev.copy())
        b.edges += ne
        b.next = c1
        b.seconds += time.perf_counter() - t0


def _finish(b: _Build) -> VisGraph:
    t0 = time.perf_counter()
    n = b.arrays.n
    eu = np.concatenate(b.us) if b.us else np.empty(0, np.int32)
    ev = np.concatenate(b.vs) if b.vs else np.empty(0, np.int32)
    src = np.concatenate([eu, ev])
    dst = np.concatenate([ev, eu])
    order = np.argsort(src, kind="stable")
    nbr = np.ascontiguousarray(dst[order].astype(np.int32))
    off = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n), out=off[1:])
    return VisGraph(b.arrays, off, nbr, b.seconds + time.perf_counter() - t0)


def _max_edges() -> int:
    # 8 bytes per edge in the graph (two int32 directions), 8 more in the build's lists
    return max(0, int(_limit_bytes() // 16))


def build(geo: Geometry, stop: Callable[[], bool] | None = None) -> VisGraph:
    """Build the tangent visibility graph of ``geo`` now, uncached (raises BuildStopped, TooLarge)."""
    b = _start(geo)
    _advance(b, stop, _max_edges())
    return _finish(b)


# ---------------------------------------------------------------------------- cache

_lock = threading.Lock()
_cache: LRU[tuple[str, float], VisGraph] = LRU(max_bytes=DEFAULT_CACHE_MB * 2**20)
MAX_PENDING = 2
"""Interrupted builds kept for resuming (each holds its arrays and the edges so far)."""
_pending: LRU[tuple[str, float], _Build] = LRU(max_entries=MAX_PENDING)
_too_large: set[tuple[str, float]] = set()


def _limit_bytes() -> float:
    limit = _cache.max_bytes
    assert limit is not None  # the cache is always bounded
    return limit


def set_cache_limit_mb(mb: float) -> None:
    """Bound the per-process cache (megabytes); 0 disables caching (and preparation)."""
    with _lock:
        _cache.set_limits(max_bytes=float(mb) * 2**20)
        _too_large.clear()


def clear_cache() -> None:
    """Forget every prepared graph, interrupted build and too-large mark."""
    with _lock:
        _cache.clear()
        _pending.clear()
        _too_large.clear()


def cache_info() -> dict[str, float]:
    """Entries and megabytes held, and the bound."""
    with _lock:
        return info_mb(_cache)


def prepared(geo: Geometry, stop: Callable[[], bool] | None = None) -> VisGraph:
    """The cached graph of ``geo``'s map and clearance, built on first use.

    Raises BuildStopped when ``stop`` says so during a build (the progress is kept and
    the next call resumes it), TooLarge when the graph would not fit the cache bound
    (remembered, so later calls fail at once).
    """
    key = geo.content_key
    with _lock:
        hit = _cache.get(key)
        if hit is not None:
            return hit
        if key in _too_large:
            raise TooLarge
        pending = _pending.pop(key, None)
    b = pending if pending is not None else _start(geo)
    try:
        _advance(b, stop, _max_edges())
    except BuildStopped:
        with _lock:
            _pending.put(key, b)
        raise
    except TooLarge:
        with _lock:
            _too_large.add(key)
        raise
    graph = _finish(b)
    with _lock:
        if graph.nbytes > _limit_bytes():
            _too_large.add(key)
            raise TooLarge
        _cache.put(key, graph, graph.nbytes)
    return graph
