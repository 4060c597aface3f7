"""Theta*: any-angle A* on the grid graph (A. Nash, K. Daniel, S. Koenig, A. Felner 2007).

Theta* searches the same graph as :mod:`planners.grid.astar`, but when it relaxes a
neighbour ``v`` of the expanded node ``u`` it first tries to link ``v`` straight to
``u``'s parent ("path 2"), which succeeds when that segment is feasible; otherwise
``v`` goes through ``u`` ("path 1"). This is the lazy form (Lazy Theta*, A. Nash,
S. Koenig, C. Tovey 2010): path 2 is taken on trust and its line of sight checked once,
when ``v`` is popped, instead of once per neighbour (:func:`theta_kernel`). Line of sight
is the exact feasibility of ../shared/DESIGN.md §1 (pinch points, shared edges, clearance): a
numba cell walk between centres where it is exact, at ``d = 0`` and any integer
clearance (:func:`los_d0`, :func:`walk_grid`), and the shared exact kernel
:func:`planners.geometry.kernels.segment_free` otherwise (:class:`LineOfSight`).

Plain Theta* may return a path longer than the 8-connected optimum, because a node
closed early is never improved. Three choices make this one never longer:

1. the grid candidate (path 1) is kept whenever the parent candidate fails;
2. a node whose cost drops is re-opened, closed or not (the heuristic is the
   Euclidean distance, which never exceeds the grid distance), so the goal is popped
   with a cost no greater than its grid distance;
3. a final greedy line-of-sight shortcut pass, which can only shorten the path.

The MovingAI tests check this on every ``.scen`` line of the small maps. A work budget
(:data:`WORK_BUDGET_PER_CELL`) bounds the search; past it the answer is A*'s path,
shortcut. Either path is then pulled taut around the obstacle corners
(:func:`planners.metaheuristics.smoothing.refine_checked`, shortcuts over at most :data:`TAUT_WINDOW`
vertices), since both bend at cell centres (measured: ``docs/algorithms.md``, "Baselines").
Endpoints that are not cell centres enter the graph as in A* (:mod:`planners.grid.gridgraph`).
The search uses the indexed heap of :mod:`planners.support.heap`,
as A*'s.
"""

from __future__ import annotations

import math
import threading
import weakref
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from ..anyangle.visibility.bound import pull_string
from ..context import SearchContext, SolverOutput
from ..geometry import TOL, Geometry, path_length
from ..geometry.kernels import segment_free
from ..metaheuristics.smoothing import refine_checked
from ..problem import Problem
from ..support.arrays import BORROWS
from ..support.heap import heap_pop, heap_push
from . import astar
from . import gridgraph as gg
from .costpull import cheapest_shortcuts
from .costrelax import clearance_floor, relax
from .gridgraph import COST, DX, DY, EXHAUSTED, FOUND, OVER_BUDGET, RUNNING

__all__ = ["VARIANTS", "LineOfSight", "Params", "los_d0", "los_points", "shortcut_kernel", "solve", "theta_kernel"]

VARIANTS: tuple[None] = (None,)


@dataclass(frozen=True)
class Params:
    """Theta* has no parameters."""


WORK_BUDGET_PER_CELL = 0.04
"""Work units Theta* may spend, per map cell, before it falls back to A*'s path, shortcut.

A unit is one pop, or one cell walked by a generic (exact, clearance) line-of-sight
check. The budget costs about one A* query before the fallback, which keeps Theta*
within a small multiple of A* on any map and at any clearance (the measurements:
``docs/algorithms.md``, "Measurements behind the code"). Counted in work, not seconds:
the answer is the same on every machine.
"""

WORK_BUDGET_MIN = 15_000
"""The budget on small maps, where a fraction of the map would stop Theta* almost at once
(``docs/algorithms.md``, "Measurements behind the code")."""

FAST_WALK_SHIFT = 4
"""The integer walk's cells are charged at ``2**-FAST_WALK_SHIFT`` of a unit (a fraction of a generic cell's cost)."""

TAUT_WINDOW = 3
"""The final taut pass's shortcuts jump over at most this many vertices: the path already follows the
right corners, and unbounded jumps cost much more for the same lengths (``docs/algorithms.md``, "Baselines")."""

