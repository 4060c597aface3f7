"""Jump point search: A* on the 8-connected MovingAI graph with most of its nodes skipped.

D. Harabor, A. Grastien, "Online Graph Pruning for Pathfinding on Grid Maps" (AAAI
2011), in the form for grids without corner cutting (a diagonal needs both orthogonal
neighbours free, as in :mod:`planners.grid.gridgraph`). With uniform straight (1) and
diagonal (sqrt 2) costs, a node reached by a straight or diagonal run only needs to
be *expanded* where the run could usefully turn: :func:`jps_kernel` scans runs cell by
cell and pushes only their *jump points* into the open list, with the run's length as
the edge cost. So it is A* (octile heuristic, consistent) on a smaller graph whose
shortest paths have the same lengths as the grid graph's; the returned polyline is the
same kind of path as A*'s (straight and diagonal runs through free cells).

Jump points, moving in direction ``(dx, dy)`` from the previous cell:

* straight: a cell with a *forced* neighbour, a free side cell ``s`` whose cell behind
  (``s - (dx, dy)``) is blocked: then ``s`` cannot be reached by a diagonal from the
  previous cell, and the shortest way to it may run through this cell;
* diagonal: a cell from which a straight run along ``(dx, 0)`` or ``(0, dy)`` reaches a
  jump point (without corner cutting, diagonal moves have no forced neighbours: the
  cells they would force are reached at least as cheaply around the free orthogonals);
* a target: the goal cell, or any cell linked to a non-centre goal.

An expanded node continues in every direction but backwards when it was reached by a
straight run, and in ``(dx, 0)``, ``(0, dy)``, ``(dx, dy)`` when by a diagonal one (the
start, and cells linked to a non-centre start, in all eight). That is the pruning of
the paper with the side cells of straight runs always added (a superset, as in
PathFinding.js's no-corner-cutting finder): extra successors cost a few pushes and
cannot lose optimality. The tests check the lengths against an independent Dijkstra and
the MovingAI optima.

Only for graphs that *are* the MovingAI rule on their nodes (:func:`jump_grid`):
always at clearance 0, and at a clearance whenever the clearance graph happens to be;
otherwise :mod:`planners.grid.astar` runs its plain kernel.
"""

from __future__ import annotations

import threading
import weakref

import numba
import numpy as np
from numpy.typing import NDArray

from ..geometry import Geometry
from ..support.heap import heap_pop, heap_push
from .gridgraph import EXHAUSTED, FOUND, RUNNING, SQRT2, graph_moves, mask_d0, octile, touch

__all__ = ["jps_kernel", "jump_grid"]

_INF = np.inf

_GRIDS: weakref.WeakKeyDictionary[Geometry, NDArray[np.uint8] | None] = weakref.WeakKeyDictionary()
_GRIDS_LOCK = threading.Lock()


def jump_grid(geo: Geometry) -> NDArray[np.uint8] | None:
    """Blocked flags of the graph's cells, padded by one blocked cell (flat, ``(H+2)*(W+2)``), or None.

    None when the grid graph of ``geo`` is not the MovingAI rule applied to its nodes
    (its moves checked against the rule's, not assumed): jump point search would then
    search another graph. Built once per geometry (a byte a cell, freed with it).
    """
    with _GRIDS_LOCK:
        if geo in _GRIDS:
            return _GRIDS[geo]
    valid, mask = graph_moves(geo)
    h, w = geo.grid.shape
    blocked = ~valid.reshape(h, w)
    out = None
    if np.array_equal(mask_d0(blocked), mask):
        out = np.pad(blocked, 1, constant_values=True).astype(np.uint8).ravel()
    with _GRIDS_LOCK:
        _GRIDS[geo] = out
    return out


@numba.njit(cache=True)
def _run(pg, w, x, y, dx, dy, goal, goal_extra):
    """Steps of the straight run from ``(x, y)`` along ``(dx, dy)`` to its jump point (0: none, a dead end)."""
    w2 = w + 2
    s = dx + dy * w2
    side = w2 if dx != 0 else 1
    q = (y + 1) * w2 + x + 1
    virtual_goal = goal_extra.shape[0] > 0
    k = 0
    while True:
        q += s
        if pg[q]:
            return 0
        k += 1
        v = (y + k * dy) * w + x + k * dx
        if v == goal or (virtual_goal and goal_extra[v] < _INF):
            return k
        if (pg[q - side] == 0 and pg[q - side - s] != 0) or (pg[q + side] == 0 and pg[q + side - s] != 0):
            return k


