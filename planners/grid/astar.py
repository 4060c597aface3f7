"""A* on the 8-connected grid graph: the MovingAI baseline (P. Hart, N. Nilsson, B. Raphael 1968).

Nodes are cell centres, straight moves cost 1 and diagonals sqrt(2), and a diagonal
needs both orthogonal neighbours (no corner cutting); with clearance ``d > 0`` the
nodes and moves are those the geometry accepts (:mod:`planners.grid.gridgraph`). The
heuristic is the octile distance, which is consistent, so the first time the goal is
popped its cost is the graph optimum: on MovingAI ``.scen`` lines it reproduces the
listed optimal length. It is kept optimal on purpose (no heuristic weight).

An endpoint that is not a cell centre is linked by feasible straight segments to the
valid centres within :func:`~planners.grid.gridgraph.link_radius` cells, so the path may
start and end with one any-angle segment; the octile heuristic is lowered by a
constant so that it stays consistent across those links.

Where the graph is the MovingAI rule on its nodes (always at clearance 0) the search
skips along straight and diagonal runs (jump point search, :mod:`planners.grid.jps`): the
same lengths from a fraction of the expansions. Elsewhere it runs the plain kernel
:func:`astar_kernel` (the indexed heap of
:mod:`planners.support.heap`, ties to the node nearer the goal, then the lower id), in slices
of :data:`~planners.grid.gridgraph.SLICE` expansions with the termination test in between.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numba
import numpy as np

from ..context import SearchContext, SolverOutput
from ..costs import path_cost
from ..geometry import path_length
from ..problem import Problem
from ..support.heap import heap_pop, heap_push
from . import gridgraph as gg
from . import jps
from .gridgraph import COST, DX, DY, EXHAUSTED, FOUND, RUNNING, octile, touch
from .landmarks import landmarks_for

__all__ = ["VARIANTS", "Params", "astar_cost_kernel", "astar_kernel", "search", "solve"]

VARIANTS: tuple[None] = (None,)


@dataclass(frozen=True)
class Params:
    """A* has no parameters: it stays optimal on its graph."""


_INF = np.inf
_NO_TABLE = (np.zeros((1, 0), dtype=np.float32), np.zeros(0), np.zeros(0), 1.0)

JUMP = True
"""Search with jump points (:mod:`planners.grid.jps`) where the graph allows it: the same
lengths, a fraction of the expansions. False runs the plain kernel everywhere (tests)."""


@numba.njit(cache=True)
def astar_kernel(
    mask, w, goal, gx, gy, hk, goal_extra, s_nodes, s_costs, g, parent, closed, pos, hf, hh, hn, touched, counters, budget
):
    """Run A* for at most ``budget`` expansions; returns RUNNING, FOUND or EXHAUSTED.

    ``h(v) = max(0, octile(v, goal) - hk)``: with ``hk = max_c(octile(c, goal) - e(c))``
    over the goal links ``c`` (0 for a cell goal) it is consistent, so closed nodes
    are final and the first goal pop is optimal. Nodes reached for the first time are
    recorded in ``touched`` (:class:`~planners.grid.gridgraph.SearchState`).
    """
    n = mask.shape[0]
    size = counters[0]
    done = 0
    virtual_goal = goal_extra.shape[0] > 0
    status = EXHAUSTED
    # The virtual start's links and the goal link are written out here and in jps.py: as shared
    # calls they cost 2 % more instructions here and 11 % in jump point search (docs/algorithms.md).
    while size > 0:
        if done >= budget:
            status = RUNNING
            break
        u, size = heap_pop(hf, hh, hn, pos, size)
        closed[u] = 1
        done += 1
        if u == goal:
            status = FOUND
            break
        gu = g[u]
        if u == n:  # virtual start: its links
            for k in range(s_nodes.shape[0]):
                v = s_nodes[k]
                ng = gu + s_costs[k]
                if ng < g[v]:
                    touch(v, g, touched, counters)
                    g[v] = ng
                    parent[v] = u
                    h = max(0.0, octile((v % w) - gx, (v // w) - gy) - hk)
                    size = heap_push(hf, hh, hn, pos, size, v, ng + h, h)
            continue
        m = mask[u]
        ux = u % w
        uy = u // w
        for k in range(8):
            if (m >> k) & 1:
                v = u + DX[k] + DY[k] * w
                if closed[v]:
                    continue
                ng = gu + COST[k]
                if ng < g[v]:
                    touch(v, g, touched, counters)
                    g[v] = ng
                    parent[v] = u
                    h = max(0.0, octile(ux + DX[k] - gx, uy + DY[k] - gy) - hk)
                    size = heap_push(hf, hh, hn, pos, size, v, ng + h, h)
        if virtual_goal and goal_extra[u] < _INF:
            v = n + 1
            ng = gu + goal_extra[u]
            if closed[v] == 0 and ng < g[v]:
                touch(v, g, touched, counters)
                g[v] = ng
                parent[v] = u
                size = heap_push(hf, hh, hn, pos, size, v, ng, 0.0)
    counters[0] = size
    counters[1] += done
    return status


@numba.njit(cache=True, inline="always")
def _landmark_bound(lm, lo, hi, v):
    """The largest landmark bound from ``v``: its distance outside each landmark's goal interval."""
    b = 0.0
    for k in range(lo.shape[0]):
        x = lm[v, k]
        d = lo[k] - x if x < lo[k] else x - hi[k]
        b = max(b, d)
    return b