EPS_IMPROVE = 1e-9
"""Theta* re-opens a node only for a gain above this (float noise must not loop)."""

_INF = np.inf


# ------------------------------------------------------------------ line of sight


@numba.njit(cache=True)
def los_d0(x0: int, y0: int, x1: int, y1: int, blocked: NDArray[np.uint8]) -> bool:
    """Exact line of sight at ``d = 0`` between two free cell centres (integers).

    Walks the cells the segment passes through, ordering the crossings of vertical
    lines ``x = k ± ½`` and horizontal lines by exact integer comparison. Every
    entered cell must be free; where the segment passes exactly through a grid
    corner, the two cells beside it must not both be blocked (a pinch point; one
    blocked cell is only touched at its corner, which ../shared/DESIGN.md §1 allows). With
    integer endpoints the segment never runs along a grid line, and a corner it
    misses is at least ``1/(2L)`` away from it, far beyond ``TOL``, so this agrees
    with :meth:`Geometry.segments_free` (tested on random segments).
    """
    dx = x1 - x0
    dy = y1 - y0
    sx = 1 if dx > 0 else -1
    sy = 1 if dy > 0 else -1
    adx = abs(dx)
    ady = abs(dy)
    x = x0
    y = y0
    i = 0
    j = 0
    # next x crossing at t = a / (2 adx ady), a = (2i + 1) ady; next y crossing b = (2j + 1) adx;
    # kept incrementally, and past the last crossing of an axis at a value above any other
    done = (2 * adx + 1) * (2 * ady + 1) + 1
    a = ady if adx > 0 else done
    b = adx if ady > 0 else done
    while a < done or b < done:
        if a < b:
            x += sx
            i += 1
            a = a + 2 * ady if i < adx else done
        elif b < a:
            y += sy
            j += 1
            b = b + 2 * adx if j < ady else done
        else:
            if blocked[y, x + sx] and blocked[y + sy, x]:
                return False
            x += sx
            y += sy
            i += 1
            j += 1
            a = a + 2 * ady if i < adx else done
            b = b + 2 * adx if j < ady else done
        if blocked[y, x]:
            return False
    return True


def walk_grid(geo: Geometry) -> NDArray[np.uint8] | None:
    """Blocked cells for :func:`los_d0` when it is exact for ``geo``, else None.

    At an integer clearance ``d`` every line of the geometry is a cell edge (``i ± ½ ± d``
    are half-integers), so the elementary rectangles are the unit cells inside the shrunk
    bounds and :func:`los_d0`'s argument holds as at ``d = 0``: a cell is blocked when its
    rectangle is covered or it lies outside the bounds (within ``d`` of the map edge).
    Checked on the geometry's own lines, not assumed from ``d``; tested against
    :meth:`Geometry.segments_free` on random segments. The walk is far cheaper than the
    generic test, which decides Theta*'s cost with a clearance.
    """
    h, w = geo.grid.shape
    d = geo.clearance
    if d != math.floor(d):
        return None
    k = int(d)
    if not (
        np.array_equal(geo.xs, np.arange(k, w - k + 1) - 0.5)
        and np.array_equal(geo.ys, np.arange(k, h - k + 1) - 0.5)
        and geo.covered.shape == (h - 2 * k + 2, w - 2 * k + 2)
    ):
        return None
    blocked = np.ones((h, w), dtype=np.uint8)
    blocked[k : h - k, k : w - k] = geo.covered[1:-1, 1:-1]
    return blocked


