"""``exact``: the shortest feasible path of ../shared/DESIGN.md §1, the yardstick of every quality ratio.

The optimum is the shortest path in the visibility graph on start, goal and the convex
corners of the dilated obstacle union. By default Polyanya answers on the map's prepared
navigation mesh (:mod:`planners.anyangle.polyanya`); with ``prepare=False`` a lazy A*
over that visibility graph answers on the geometry alone (:mod:`planners.anyangle.visibility`),
the independent check the tests hold Polyanya to. Why both are exact: ``docs/algorithms.md``,
"Shortest-path engines" and "Baselines" (``exact``).

Output: the path ``[start, corners..., goal]``; ``SolverOutput(None)`` when start and goal
lie in different free components. If a deadline or a cancel stops the search first, the
upper-bound path (a string-pulled grid path) is returned, feasible but not proven optimal,
with the stop reason. The whole search counts as one iteration; ``evaluations`` counts
line-of-sight tests.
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
    if not prepare and not geo.connected(start, goal):  # (the mesh's components answer it below)
        return ShortestPath(None, True)
    bx, by = geo.bands
    if segment_free(start[0], start[1], goal[0], goal[1], geo.xs, geo.ys, bx, by, geo.covered, TOL):
        return ShortestPath(np.array([start, goal]), True, los_tests=1)
    if prepare:
        stop = ctx.stop_reason if ctx is not None else None
        route = polyanya.shortest_path(polyanya.prepare(geo), start, goal, stop=stop)
        if route.path is not None:
            return ShortestPath(route.path, True, expansions=route.expansions, los_tests=1, prepared=True)
        if route.stopped is not None:  # (stopped only after the mesh found the two connected)
            return ShortestPath(upper_bound_path(GridArrays(geo), start, goal), False, stopped=route.stopped, los_tests=1)
        return ShortestPath(None, True)  # blocked endpoints, or not connected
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