@numba.njit(cache=True)
def astar_cost_kernel(
    mask, w, f, goal, gx, gy, hk, goal_extra, s_nodes, s_costs, g, parent, closed, pos, hf, hh, hn, touched, counters, budget,
    lm, lo, hi, shrink,
):  # fmt: skip
    """:func:`astar_kernel` under a cost layer (../shared/DESIGN.md §1c): a move between
    two centres lies half in each end cell (a diagonal crosses the shared corner only), so
    it costs its length times the mean of the two cells' factors ``f``. Factors are at
    least 1, so the octile bound stays admissible and consistent; where the graph has a
    landmark table ``lm`` (:mod:`planners.grid.landmarks`, else one with no columns) the
    bound is the larger of it and the landmarks' (the goal's interval ``lo``..``hi``)."""
    n = mask.shape[0]
    size = counters[0]
    done = 0
    virtual_goal = goal_extra.shape[0] > 0
    status = EXHAUSTED
    while size > 0:
        if done >= budget:
            status = RUNNING
            break
        u, size = heap_pop(hf, hh, hn, pos, size)
        closed[u] = 1
        done += 1
        if u == goal:
            status = FOUND
            break
        gu = g[u]
        if u == n:
            for k in range(s_nodes.shape[0]):
                v = s_nodes[k]
                ng = gu + s_costs[k]
                if ng < g[v]:
                    touch(v, g, touched, counters)
                    g[v] = ng
                    parent[v] = u
                    h = max(octile((v % w) - gx, (v // w) - gy) - hk, shrink * _landmark_bound(lm, lo, hi, v), 0.0)
                    size = heap_push(hf, hh, hn, pos, size, v, ng + h, h)
            continue
        m = mask[u]
        ux = u % w
        uy = u // w
        fu = f[u]
        for k in range(8):
            if (m >> k) & 1:
                v = u + DX[k] + DY[k] * w
                if closed[v]:
                    continue
                ng = gu + COST[k] * 0.5 * (fu + f[v])
                if ng < g[v]:
                    touch(v, g, touched, counters)
                    g[v] = ng
                    parent[v] = u
                    if pos[v] >= 0:  # queued: its bound is already in the heap
                        h = hh[pos[v]]
                    else:
                        h = max(octile(ux + DX[k] - gx, uy + DY[k] - gy) - hk, shrink * _landmark_bound(lm, lo, hi, v), 0.0)
                    size = heap_push(hf, hh, hn, pos, size, v, ng + h, h)
        if virtual_goal and goal_extra[u] < _INF:
            v = n + 1
            ng = gu + goal_extra[u]
            if closed[v] == 0 and ng < g[v]:
                touch(v, g, touched, counters)
                g[v] = ng
                parent[v] = u
                size = heap_push(hf, hh, hn, pos, size, v, ng, 0.0)
    counters[0] = size
    counters[1] += done
    return status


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
    factors = ctx.factors
    if factors is not None:  # links cost their §1c integral, not their length
        ends = _costed_links(ends, factors, w)
    gx, gy = ends.goal
    extra = ends.goal_extra(n)
    hk = 0.0
    if len(extra):  # lower the octile bound so that it never exceeds a goal link's length
        nodes, costs = ends.goal_links
        hk = max(0.0, max(octile(float(v % w - gx), float(v // w - gy)) - c for v, c in zip(nodes.tolist(), costs.tolist())))
    sx, sy = ends.start
    h0 = max(0.0, octile(float(sx - gx), float(sy - gy)) - hk)  # floats: the kernels' signature
    s_nodes, s_costs = ends.start_links
    pg = jps.jump_grid(problem.geometry) if JUMP and factors is None else None
    f = None if factors is None else np.ascontiguousarray(factors, dtype=np.float64).ravel()
    lm, lo, hi, shrink = _NO_TABLE
    if factors is not None:
        table = landmarks_for(problem.geometry, graph.valid, graph.mask, w, factors, ctx.stop_reason)
        if isinstance(table, str):
            return SolverOutput(None, stopped=table)
        if table is not None:
            goals = ends.goal_links[0] if ends.goal_node == n + 1 else np.array([ends.goal_node])
            lo, hi = table.goal_interval(goals)
            lm, shrink = table.table, table.shrink
    with gg.SearchState.start(n + 2, ends.start_node, h0) as st:

        def step(budget: int) -> int:
            if pg is not None:
                return int(
                    jps.jps_kernel(
                        pg, w, ends.start_node, ends.goal_node, float(gx), float(gy), hk, extra, s_nodes, s_costs,
                        st.g, st.parent, st.closed, st.pos, st.hf, st.hh, st.hn, st.touched, st.counters, budget,
                    )
                )
            if f is not None:
                return int(
                    astar_cost_kernel(
                        graph.mask, w, f, ends.goal_node, float(gx), float(gy), hk, extra, s_nodes, s_costs,
                        st.g, st.parent, st.closed, st.pos, st.hf, st.hh, st.hn, st.touched, st.counters, budget,
                        lm, lo, hi, shrink,
                    )
                )
            return int(
                astar_kernel(
                    graph.mask, w, ends.goal_node, float(gx), float(gy), hk, extra, s_nodes, s_costs,
                    st.g, st.parent, st.closed, st.pos, st.hf, st.hh, st.hn, st.touched, st.counters, budget,
                )
            )

        # a jump point expansion scans runs of cells: fewer of them per slice
        status = gg.drive(step, ctx, budget=gg.SLICE >> 4 if pg is not None else None)
        ctx.count(int(st.counters[1]))
        if isinstance(status, str):
            return SolverOutput(None, stopped=status)
        if status == gg.EXHAUSTED:
            return SolverOutput(None, message="the goal is not reachable on the 8-connected grid graph")
        nodes = st.path_nodes(ends.goal_node)
        cost = float(st.g[ends.goal_node])
    path = gg.merge_collinear(ends.coords(nodes, w, n))
    if len(path) == 1:  # start and goal are one node
        path = np.vstack([path, path])
    ctx.end_iteration(cost if factors is None else path_length(path), None)  # the history is of lengths
    return SolverOutput(path)


def _costed_links(ends: gg.Endpoints, factors: np.ndarray, w: int) -> gg.Endpoints:
    """The endpoints with each link's cost its segment's §1c integral under ``factors``."""

    def costed(point: tuple[float, float], links: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        nodes, _ = links
        costs = np.array([path_cost([point, (float(v % w), float(v // w))], factors) for v in nodes.tolist()])
        return nodes, costs.astype(np.float64).reshape(-1)

    return dataclasses.replace(
        ends, start_links=costed(ends.start, ends.start_links), goal_links=costed(ends.goal, ends.goal_links)
    )
