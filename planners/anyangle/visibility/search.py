"""The exact planner's lazy search: chunks of A* over start, goal and the convex corners.

See :mod:`planners.anyangle.exact` for why it is exact. An expanded corner's successors are the
candidates of :func:`planners.anyangle.visibility.sweep.sweep` in its taut arc
(:func:`planners.anyangle.visibility.angles.corner_allowed_arc`), kept when the bend at them can
be taut, they lie inside the upper bound's ellipse and the exact segment test accepts
the edge. The open list is :mod:`planners.support.heap` with keys ``(f, -g)``: smaller f first,
then larger g (deeper first), then the lower id.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ...geometry.kernels import segment_free
from ...support.heap import heap_pop, heap_push
from .angles import corner_allowed_arc, corner_tangent
from .sweep import sweep

__all__ = ["CONTINUE", "EXHAUSTED", "FOUND", "UB_OPTIMAL", "search"]

CONTINUE, FOUND, EXHAUSTED, UB_OPTIMAL = 0, 1, 2, 3
"""Return codes of :func:`search`."""


@njit(cache=True)
def _relax(u, v, vx, vy, q0, xs, ys, bx, by, cov, tol, g, parent, closed, fk, hf, hh, hn, hpos, state, ubs):
    """Offer corner v as a successor of u (taut test, UB ellipse, then line of sight)."""
    if closed[v]:
        return
    ux = vx[u]
    uy = vy[u]
    d = math.hypot(vx[v] - ux, vy[v] - uy)
    if d <= 1e-12:
        return  # a duplicate of u's position is never a useful bend
    gn = g[u] + d
    if gn >= g[v]:
        return
    t = vx.shape[0] - 1
    f = gn + math.hypot(vx[t] - vx[v], vy[t] - vy[v])
    if f > ubs:
        return
    if not corner_tangent(vx[v], vy[v], q0[v], ux, uy):
        return
    state[2] += 1
    if not segment_free(ux, uy, vx[v], vy[v], xs, ys, bx, by, cov, tol):
        return
    g[v] = gn
    parent[v] = u
    fk[v] = f
    state[0] = heap_push(hf, hh, hn, hpos, state[0], v, f, -gn)


@njit(cache=True)
def search(max_exp, vx, vy, q0, ci, cj, xs, ys, bx, by, cov, cid, tol, g, parent, closed, fk, hf, hh, hn, hpos, stamp, cand, state, stats, ubs):
    """Run up to ``max_exp`` A* expansions; state = [heap size, expansions, LOS tests, stamp].

    ``hf, hh, hn, hpos``: the open list (:func:`planners.support.heap.heap_arrays`), keys ``(fk, -g)``.
    """
    n = vx.shape[0] - 2
    s = n
    t = n + 1
    fwork = np.empty((6, 256))
    iwork = np.empty((4, 256), dtype=np.int64)
    gx = vx[t]
    gy = vy[t]
    for _ in range(max_exp):
        if state[0] == 0:
            return EXHAUSTED
        u, size = heap_pop(hf, hh, hn, hpos, state[0])
        state[0] = size
        if u == t:
            return FOUND
        if fk[u] > ubs:
            return UB_OPTIMAL
        closed[u] = 1
        state[1] += 1
        ux = vx[u]
        uy = vy[u]
        gu = g[u]
        hu = math.hypot(gx - ux, gy - uy)
        if gu + hu < g[t]:
            state[2] += 1
            if segment_free(ux, uy, gx, gy, xs, ys, bx, by, cov, tol):
                g[t] = gu + hu
                parent[t] = u
                fk[t] = g[t]
                state[0] = heap_push(hf, hh, hn, hpos, state[0], t, fk[t], -g[t])
        if u == s:
            for v in range(n):
                _relax(u, v, vx, vy, q0, xs, ys, bx, by, cov, tol, g, parent, closed, fk, hf, hh, hn, hpos, state, ubs)
            continue
        p = parent[u]
        ok, lo, hi = corner_allowed_arc(ux, uy, q0[u], vx[p], vy[p])
        if not ok:
            continue
        rmax = (ubs - gu + hu) / 2.0 if math.isfinite(ubs) else math.inf
        state[3] += 1
        nc = sweep(u, ci[u], cj[u], ux, uy, lo, hi, rmax, xs, ys, cov, cid, tol, stamp, state[3], cand, stats, fwork, iwork)
        for c in range(nc):
            _relax(u, cand[c], vx, vy, q0, xs, ys, bx, by, cov, tol, g, parent, closed, fk, hf, hh, hn, hpos, state, ubs)
    return CONTINUE