@dataclass(frozen=True)
class LineOfSight:
    """The arrays the line-of-sight kernels need for one problem."""

    fast: bool  # cell-centre pairs use :func:`los_d0` on ``blocked`` (see :func:`walk_grid`)
    blocked: NDArray[np.uint8]
    xs: NDArray[np.float64]
    ys: NDArray[np.float64]
    covered: NDArray[np.bool_]
    bx: NDArray[np.float64]
    by: NDArray[np.float64]

    @classmethod
    def of(cls, geo: Geometry) -> LineOfSight:
        """The arrays of ``geo``, built once per geometry (a cell a byte, freed with it).

        Building them (the walk grid) is an O(cells) pass a short query would pay every time."""
        with _LOS_LOCK:
            hit = _LOS.get(geo)
        if hit is None:
            hit = cls._build(geo)
            with _LOS_LOCK:
                _LOS[geo] = hit
        return hit

    @classmethod
    def _build(cls, geo: Geometry) -> LineOfSight:
        bx, by = geo.bands
        blocked = walk_grid(geo)
        fast = blocked is not None
        if blocked is None:
            blocked = np.ones((1, 1), dtype=np.uint8)  # never read
        return cls(fast, blocked, geo.xs, geo.ys, geo.covered, bx, by)

    def segment(self, p: tuple[float, float], q: tuple[float, float]) -> bool:
        """Line of sight between two points (numba; for tests and small jobs)."""
        return bool(
            los_points(p[0], p[1], q[0], q[1], self.fast, self.blocked, self.xs, self.ys, self.covered, self.bx, self.by, TOL)
        )


_LOS: weakref.WeakKeyDictionary[Geometry, LineOfSight] = weakref.WeakKeyDictionary()
_LOS_LOCK = threading.Lock()


@numba.njit(cache=True)
def los_points(px, py, qx, qy, fast, blocked, xs, ys, cov, bx, by, tol):
    """Line of sight between two points: the integer walk where it is exact, else :func:`segment_free`."""
    if fast and px == np.floor(px) and py == np.floor(py) and qx == np.floor(qx) and qy == np.floor(qy):
        h, w = blocked.shape
        if 0 <= px < w and 0 <= py < h and 0 <= qx < w and 0 <= qy < h:
            if blocked[int(py), int(px)] or blocked[int(qy), int(qx)]:
                return False
            return los_d0(int(px), int(py), int(qx), int(qy), blocked)
    return segment_free(px, py, qx, qy, xs, ys, bx, by, cov, tol)


# ------------------------------------------------------------------------ search


