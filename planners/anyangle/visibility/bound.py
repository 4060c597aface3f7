"""The exact planner's upper bound: a feasible path from A* over free rectangles, string-pulled.

Its length prunes the lazy search (:mod:`planners.anyangle.visibility.search`), and it is the
answer when a deadline stops the search. :func:`pull_string` also shortcuts Theta*'s
fallback path.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ...geometry.kernels import locate, segment_free, segments_free_many
from ...support.arrays import parent_chain
from ...support.heap import heap_pop, heap_push
from .arrays import GridArrays, is_covered

__all__ = ["UB_MAX_RECTS", "pull_string", "rect_path", "upper_bound_path"]


@njit(cache=True)
def _endpoint_rect(px, py, xs, ys, cov, bx, by, tol):
    """A free rectangle touching point p whose centre p sees, as j * (nx + 1) + i, or -1."""
    xl, xh, _ = locate(px, xs, tol)
    yl, yh, _ = locate(py, ys, tol)
    w = cov.shape[1]
    for j in (yl, yh):
        for i in (xl, xh):
            if is_covered(j, i, cov):
                continue
            cx = 0.5 * (xs[i - 1] + xs[i])
            cy = 0.5 * (ys[j - 1] + ys[j])
            if segment_free(px, py, cx, cy, xs, ys, bx, by, cov, tol):
                return j * w + i
    return -1


@njit(cache=True)
def rect_path(start_rect, goal_rect, xs, ys, cov):
    """A* over free elementary rectangles between their centres, 8-connected.

    A diagonal step needs all four rectangles around the shared crossing free, so every
    step's segment lies in free rectangles, away from their outer edges: the polyline of
    centres is feasible by construction. Returns the rectangle ids, start first (empty
    if the goal rectangle is unreachable). The open list is :mod:`planners.support.heap` with
    keys ``(f, -g)`` as in the corner search, int32 slots (the rectangles fit) so the
    memory per rectangle stays that of ``g`` + ``parent`` + two float keys.
    """
    h, w = cov.shape
    m = h * w
    g = np.full(m, np.inf)
    parent = np.full(m, -1, dtype=np.int64)
    closed = np.zeros(m, dtype=np.uint8)
    hf = np.empty(m)
    hh = np.empty(m)
    hn = np.empty(m, dtype=np.int32)
    hpos = np.full(m, -1, dtype=np.int32)
    cxs = np.empty(w)
    cys = np.empty(h)
    for i in range(1, w - 1):
        cxs[i] = 0.5 * (xs[i - 1] + xs[i])
    for j in range(1, h - 1):
        cys[j] = 0.5 * (ys[j - 1] + ys[j])
    tj = goal_rect // w
    ti = goal_rect % w
    g[start_rect] = 0.0
    f0 = math.hypot(cxs[start_rect % w] - cxs[ti], cys[start_rect // w] - cys[tj])
    size = heap_push(hf, hh, hn, hpos, 0, start_rect, f0, -g[start_rect])
    found = False
    while size > 0:
        r, size = heap_pop(hf, hh, hn, hpos, size)
        if r == goal_rect:
            found = True
            break
        closed[r] = 1
        j = r // w
        i = r % w
        for dj in range(-1, 2):
            for di in range(-1, 2):
                if dj == 0 and di == 0:
                    continue
                jj = j + dj
                ii = i + di
                if is_covered(jj, ii, cov):
                    continue
                if dj != 0 and di != 0 and (is_covered(j, ii, cov) or is_covered(jj, i, cov)):
                    continue
                q = jj * w + ii
                if closed[q]:
                    continue
                gn = g[r] + math.hypot(cxs[ii] - cxs[i], cys[jj] - cys[j])
                if gn < g[q]:
                    g[q] = gn
                    parent[q] = r
                    f = gn + math.hypot(cxs[ii] - cxs[ti], cys[jj] - cys[tj])
                    size = heap_push(hf, hh, hn, hpos, size, q, f, -gn)
    if not found:
        return np.empty(0, dtype=np.int64)
    return parent_chain(parent, goal_rect, start_rect)


@njit(cache=True)
def pull_string(pts, xs, ys, bx, by, cov, tol):
    """Greedy shortcut of a feasible polyline: keep a vertex only where sight breaks."""
    n = pts.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    keep[n - 1] = True
    a = 0
    for k in range(2, n):
        if not segment_free(pts[a, 0], pts[a, 1], pts[k, 0], pts[k, 1], xs, ys, bx, by, cov, tol):
            a = k - 1
            keep[a] = True
    return pts[keep]


UB_MAX_RECTS = 4_200_000
"""Above this many elementary rectangles (a 2048 x 2048 grid) the bound is skipped (memory)."""


def upper_bound_path(arrays: GridArrays, start: NDArray[np.float64], goal: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """A feasible start-goal polyline (grid path over free rectangles, string-pulled), or None.

    Its length bounds the optimum from above; it is checked with :func:`segment_free`
    before it is returned, so a None means only "no bound", never a wrong one.
    """
    a = arrays
    if a.cov.size > UB_MAX_RECTS:
        return None
    sr = _endpoint_rect(start[0], start[1], a.xs, a.ys, a.cov, a.bx, a.by, a.tol)
    gr = _endpoint_rect(goal[0], goal[1], a.xs, a.ys, a.cov, a.bx, a.by, a.tol)
    if sr < 0 or gr < 0:
        return None
    rects = rect_path(sr, gr, a.xs, a.ys, a.cov)
    if len(rects) == 0:
        return None
    w = a.cov.shape[1]
    jj, ii = rects // w, rects % w
    centres = np.column_stack([(a.xs[ii - 1] + a.xs[ii]) / 2, (a.ys[jj - 1] + a.ys[jj]) / 2])
    pts = np.vstack([start[None, :], centres, goal[None, :]])
    path = pull_string(np.ascontiguousarray(pts), a.xs, a.ys, a.bx, a.by, a.cov, a.tol)
    ok = segments_free_many(np.ascontiguousarray(path[:-1]), np.ascontiguousarray(path[1:]), a.xs, a.ys, a.bx, a.by, a.cov, a.tol)
    return path if bool(ok.all()) else None
