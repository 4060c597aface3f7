"""``exact``: the shortest feasible path of DESIGN.md §1, the yardstick of every quality ratio.

Method
------
The free space is the plane minus the interior of the union of the dilated blocked
squares (and minus pinch points), inside the shrunk bounds: a polygonal domain. A
shortest path in such a domain is a polyline that bends only at *reflex* vertices of
the domain, i.e. at convex corners of the obstacle union (a corner with exactly one of
its four elementary rectangles covered). Concave corners, pinch points and points on
edges are never bends: the free angle there is at most 180 degrees. So the optimum is
the shortest path in the visibility graph on ``{start, goal} + convex_corners`` whose
edges are the segments that ``Geometry.segments_free`` accepts.

By default the answer comes from a Polyanya search over the map's navigation mesh
(:mod:`planners.anyangle.polyanya`: free rectangles merged into convex polygons, built once per
map and clearance in about the time of one grid Dijkstra, and cached per process). It
returns the same optimum: a shortest path in the domain is one in that visibility
graph. With ``prepare=False`` this module finds the path on the grid geometry alone,
the independent check the tests hold Polyanya to:

1. **A\\*** over the visibility graph with the Euclidean heuristic ``h(v) = |v - goal|``
   (admissible and consistent, so a vertex is final when it is expanded), with
   successors generated lazily when a vertex is expanded.
2. **Taut successors only.** Let Q be the covered quadrant at corner u and p u's parent.
   The bend p -> u -> w is locally shortest iff the shorter arc between the directions
   u->p and u->w contains Q (otherwise a chord near u shortens it). So the successors of
   u lie in one arc of directions (at most 180 degrees, see
   :func:`planners.anyangle.visibility.angles.corner_allowed_arc`), and a corner v is worth reaching
   from u only if u lies in one of the two quadrants at v adjacent to v's covered
   quadrant, off the lines that extend its edges
   (:func:`planners.anyangle.visibility.angles.corner_tangent`). Keeping one parent per vertex stays
   exact: if u is reached optimally by two parents and the continuation to w is taut
   for one only, the other path to w is not taut, so it can be shortened strictly, so
   w's optimal path does not run through u that way at all (collinear ties are
   covered because the straight segment through u is itself an edge).
3. **A visibility sweep** (:func:`planners.anyangle.visibility.sweep.sweep`) lists the corners that
   may be visible from u inside that arc, ring by ring around u, closing directions
   as covered rectangles are met; its list is a superset of the visible corners, and
   each candidate is confirmed by an exact line-of-sight kernel that reproduces
   ``Geometry.segments_free`` step for step (and stops at the first blocked sample).
   The start, which is not a corner, is expanded by brute force over all corners.
4. **An upper bound** UB from a feasible grid path (A* over the free elementary
   rectangles, then string-pulled; checked with the exact kernel) prunes a successor v
   when ``g(u) + |uv| + h(v) > UB`` (it cannot lie on a path shorter than UB), bounds
   the sweep radius, and ends the search as soon as the smallest f in the open list
   reaches UB (then the UB path is optimal). Measured on 512 x 512 maps it saves only
   5-15 % (the bound is some 5 % above the optimum and the sweep, not the line-of-sight
   tests, dominates), but it also gives a feasible answer if a deadline stops the search.

Pruning never drops a vertex of an optimal path, and the search stops when the goal is
expanded (or f reaches UB), so the length returned is the visibility-graph optimum; the
direction tests use a slack of ``ANG_EPS`` so rounding can only keep more.

Output: the path ``[start, corners..., goal]``; ``SolverOutput(None)`` when start and goal
lie in different free components. If a deadline or a cancel stops the search first,
the UB path is returned (feasible, not proven optimal) with the stop reason. The whole
search counts as one iteration; ``evaluations`` counts line-of-sight tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..context import SearchContext, SolverOutput
from ..geometry import TOL, Geometry, path_length
from ..problem import Problem
from ..support.heap import heap_push
from . import polyanya
from .visibility import (
    CONTINUE,
    FOUND,
    UB_OPTIMAL,
    CornerSearch,
    GridArrays,
    search,
    segment_free,
    upper_bound_path,
)

__all__ = ["VARIANTS", "Params", "ShortestPath", "shortest_path", "solve"]

VARIANTS = (None,)

_CHUNK = 256
"""Expansions between two looks at the deadline / cancel flag."""


@dataclass(frozen=True)
class Params:
    """``exact`` has no parameters: its answer is defined by the geometry alone."""


# ------------------------------------------------------------------------- driver

@dataclass
class ShortestPath:
    """What :func:`shortest_path` found. ``path`` is None when no path exists."""

    path: NDArray[np.float64] | None
    proven: bool
    """True when the length is the proven optimum (False: stopped early, UB path)."""
    stopped: str | None = None
    expansions: int = 0
    los_tests: int = 0
    rings: int = 0
    """Sweep rings visited (with ``rects``, rectangles visited: the work done)."""
    rects: int = 0
    prepared: bool = False
    """True when the answer came from the prepared mesh (Polyanya)."""


def shortest_path(
    geo: Geometry,
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    ctx: SearchContext | None = None,
    *,
    use_upper_bound: bool = True,
    prepare: bool = True,
) -> ShortestPath:
    """The visibility-graph shortest path from ``start`` to ``goal`` (both free points).

    Parameters
    ----------
    geo : the map's :class:`Geometry` (any clearance).
    start, goal : ``(2,)`` points, both free.
    ctx : polled every few hundred expansions for a deadline or a cancel (optional).
    use_upper_bound : False skips the grid-path bound of the lazy search (for measurements; slower).
    prepare : True (default) answers with Polyanya on the map's mesh
        (:mod:`planners.anyangle.polyanya`, built on first use and cached per process); False runs
        the lazy visibility-graph search, which needs no preparation.

    Returns
    -------
    ShortestPath
        ``path`` is ``[start, corners..., goal]``, or None when no feasible path exists
        (or the search was stopped before any path was known).

    Examples
    --------
    >>> import numpy as np
    >>> from planners.geometry import Geometry, path_length
    >>> geo = Geometry(np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0]], dtype=bool))
    >>> res = shortest_path(geo, np.array([0.0, 0.0]), np.array([2.0, 2.0]))
    >>> res.path.tolist(), round(path_length(res.path) ** 2, 9)  # around a corner: sqrt(10)
    ([[0.0, 0.0], [1.5, 0.5], [2.0, 2.0]], 10.0)
    """
    start = np.asarray(start, dtype=float).reshape(2)
    goal = np.asarray(goal, dtype=float).reshape(2)
    if np.abs(start - goal).max() <= TOL:
        return ShortestPath(np.array([start, goal]), True)
    if not geo.connected(start, goal):
        return ShortestPath(None, True)
    bx, by = geo.bands
    if segment_free(start[0], start[1], goal[0], goal[1], geo.xs, geo.ys, bx, by, geo.covered, TOL):
        return ShortestPath(np.array([start, goal]), True, los_tests=1)
    if prepare:
        stop = ctx.stop_reason if ctx is not None else None
        route = polyanya.shortest_path(polyanya.prepare(geo), start, goal, stop=stop)
        if route.path is not None:
            return ShortestPath(route.path, True, expansions=route.expansions, los_tests=1, prepared=True)
        if route.stopped is not None:
            return ShortestPath(upper_bound_path(GridArrays(geo), start, goal), False, stopped=route.stopped, los_tests=1)
        # Connected but not found: cannot happen (the mesh tiles the free space).
    arr = GridArrays(geo)
    ub_path = upper_bound_path(arr, start, goal) if use_upper_bound else None
    ub = path_length(ub_path) if ub_path is not None else math.inf
    ubs = ub * (1.0 + 1e-9) + 1e-9 if math.isfinite(ub) else math.inf

    n = arr.n
    vx, vy, q0 = arr.vertices(start, goal)
    ci = np.concatenate([arr.ci, [-1, -1]])
    cj = np.concatenate([arr.cj, [-1, -1]])
    m = n + 2
    cs = CornerSearch.of(m)
    g, parent, closed, hf, hh, hn, hpos = cs.g, cs.parent, cs.closed, cs.hf, cs.hh, cs.hn, cs.hpos
    fk = np.full(m, np.inf)
    stamp = np.zeros(m, dtype=np.int64)
    cand = np.empty(m, dtype=np.int64)
    state = np.zeros(4, dtype=np.int64)
    stats = np.zeros(3, dtype=np.int64)
    s = n
    g[s] = 0.0
    fk[s] = math.hypot(*(goal - start))
    state[0] = heap_push(hf, hh, hn, hpos, state[0], s, fk[s], -g[s])

    stopped = ctx.stop_reason() if ctx is not None else None
    status = CONTINUE
    while stopped is None:
        status = search(_CHUNK, vx, vy, q0, ci, cj, arr.xs, arr.ys, arr.bx, arr.by, arr.cov, arr.cid, arr.tol, g, parent, closed, fk, hf, hh, hn, hpos, stamp, cand, state, stats, ubs)
        if status != CONTINUE:
            break
        stopped = ctx.stop_reason() if ctx is not None else None
    out = ShortestPath(ub_path, False, expansions=int(state[1]), los_tests=int(state[2]) + 1, rings=int(stats[0]), rects=int(stats[1]))
    if status == FOUND:
        out.path, out.proven = cs.path(vx, vy, start, goal), True
    elif status == UB_OPTIMAL or stopped is not None:
        out.proven, out.stopped = status == UB_OPTIMAL, stopped
    # else exhausted although connected: cannot happen while the sweep is a superset (the UB path, unproven)
    return out


def solve(problem: Problem, params: Params, ctx: SearchContext) -> SolverOutput:
    """Shortest feasible path of ``problem`` (see the module docstring)."""
    res = shortest_path(problem.geometry, np.array(problem.start), np.array(problem.goal), ctx)
    ctx.count(res.los_tests)
    if res.path is None:
        ctx.end_iteration(None)
        if res.stopped is not None:
            return SolverOutput(None, stopped=res.stopped)
        return SolverOutput(None, message="start and goal lie in different free components")
    length = path_length(res.path)
    ctx.end_iteration(length)
    message = None if res.proven else "stopped before optimality was proven; this is the best feasible path found"
    return SolverOutput(res.path, stopped=res.stopped, message=message, proven_optimal=res.proven)