@numba.njit(cache=True)
def _diagonal(pg, w, x, y, dx, dy, goal, goal_extra):
    """Steps of the diagonal run from ``(x, y)`` along ``(dx, dy)`` to its jump point (0: none)."""
    w2 = w + 2
    virtual_goal = goal_extra.shape[0] > 0
    k = 0
    while True:
        q = (y + 1) * w2 + x + 1
        if pg[q + dx] or pg[q + dy * w2] or pg[q + dx + dy * w2]:
            return 0
        x += dx
        y += dy
        k += 1
        v = y * w + x
        if v == goal or (virtual_goal and goal_extra[v] < _INF):
            return k
        if _run(pg, w, x, y, dx, 0, goal, goal_extra) or _run(pg, w, x, y, 0, dy, goal, goal_extra):
            return k


@numba.njit(cache=True)
def jps_kernel(
    pg, w, start, goal, gx, gy, hk, goal_extra, s_nodes, s_costs, g, parent, closed, pos, hf, hh, hn, touched, counters, budget
):
    """Run jump point search for at most ``budget`` expansions; returns RUNNING, FOUND or EXHAUSTED.

    The arguments are :func:`planners.grid.astar.astar_kernel`'s, with the padded blocked
    grid ``pg`` (:func:`jump_grid`) for the edge masks and the start node added (it and
    the cells linked to a virtual start expand in all directions).
    """
    n = g.shape[0] - 2
    size = counters[0]
    done = 0
    virtual_goal = goal_extra.shape[0] > 0
    status = EXHAUSTED
    # The virtual start's links and the goal link are written out here and in astar.py: as shared
    # calls they cost 11 % more instructions here and 2 % in A* (docs/algorithms.md).
    dirs_x = np.empty(8, dtype=np.int64)
    dirs_y = np.empty(8, dtype=np.int64)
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
        ux = u % w
        uy = u // w
        p = parent[u]
        nd = 0
        if u == start or p == n:
            for ddx in range(-1, 2):
                for ddy in range(-1, 2):
                    if ddx != 0 or ddy != 0:
                        dirs_x[nd] = ddx
                        dirs_y[nd] = ddy
                        nd += 1
        else:
            dx = np.sign(ux - p % w)
            dy = np.sign(uy - p // w)
            if dx != 0 and dy != 0:
                dirs_x[0], dirs_y[0] = dx, 0
                dirs_x[1], dirs_y[1] = 0, dy
                dirs_x[2], dirs_y[2] = dx, dy
                nd = 3
            else:  # straight: on, the two sides, the two diagonals ahead
                sx = dy  # a side direction (perpendicular)
                sy = dx
                dirs_x[0], dirs_y[0] = dx, dy
                dirs_x[1], dirs_y[1] = sx, sy
                dirs_x[2], dirs_y[2] = -sx, -sy
                dirs_x[3], dirs_y[3] = dx + sx, dy + sy
                dirs_x[4], dirs_y[4] = dx - sx, dy - sy
                nd = 5
        for i in range(nd):
            ddx = dirs_x[i]
            ddy = dirs_y[i]
            if ddx != 0 and ddy != 0:
                k = _diagonal(pg, w, ux, uy, ddx, ddy, goal, goal_extra)
                cost = k * SQRT2
            else:
                k = _run(pg, w, ux, uy, ddx, ddy, goal, goal_extra)
                cost = float(k)
            if k == 0:
                continue
            jx = ux + k * ddx
            jy = uy + k * ddy
            v = jy * w + jx
            if closed[v]:
                continue
            ng = gu + cost
            if ng < g[v]:
                touch(v, g, touched, counters)
                g[v] = ng
                parent[v] = u
                h = max(0.0, octile(jx - gx, jy - gy) - hk)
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