@numba.njit(cache=True, inline="always")
def _node_xy(v: int, w: int, n: int, sx: float, sy: float, gx: float, gy: float) -> tuple[float, float]:
    if v < n:
        return float(v % w), float(v // w)
    if v == n:
        return sx, sy
    return gx, gy


# Theta*'s hot loop calls no function with many array arguments: numba pays an NRT
# incref/decref pair (two atomic instructions) per array argument and call, inlined or
# not, when its refcount pruning gives up on a branchy callee; with the relaxation a
# function of 16 arrays, called for every neighbour, most of Theta*'s time went there
# (docs/algorithms.md, "Baselines"). The callees it keeps (line of sight, repair) allocate nothing
# and are compiled without reference counting (``_nrt=False``): they only borrow arrays.
@numba.njit(cache=True, **BORROWS)
def _sees(a, b, ax, ay, bx_, by_, n, fast, blocked, xs, ys, cov, bx, by, tol, counters):
    """Line of sight between nodes ``a`` and ``b``, charged to the work budget (``counters[3]``)."""
    counters[2] += 1
    length = math.sqrt((bx_ - ax) * (bx_ - ax) + (by_ - ay) * (by_ - ay))
    if fast and a < n and b < n:
        counters[3] += (1 + int(length)) >> FAST_WALK_SHIFT
        return los_d0(int(ax), int(ay), int(bx_), int(by_), blocked)
    counters[3] += 1 + int(length)
    return segment_free(ax, ay, bx_, by_, xs, ys, bx, by, cov, tol)


@numba.njit(cache=True, **BORROWS)
def _grid_parent(v, mask, w, n, start, s_nodes, s_costs, g_nodes, goal_extra, g, closed):
    """The best grid link of ``v`` from an expanded node: ``(cost, parent)`` (``inf, -1``: none)."""
    best = _INF
    bp = -1
    if v < n:
        m = mask[v]
        for k in range(8):
            if (m >> k) & 1:
                u = v + DX[k] + DY[k] * w  # the graph is symmetric: u -> v is a move too
                if closed[u] and g[u] + COST[k] < best:
                    best = g[u] + COST[k]
                    bp = u
        if start == n and closed[n]:
            for k in range(s_nodes.shape[0]):
                if s_nodes[k] == v and g[n] + s_costs[k] < best:
                    best = g[n] + s_costs[k]
                    bp = n
    elif v == n + 1:
        for k in range(g_nodes.shape[0]):
            u = g_nodes[k]
            if closed[u] and g[u] + goal_extra[u] < best:
                best = g[u] + goal_extra[u]
                bp = u
    return best, bp


@numba.njit(cache=True, **BORROWS)
def _repair(
    v, vx, vy, mask, w, n, start, s_nodes, s_costs, g_nodes, goal_extra, sx, sy, gx, gy,
    fast, blocked, xs, ys, cov, bx, by, tol, g, parent, closed, counters,
):
    """The link a popped node gets when its trusted one is blocked: ``(cost, parent)``.

    Eager Theta* would have tried every expanded neighbour's parent, not only the one
    taken on trust: so the cheapest of those candidates that is in sight wins if it
    beats the best grid link (:func:`_grid_parent`), which is the answer otherwise.
    Neighbours' parents are tried cheapest first, and only while cheaper than the best.
    """
    best, bp = _grid_parent(v, mask, w, n, start, s_nodes, s_costs, g_nodes, goal_extra, g, closed)
    tried = parent[v]  # the trusted link just failed
    if v < n:
        m = mask[v]
        done = 0
        while True:
            cand = best - EPS_IMPROVE
            pick = -1
            for k in range(8):
                if (m >> k) & 1 and not (done >> k) & 1:
                    u = v + DX[k] + DY[k] * w
                    if closed[u]:
                        pu = parent[u]
                        if pu != u and pu != tried:
                            px, py = _node_xy(pu, w, n, sx, sy, gx, gy)
                            c = g[pu] + math.sqrt((vx - px) * (vx - px) + (vy - py) * (vy - py))
                            if c < cand:
                                cand = c
                                pick = k
            if pick < 0:
                return best, bp
            done |= 1 << pick
            pu = parent[v + DX[pick] + DY[pick] * w]
            px, py = _node_xy(pu, w, n, sx, sy, gx, gy)
            if _sees(pu, v, px, py, vx, vy, n, fast, blocked, xs, ys, cov, bx, by, tol, counters):
                return cand, pu
    for k in range(g_nodes.shape[0]):  # the virtual goal: its links' parents
        u = g_nodes[k]
        if closed[u]:
            pu = parent[u]
            if pu != u and pu != tried:
                px, py = _node_xy(pu, w, n, sx, sy, gx, gy)
                c = g[pu] + math.sqrt((vx - px) * (vx - px) + (vy - py) * (vy - py))
                if c < best - EPS_IMPROVE and _sees(pu, v, px, py, vx, vy, n, fast, blocked, xs, ys, cov, bx, by, tol, counters):
                    best = c
                    bp = pu
    return best, bp


@numba.njit(cache=True)
def theta_kernel(
    mask, w, start, goal, sx, sy, gx, gy, goal_extra, s_nodes, s_costs, g_nodes,
    fast, blocked, xs, ys, cov, bx, by, tol,
    g, parent, closed, checked, pos, hf, hh, hn, touched, counters, budget, work_budget,
):
    """Run Lazy Theta* with re-opening for at most ``budget`` pops.

    Returns OVER_BUDGET once the pops and the cells walked by line-of-sight checks
    (``counters[3]``, see :data:`WORK_BUDGET_PER_CELL`) pass ``work_budget``: the caller
    then falls back to a cheaper answer, so a search cannot run away.

    Lazy Theta* (A. Nash, S. Koenig, C. Tovey 2010): a node's link to its parent's
    parent is taken on trust when generated (``checked[v] = 0``) and checked once, when
    the node is popped; a failed check gives it the best checked link from an expanded
    neighbour or that neighbour's parent (:func:`_repair`), and if that costs more it
    goes back into the open list instead of being expanded. So every expanded node's link is checked, and links are only ever set to
    expanded nodes: every parent chain from an expanded node (or the goal, checked when
    popped) is feasible.

    Never longer than the grid distance ``D``: any node whose ``g`` drops is pushed
    again, closed or not, and its key stays at most its grid candidate from an
    expanded neighbour. Take an optimal grid path and its first node ``v`` not expanded
    at ``g <= D(v)``: its predecessor was, so ``v`` is open with ``g[v] <= D(v)`` and, the
    Euclidean heuristic never exceeding the grid distance, ``f <= D(goal)``; the goal,
    accepted only with a checked link, is then popped with ``g <= D(goal)``. Expanded
    nodes' ``g`` never grows, so the extracted path is no longer than ``g[goal]``.

    A neighbour not reached before (``g`` inf) goes into ``touched`` before its
    relaxation, which always sets it (:class:`~planners.grid.gridgraph.SearchState`).
    """
    n = mask.shape[0]
    size = counters[0]
    done = 0
    virtual_goal = goal_extra.shape[0] > 0
    status = EXHAUSTED
    nb_v = np.empty(max(9, s_nodes.shape[0]), dtype=np.int64)
    nb_c = np.empty(max(9, s_nodes.shape[0]))
    nb_x = np.empty(max(9, s_nodes.shape[0]))  # their coordinates (no division per neighbour)
    nb_y = np.empty(max(9, s_nodes.shape[0]))
    while size > 0:
        if done >= budget:
            status = RUNNING
            break
        if counters[3] > work_budget:
            status = OVER_BUDGET
            break
        u, size = heap_pop(hf, hh, hn, pos, size)
        done += 1
        counters[3] += 1
        pu = parent[u]
        pux, puy = _node_xy(pu, w, n, sx, sy, gx, gy)
        if checked[u] == 0:
            ux, uy = _node_xy(u, w, n, sx, sy, gx, gy)
            if fast and pu < n and u < n:  # _sees' integer walk, written out (see the note above it)
                counters[2] += 1
                counters[3] += (1 + int(math.sqrt((ux - pux) * (ux - pux) + (uy - puy) * (uy - puy)))) >> FAST_WALK_SHIFT
                seen = los_d0(int(pux), int(puy), int(ux), int(uy), blocked)
            else:
                seen = _sees(pu, u, pux, puy, ux, uy, n, fast, blocked, xs, ys, cov, bx, by, tol, counters)
            if seen:
                checked[u] = 1
            else:
                cost, pu = _repair(
                    u, ux, uy, mask, w, n, start, s_nodes, s_costs, g_nodes, goal_extra, sx, sy, gx, gy,
                    fast, blocked, xs, ys, cov, bx, by, tol, g, parent, closed, counters,
                )
                if pu < 0:  # cannot happen: the node that generated u is expanded
                    continue
                pux, puy = _node_xy(pu, w, n, sx, sy, gx, gy)
                parent[u] = pu
                checked[u] = 1
                if cost > g[u]:
                    g[u] = cost
                    h = math.sqrt((ux - gx) * (ux - gx) + (uy - gy) * (uy - gy))
                    size = heap_push(hf, hh, hn, pos, size, u, cost + h, h)
                    continue
                g[u] = cost
        if u == goal:
            status = FOUND
            break
        closed[u] = 1
        # u's neighbours and their grid costs: the start's links, else the moves and the goal link
        cnt = 0
        if u == n:
            for k in range(s_nodes.shape[0]):
                nb_v[cnt] = s_nodes[k]
                nb_c[cnt] = s_costs[k]
                nb_x[cnt] = float(s_nodes[k] % w)
                nb_y[cnt] = float(s_nodes[k] // w)
                cnt += 1
        else:
            m = mask[u]
            cx = u % w
            cy = u // w
            for k in range(8):
                if (m >> k) & 1:
                    nb_v[cnt] = u + DX[k] + DY[k] * w
                    nb_c[cnt] = COST[k]
                    nb_x[cnt] = float(cx + DX[k])
                    nb_y[cnt] = float(cy + DY[k])
                    cnt += 1
            if virtual_goal and goal_extra[u] < _INF:
                nb_v[cnt] = n + 1
                nb_c[cnt] = goal_extra[u]
                nb_x[cnt] = gx
                nb_y[cnt] = gy
                cnt += 1
        # Theta*'s two candidates for each neighbour v: from u's parent, else via u. The
        # parent candidate is no longer than the grid one (triangle inequality), so when it
        # cannot improve g[v] neither can the grid one. For a node never expanded it is
        # taken on trust (Lazy Theta*) and checked when the node is popped; a node already
        # expanded may be some path's parent, so its links are checked at once (Theta*).
        # Written out here, not called: see the note above _sees.
        for k in range(cnt):
            v = nb_v[k]
            gv = g[v]
            if gv == _INF:  # first reached: recorded for the reset; the relaxation below sets it
                touched[counters[4]] = v
                counters[4] += 1
            vx = nb_x[k]
            vy = nb_y[k]
            if pu != u:
                cand = g[pu] + math.sqrt((vx - pux) * (vx - pux) + (vy - puy) * (vy - puy))
                if not cand < gv - EPS_IMPROVE:
                    continue
                trust = closed[v] == 0
                if trust or _sees(pu, v, pux, puy, vx, vy, n, fast, blocked, xs, ys, cov, bx, by, tol, counters):
                    g[v] = cand
                    parent[v] = pu
                    checked[v] = 0 if trust else 1
                    h = math.sqrt((vx - gx) * (vx - gx) + (vy - gy) * (vy - gy))
                    size = heap_push(hf, hh, hn, pos, size, v, cand + h, h)
                    continue
            cand = g[u] + nb_c[k]
            if cand < gv - EPS_IMPROVE:
                g[v] = cand
                parent[v] = u
                checked[v] = 1
                h = math.sqrt((vx - gx) * (vx - gx) + (vy - gy) * (vy - gy))
                size = heap_push(hf, hh, hn, pos, size, v, cand + h, h)
    counters[0] = size
    counters[1] += done
    return status


@numba.njit(cache=True)
def shortcut_kernel(pts, fast, blocked, xs, ys, cov, bx, by, tol):
    """Greedy line-of-sight shortcut: from each kept vertex jump to the farthest visible one.

    Consecutive vertices already see each other, so the walk always advances; each
    jump replaces a sub-polyline by its chord, so the length never grows.
    """
    n = pts.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    i = 0
    while i < n - 1:
        j = n - 1
        while j > i + 1 and not los_points(pts[i, 0], pts[i, 1], pts[j, 0], pts[j, 1], fast, blocked, xs, ys, cov, bx, by, tol):
            j -= 1
        keep[j] = True
        i = j
    return keep


# ------------------------------------------------------------------------ solver


def _grid_path_pulled(problem: Problem, ctx: SearchContext, los: LineOfSight, graph: gg.GridGraph, ends: gg.Endpoints) -> SolverOutput:
    """The fallback: A*'s path, then the greedy line-of-sight shortcuts (never longer than A*)."""
    sub = SearchContext(seed=ctx.rng, variant=None, termination=ctx.termination, started=ctx.started)
    out = astar.search(problem, sub, graph, ends)
    ctx.count(sub.evaluations)
    if out.path is None:
        return out
    # the forward pass (one check per vertex) first: A*'s path has many vertices and long
    # checks are what the budget is for; then the farthest-first search on the few left
    path = pull_string(np.ascontiguousarray(out.path, dtype=float), los.xs, los.ys, los.bx, los.by, los.covered, TOL)
    path = path[shortcut_kernel(path, los.fast, los.blocked, los.xs, los.ys, los.covered, los.bx, los.by, TOL)]
    path = _pull_taut(problem, ctx, path)
    return SolverOutput(path, message="Theta*'s work budget ran out; A*'s path, shortcut and pulled taut")


RELAXED_WINDOW = 48
"""The second shortcut pass, over the relaxed path, reaches this many cells back: the long
shortcuts were taken by the first, and each one tested against the clearance floor costs
its window's cells."""


def _cheapest(problem: Problem, ctx: SearchContext, graph: gg.GridGraph, ends: gg.Endpoints) -> SolverOutput:
    """Under a cost layer: A*'s cost-optimal path with only the shortcuts that lower its
    cost (:mod:`planners.grid.costpull`); length-only shortcuts could raise it."""
    out = astar.search(problem, ctx, graph, ends)
    if out.path is None:
        return out
    assert ctx.factors is not None
    geo = problem.geometry
    path = cheapest_shortcuts(geo, np.asarray(out.path, dtype=float), ctx.factors)
    # then off the cell centres (planners.grid.costrelax): relax, shortcut again, relax again,
    # no nearer a wall than the first shortcut pass's path (the cost is flat within a cell)
    floor = clearance_floor(geo, path)
    path, left = relax(geo, path, ctx.factors, floor=floor)
    if left > 0:
        path = cheapest_shortcuts(geo, path, ctx.factors, window=RELAXED_WINDOW, floor=floor)
        path, _ = relax(geo, path, ctx.factors, left, floor)
    return SolverOutput(path, message="A*'s cost-optimal path with the shortcuts that lower its cost, its vertices relaxed")


def _pull_taut(problem: Problem, ctx: SearchContext, path: NDArray[np.float64]) -> NDArray[np.float64]:
    """The search's path (its one iteration) pulled taut around obstacle corners: never longer, and checked.

    A shorter result is the history's last step (:mod:`planners.api` closes it at the reported length).
    """
    ctx.end_iteration(path_length(path), None)
    return refine_checked(problem.geometry, path, taut_first=True, window=TAUT_WINDOW)


def solve(problem: Problem, params: Params, ctx: SearchContext) -> SolverOutput:
    """Any-angle path from ``problem.start`` to ``problem.goal``, never longer than A*'s.

    Returns the polyline of the search's parent chain after the shortcut pass,
    ``SolverOutput(None)`` when the graph holds no path, or the stop reason.
    """
    stop = ctx.stop_reason()
    if stop is not None:
        return SolverOutput(None, stopped=stop)
    graph = gg.build_graph(problem)
    ends = gg.endpoints(graph, problem)
    n, w = graph.n, graph.width
    missing = ends.unlinked(n)
    if missing is not None:
        return gg.unlinked_output(problem, missing)
    if ctx.factors is not None:
        return _cheapest(problem, ctx, graph, ends)
    los = LineOfSight.of(problem.geometry)
    sx, sy = ends.start
    gx, gy = ends.goal
    extra = ends.goal_extra(n)
    s_nodes, s_costs = ends.start_links
    g_nodes = ends.goal_links[0]
    work_budget = max(WORK_BUDGET_MIN, int(WORK_BUDGET_PER_CELL * problem.width * problem.height))
    with gg.SearchState.start(n + 2, ends.start_node, math.hypot(sx - gx, sy - gy)) as st:

        def step(budget: int) -> int:
            return int(
                theta_kernel(
                    graph.mask, w, ends.start_node, ends.goal_node, float(sx), float(sy), float(gx), float(gy),
                    extra, s_nodes, s_costs, g_nodes, los.fast, los.blocked, los.xs, los.ys, los.covered, los.bx, los.by, TOL,
                    st.g, st.parent, st.closed, st.checked, st.pos, st.hf, st.hh, st.hn, st.touched, st.counters,
                    budget, work_budget,
                )
            )

        # line-of-sight checks make an expansion dearer than A*'s, the generic port more so
        status = gg.drive(step, ctx, budget=gg.SLICE >> 3 if los.fast else gg.SLICE >> 6)
        ctx.count(int(st.counters[1] + st.counters[2]))
        nodes = st.path_nodes(ends.goal_node) if status == gg.FOUND else None
    if isinstance(status, str):
        return SolverOutput(None, stopped=status)
    if status == gg.OVER_BUDGET:  # after the release above: A* may take the same arrays
        return _grid_path_pulled(problem, ctx, los, graph, ends)
    if nodes is None:
        return SolverOutput(None, message="the goal is not reachable on the 8-connected grid graph")
    path = ends.coords(nodes, w, n)
    if len(path) == 1:  # start and goal are one node
        return SolverOutput(np.vstack([path, path]))
    keep = shortcut_kernel(path, los.fast, los.blocked, los.xs, los.ys, los.covered, los.bx, los.by, TOL)
    return SolverOutput(_pull_taut(problem, ctx, path[keep]))
