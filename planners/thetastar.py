"""Theta*: any-angle A* on the grid graph (A. Nash, K. Daniel, S. Koenig, A. Felner 2007).

Theta* searches the same graph as :mod:`planners.astar`, but when it relaxes a
neighbour ``v`` of the expanded node ``u`` it first tries to link ``v`` straight to
``u``'s parent ("path 2"), which succeeds when that segment is feasible; otherwise
``v`` goes through ``u`` ("path 1"). Line of sight is the exact feasibility of
DESIGN.md §1 (pinch points, shared edges, clearance): a numba cell walk for ``d = 0``
between centres (:func:`los_d0`), and the shared exact kernel
:func:`planners.kernels.segment_free` otherwise (:class:`LineOfSight`).

Plain Theta* may return a path longer than the 8-connected optimum, because a node
closed early is never improved. Three choices make this one never longer:

1. the grid candidate (path 1) is kept whenever the parent candidate fails;
2. a node whose cost drops is re-opened, closed or not (the heuristic is the
   Euclidean distance, which never exceeds the grid distance), so the goal is popped
   with a cost no greater than its grid distance;
3. a final greedy line-of-sight shortcut pass, which can only shorten the path.

The MovingAI tests check this on every ``.scen`` line of the small maps. Endpoints
that are not cell centres enter the graph as in A* (:mod:`planners.gridgraph`). The
search runs in the numba kernel :func:`theta_kernel` (the indexed heap of
:mod:`planners.heap`, as A*'s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from . import astar
from . import gridgraph as gg
from .context import SearchContext, SolverOutput
from .geometry import TOL, Geometry, path_length
from .gridgraph import COST, DX, DY, EXHAUSTED, FOUND, OVER_BUDGET, RUNNING
from .heap import heap_pop, heap_push
from .kernels import segment_free
from .problem import Problem
from .visibility.bound import pull_string

__all__ = ["VARIANTS", "LineOfSight", "Params", "los_d0", "los_points", "shortcut_kernel", "solve", "theta_kernel"]

VARIANTS: tuple[None] = (None,)


@dataclass(frozen=True)
class Params:
    """Theta* has no parameters."""


WALK_BUDGET_PER_CELL = 0.25
"""Cells the generic line-of-sight checks may walk, per map cell, before the fallback.

