"""A* on the 8-connected grid graph: the MovingAI baseline (P. Hart, N. Nilsson, B. Raphael 1968).

Nodes are cell centres, straight moves cost 1 and diagonals sqrt(2), and a diagonal
needs both orthogonal neighbours (no corner cutting); with clearance ``d > 0`` the
nodes and moves are those the geometry accepts (:mod:`planners.gridgraph`). The
heuristic is the octile distance, which is consistent, so the first time the goal is
popped its cost is the graph optimum: on MovingAI ``.scen`` lines it reproduces the
listed optimal length. It is kept optimal on purpose (no heuristic weight).

An endpoint that is not a cell centre is linked by feasible straight segments to the
valid centres within :func:`~planners.gridgraph.link_radius` cells, so the path may
start and end with one any-angle segment; the octile heuristic is lowered by a
constant so that it stays consistent across those links.

The search runs in a numba kernel (binary heap with deterministic ties), in slices
of :data:`~planners.gridgraph.SLICE` expansions with the termination test in between.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import gridgraph as gg
from .context import SearchContext, SolverOutput
from .problem import Problem

__all__ = ["VARIANTS", "Params", "solve"]

VARIANTS: tuple[None] = (None,)


@dataclass(frozen=True)
class Params:
    """A* has no parameters: it stays optimal on its graph."""


def _octile(dx: float, dy: float) -> float:
    dx, dy = abs(dx), abs(dy)
    return max(dx, dy) + (gg.SQRT2 - 1.0) * min(dx, dy)


def solve(problem: Problem, params: Params, ctx: SearchContext) -> SolverOutput:
    """Shortest path on the grid graph from ``problem.start`` to ``problem.goal``.

    Returns the cell-centre path with collinear runs merged (plus the endpoints when
    they are not centres), ``SolverOutput(None)`` when the graph holds no path, or
    the stop reason when the termination test fired first.
    """
    return search(problem, ctx)


def search(problem: Problem, ctx: SearchContext, graph: gg.GridGraph | None = None, ends: gg.Endpoints | None = None) -> SolverOutput:
    """:func:`solve` on a graph (and endpoints) the caller may have built already (Theta*'s fallback)."""
    stop = ctx.stop_reason()
    if stop is not None:
        return SolverOutput(None, stopped=stop)
    if graph is None:
        graph = gg.build_graph(problem)
    if ends is None:
        ends = gg.endpoints(graph, problem)
    n, w = graph.n, graph.width
    missing = ends.unlinked(n)
    if missing is not None:
        return gg.unlinked_output(problem, missing)
    gx, gy = ends.goal
    extra = ends.goal_extra(n)
    hk = 0.0
    if len(extra):  # lower the octile bound so that it never exceeds a goal link's length
        nodes, costs = ends.goal_links
        hk = max(0.0, max(_octile(v % w - gx, v // w - gy) - c for v, c in zip(nodes.tolist(), costs.tolist())))
    sx, sy = ends.start
    h0 = max(0.0, _octile(sx - gx, sy - gy) - hk)
    st = gg.SearchState.start(n + 2, ends.start_node, h0)
    s_nodes, s_costs = ends.start_links

    def step(budget: int) -> int:
        return int(
            gg.astar_kernel(
                graph.mask, w, ends.goal_node, float(gx), float(gy), hk, extra, s_nodes, s_costs,
                st.g, st.parent, st.closed, st.pos, st.hf, st.hh, st.hn, st.counters, budget,
            )
        )

    status = gg.drive(step, ctx)
    ctx.count(int(st.counters[1]))
    if isinstance(status, str):
        return SolverOutput(None, stopped=status)
    if status == gg.EXHAUSTED:
        return SolverOutput(None, message="the goal is not reachable on the 8-connected grid graph")
    path = np.array([ends.node_xy(v, w, n) for v in st.path_nodes(ends.goal_node)], dtype=float)
    path = gg.merge_collinear(path)
    if len(path) == 1:  # start and goal are one node
        path = np.vstack([path, path])
    ctx.end_iteration(float(st.g[ends.goal_node]), None)
    return SolverOutput(path)
