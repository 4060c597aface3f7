"""Theta*: any-angle A* on the grid graph (A. Nash, K. Daniel, S. Koenig, A. Felner 2007).

Theta* searches the same graph as :mod:`planners.astar`, but when it relaxes a
neighbour ``v`` of the expanded node ``u`` it first tries to link ``v`` straight to
``u``'s parent ("path 2"), which succeeds when that segment is feasible; otherwise
``v`` goes through ``u`` ("path 1"). Line of sight is the exact feasibility of
DESIGN.md §1 (pinch points, shared edges, clearance): a numba cell walk for ``d = 0``
between centres, and a numba port of :meth:`Geometry.segments_free` otherwise.

Plain Theta* may return a path longer than the 8-connected optimum, because a node
closed early is never improved. Three choices make this one never longer:

1. the grid candidate (path 1) is kept whenever the parent candidate fails;
2. a node whose cost drops is re-opened, closed or not (the heuristic is the
   Euclidean distance, which never exceeds the grid distance), so the goal is popped
   with a cost no greater than its grid distance;
3. a final greedy line-of-sight shortcut pass, which can only shorten the path.

The MovingAI tests check this on every ``.scen`` line of the small maps. Endpoints
that are not cell centres enter the graph as in A* (:mod:`planners.gridgraph`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import gridgraph as gg
from .context import SearchContext, SolverOutput
from .geometry import TOL, path_length
from .problem import Problem
from .visibility import pull_string

__all__ = ["VARIANTS", "Params", "solve"]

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


def _grid_path_pulled(problem: Problem, ctx: SearchContext, los: gg.LineOfSight, graph: gg.GridGraph, ends: gg.Endpoints) -> SolverOutput:
    """The fallback: A*'s path, then the greedy line-of-sight shortcut (never longer than A*)."""
    from . import astar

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
    los = gg.LineOfSight.of(problem.geometry, graph.blocked)
    sx, sy = ends.start
    gx, gy = ends.goal
    extra = ends.goal_extra(n)
    s_nodes, s_costs = ends.start_links
    st = gg.SearchState.start(n + 2, ends.start_node, math.hypot(sx - gx, sy - gy))

    walk_budget = max(WALK_BUDGET_MIN, int(WALK_BUDGET_PER_CELL * problem.width * problem.height))

    def step(budget: int) -> int:
        return int(
            gg.theta_kernel(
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
    keep = gg.shortcut_kernel(path, los.fast, los.blocked, los.xs, los.ys, los.covered, los.bx, los.by, TOL)
    path = path[keep]
    ctx.end_iteration(path_length(path), None)
    return SolverOutput(path)