With a clearance the checks run the exact segment test, whose cost grows with the
segment's length; on open maps Theta*'s checks from far parents made it 10-100 times
slower than A* (the Nav2 warehouse at 6.7 cells missed 30 s deadlines). Building the
clearance graph costs A* about one map-cell visit per cell, and a generic check costs
some 4 us per cell walked against A*'s 0.7 us per map cell (measured on the warehouse),
so this budget keeps Theta* and its fallback within a small multiple of A*. Counted in cells, not seconds: the answer is the same on
every machine.
"""


WALK_BUDGET_MIN = 50_000
"""The budget on small maps, where a fraction of the map would stop Theta* almost at once
(at most some 0.2 s of generic checks)."""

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
    blocked cell is only touched at its corner, which DESIGN.md §1 allows). With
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
    while i < adx or j < ady:
        if i < adx and j < ady:
            a = (2 * i + 1) * ady  # next x crossing at t = a / (2 adx ady)
            b = (2 * j + 1) * adx  # next y crossing
        elif i < adx:
            a, b = 0, 1
        else:
            a, b = 1, 0
        if a < b:
            x += sx
            i += 1
        elif b < a:
            y += sy
            j += 1
        else:
            if blocked[y, x + sx] and blocked[y + sy, x]:
                return False
            x += sx
            y += sy
            i += 1
            j += 1
        if blocked[y, x]:
            return False
    return True


@dataclass(frozen=True)
class LineOfSight:
    """The arrays the line-of-sight kernels need for one problem."""

    fast: bool  # d = 0: cell-centre pairs use :func:`los_d0`
    blocked: NDArray[np.uint8]
    xs: NDArray[np.float64]
    ys: NDArray[np.float64]
    covered: NDArray[np.bool_]
    bx: NDArray[np.float64]
    by: NDArray[np.float64]

    @classmethod
    def of(cls, geo: Geometry, blocked: NDArray[np.uint8]) -> LineOfSight:
        bx, by = geo.bands
        return cls(geo.clearance == 0.0, blocked, geo.xs, geo.ys, geo.covered, bx, by)

    def segment(self, p: tuple[float, float], q: tuple[float, float]) -> bool:
        """Line of sight between two points (numba; for tests and small jobs)."""
        return bool(
            los_points(p[0], p[1], q[0], q[1], self.fast, self.blocked, self.xs, self.ys, self.covered, self.bx, self.by, TOL)
        )


@numba.njit(cache=True)
def los_points(px, py, qx, qy, fast, blocked, xs, ys, cov, bx, by, tol):  # type: ignore[no-untyped-def]
    """Line of sight between two points: the integer walk where it is exact, else :func:`segment_free`."""
    if fast and px == np.floor(px) and py == np.floor(py) and qx == np.floor(qx) and qy == np.floor(qy):
        h, w = blocked.shape
        if 0 <= px < w and 0 <= py < h and 0 <= qx < w and 0 <= qy < h:
            if blocked[int(py), int(px)] or blocked[int(qy), int(qx)]:
                return False
            return los_d0(int(px), int(py), int(qx), int(qy), blocked)
    return segment_free(px, py, qx, qy, xs, ys, bx, by, cov, tol)


# ------------------------------------------------------------------------ search


@numba.njit(cache=True)
def _node_xy(v: int, w: int, n: int, sx: float, sy: float, gx: float, gy: float) -> tuple[float, float]:
    if v < n:
        return float(v % w), float(v // w)
    if v == n:
        return sx, sy
    return gx, gy


@numba.njit(cache=True)
def _theta_relax(  # type: ignore[no-untyped-def]
    u, pu, pux, puy, v, cost, w, n, sx, sy, gx, gy, fast, blocked, xs, ys, cov, bx, by, tol, g, parent, pos, hf, hh, hn, counters, size
):
    """Theta*'s two candidates for ``v``: from ``u``'s parent in line of sight, else via ``u``.

    The grid candidate is always kept (Nash et al. 2007 path 1), so no node ends up
    worse than its grid distance; the parent candidate is no longer than it
    (triangle inequality), so when that cannot improve ``g[v]`` neither can the grid one
    and no line of sight is computed.
    """
    vx, vy = _node_xy(v, w, n, sx, sy, gx, gy)
    gv = g[v]
    if pu != u:
        cand = g[pu] + math.hypot(vx - pux, vy - puy)
        if not cand < gv - EPS_IMPROVE:
            return size
        counters[2] += 1
        if fast and pu < n and v < n:
            counters[3] += (1 + int(math.hypot(vx - pux, vy - puy))) >> 2  # the integer walk is cheaper
            vis = los_d0(int(pux), int(puy), int(vx), int(vy), blocked)
        else:
            counters[3] += 1 + int(math.hypot(vx - pux, vy - puy))
            vis = segment_free(pux, puy, vx, vy, xs, ys, bx, by, cov, tol)
        if vis:
            g[v] = cand
            parent[v] = pu
            h = math.hypot(vx - gx, vy - gy)
            return heap_push(hf, hh, hn, pos, size, v, cand + h, h)
    cand = g[u] + cost
    if cand < gv - EPS_IMPROVE:
        g[v] = cand
        parent[v] = u
        h = math.hypot(vx - gx, vy - gy)
        return heap_push(hf, hh, hn, pos, size, v, cand + h, h)
    return size


@numba.njit(cache=True)
def theta_kernel(  # type: ignore[no-untyped-def]
    mask, w, goal, sx, sy, gx, gy, goal_extra, s_nodes, s_costs,
    fast, blocked, xs, ys, cov, bx, by, tol,
    g, parent, pos, hf, hh, hn, counters, budget, walk_budget,
):
    """Run Theta* with re-opening for at most ``budget`` expansions.

    Returns OVER_BUDGET once the generic line-of-sight checks have walked more than
    ``walk_budget`` cells in all (``counters[3]``): the caller then falls back to a
    cheaper answer, so a search whose checks are long and many cannot run away.

    Any node whose ``g`` drops is pushed again, closed or not. With the Euclidean
    heuristic (never above the grid distance) the goal is then popped with ``g`` no
    greater than its grid distance: the first node of an optimal grid path not yet
    expanded at its grid distance is always open with ``f`` at most that distance.
    Parent pointers only ever lead to nodes whose ``g`` has since not grown, so the
    extracted path is no longer than ``g[goal]``.
    """
    n = mask.shape[0]
    size = counters[0]
    done = 0
    virtual_goal = goal_extra.shape[0] > 0
    status = EXHAUSTED
    while size > 0:
        if done >= budget:
            status = RUNNING
            break
        if counters[3] > walk_budget:
            status = OVER_BUDGET
            break
        u, size = heap_pop(hf, hh, hn, pos, size)
        done += 1
        if u == goal:
            status = FOUND
            break
        pu = parent[u]
        pux, puy = _node_xy(pu, w, n, sx, sy, gx, gy)
        if u == n:
            for k in range(s_nodes.shape[0]):
                size = _theta_relax(
                    u, pu, pux, puy, s_nodes[k], s_costs[k], w, n, sx, sy, gx, gy, fast, blocked,
                    xs, ys, cov, bx, by, tol, g, parent, pos, hf, hh, hn, counters, size,
                )
            continue
        m = mask[u]
        for k in range(8):
            if (m >> k) & 1:
                v = u + DX[k] + DY[k] * w
                size = _theta_relax(
                    u, pu, pux, puy, v, COST[k], w, n, sx, sy, gx, gy, fast, blocked,
                    xs, ys, cov, bx, by, tol, g, parent, pos, hf, hh, hn, counters, size,
                )
        if virtual_goal and goal_extra[u] < _INF:
            size = _theta_relax(
                u, pu, pux, puy, n + 1, goal_extra[u], w, n, sx, sy, gx, gy, fast, blocked,
                xs, ys, cov, bx, by, tol, g, parent, pos, hf, hh, hn, counters, size,
            )
    counters[0] = size
    counters[1] += done
    return status


@numba.njit(cache=True)
def shortcut_kernel(pts, fast, blocked, xs, ys, cov, bx, by, tol):  # type: ignore[no-untyped-def]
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
    """The fallback: A*'s path, then the greedy line-of-sight shortcut (never longer than A*)."""
    sub = SearchContext(rng=ctx.rng, variant=None, termination=ctx.termination, started=ctx.started)
    out = astar.search(problem, sub, graph, ends)
    ctx.count(sub.evaluations)
    if out.path is None:
        return out
    # the forward pass (one check per vertex), not shortcut_kernel's farthest-first search:
    # A*'s path has many vertices and long checks are what the budget is for
    path = pull_string(np.ascontiguousarray(out.path, dtype=float), los.xs, los.ys, los.bx, los.by, los.covered, TOL)
    ctx.end_iteration(path_length(path), None)
    return SolverOutput(path, message="Theta*'s line-of-sight budget ran out; A*'s path, shortcut")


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
    los = LineOfSight.of(problem.geometry, graph.blocked)
    sx, sy = ends.start
    gx, gy = ends.goal
    extra = ends.goal_extra(n)
    s_nodes, s_costs = ends.start_links
    st = gg.SearchState.start(n + 2, ends.start_node, math.hypot(sx - gx, sy - gy))

    walk_budget = max(WALK_BUDGET_MIN, int(WALK_BUDGET_PER_CELL * problem.width * problem.height))

    def step(budget: int) -> int:
        return int(
            theta_kernel(
                graph.mask, w, ends.goal_node, float(sx), float(sy), float(gx), float(gy), extra, s_nodes, s_costs,
                los.fast, los.blocked, los.xs, los.ys, los.covered, los.bx, los.by, TOL,
                st.g, st.parent, st.pos, st.hf, st.hh, st.hn, st.counters, budget, walk_budget,
            )
        )

    # line-of-sight checks make an expansion dearer than A*'s, the generic port more so
    status = gg.drive(step, ctx, budget=gg.SLICE >> 3 if los.fast else gg.SLICE >> 6)
    ctx.count(int(st.counters[1] + st.counters[2]))
    if isinstance(status, str):
        return SolverOutput(None, stopped=status)
    if status == gg.OVER_BUDGET:
        return _grid_path_pulled(problem, ctx, los, graph, ends)
    if status == gg.EXHAUSTED:
        return SolverOutput(None, message="the goal is not reachable on the 8-connected grid graph")
    path = np.array([ends.node_xy(v, w, n) for v in st.path_nodes(ends.goal_node)], dtype=float)
    if len(path) == 1:  # start and goal are one node
        return SolverOutput(np.vstack([path, path]))
    keep = shortcut_kernel(path, los.fast, los.blocked, los.xs, los.ys, los.covered, los.bx, los.by, TOL)
    path = path[keep]
    ctx.end_iteration(path_length(path), None)
    return SolverOutput(path)
