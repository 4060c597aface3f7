"""MPSO*: the paper's modified particle swarm optimisation (section 4), as written and enhanced.

A swarm leaves the start. Each iteration every particle updates its velocity (eqs. 9-10)
and its position (eqs. 11-12) with an error term toward the target (eqs. 13-14); a move
into an obstacle is relocated outside it (section 4.5); particles are scored by eq. 6;
the path is the sequence of gbest points, each linked to the previous one by a feasible
segment, closed by the target once a gbest sees it.

``variant="paper"`` reads the paper's gaps as ``docs/algorithms.md`` ("MPSO*", "How the
paper variant reads the text") sets out; ``"enhanced"`` (the default) steers by geodesic
distance (the cell field of :mod:`.fields`, or on large maps the shortest route's bends,
:mod:`.roadmap`), refuses detours, regroups a stalled swarm and refines the path (same
document, "What the enhanced variant changes"). Code where it departs from the paper says
"enhanced".

Both variants check ``ctx.stop_reason()`` every iteration. A swarm has a path only once
a gbest sees the target, so a deadline before that ends the search without one; a
deadline reached before the final pass returns the unrefined path; ``patience``
iterations without a new gbest give up without a path (``no_path_found``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

from ..context import SearchContext, SolverOutput
from ..geometry import path_length
from ..params import bounded
from ..problem import Problem
from ..termination import StopReason
from .fields import (
    DistanceField,
    FastGeometry,
    as_fast,
    distance_field,
    rect_graph,
    relocate_one,
    scratch,
    segment_free_one,
)
from .roadmap import LARGE_CELLS, CornerField, RouteField, build_stop, corner_field, corner_graph, route_field
from .smoothing import refine_checked

__all__ = ["CORNER_REACH", "DETOUR_SLACK", "REGROUP_EVERY", "VARIANTS", "V_FLOOR", "Params", "solve"]

VARIANTS: tuple[str, ...] = ("enhanced", "paper")

V_FLOOR = 0.1
"""Slowest particle speed (cells per iteration) in ``t = d / v`` with ``speed="particle"``."""
DETOUR_SLACK = 0.02
"""Enhanced: a new gbest may lengthen the estimated route by this fraction of its step."""
REGROUP_EVERY = 5
"""Enhanced: stalled iterations after which the swarm regroups on gbest."""
CORNER_REACH = 1.1
"""Enhanced, corner roadmap: the goal's Dijkstra stops at this multiple of the start's distance."""
CORNER_LOOKAHEAD = 4
"""Enhanced, corner roadmap: farthest carrot in corners down the roadmap (corners farther down are rarely seen)."""
ROUTE_LOOKAHEAD = 4
"""Enhanced, route roadmap: farthest carrot in nodes (approach points, bends, departure points) down the route."""
ROADMAPS: tuple[str, ...] = ("auto", "cells", "corners", "route")
"""``roadmap`` parameter: who decides (``route`` on large maps), the cell field, the visibility graph, the route."""
CORNER_WINDOW = 8
"""Enhanced, corner roadmap: the final pass's shortcuts jump over at most this many vertices."""
MIN_STEP = 1e-6
"""A new gbest must lie farther than this (max norm) from the old one: creeping into a corner is no progress,
and it keeps path points clear of the geometry's tolerance."""


@dataclass(frozen=True)
class Params:
    """MPSO* parameters (defaults from the paper's section 5.2 where it gives them)."""

    particles: int = bounded(5, 1, 1000, "swarm size (the paper tries 5, 10, 50, 100; 5 suffices there)")
    iterations: int = bounded(1000, 1, 100_000, "iteration limit (the paper's runs end within ~35; its Table 6 uses 10, 50, 100)")
    w: float = bounded(0.02, 0.0, 1.0, "inertia weight w of eqs. 9-10")
    c1: float = bounded(2.0, 0.0, 4.0, "cognitive (self-confidence) factor c1 of eqs. 9-10")
    c2: float = bounded(2.0, 0.0, 4.0, "social (swarm-confidence) factor c2 of eqs. 9-10")
    wd: float = bounded(100.0, 1e-6, 1e6, "distance weight wd of eq. 6")
    wt: float = bounded(1.0, 0.0, 1e6, "travel-time weight wt of eq. 6")
    r_max: float = bounded(1.0, 0.0, 2.0, "the error term's random factor r is uniform in [0, r_max] (eqs. 11-12)")
    patience: int = bounded(25, 1, 100_000, "give up after this many iterations without a new gbest")
    lookahead: int = bounded(16, 1, 4096, "enhanced: farthest carrot, in nodes down the roadmap (cells of the distance field, or corners)")
    roadmap: str = bounded(
        "auto",
        choices=ROADMAPS,
        doc="enhanced: geodesic guidance on the cell field ('cells'), the prepared visibility graph's corners ('corners'), "
        "the bends of the shortest route on the prepared Polyanya mesh ('route'), or the route on large maps only ('auto')",
    )
    refine: bool = bounded(True, doc="enhanced: final shortcut/taut pass toward the any-angle optimum")
    speed: str = bounded(
        "robot",
        choices=("robot", "particle"),
        doc="v in eq. 8: the robot's constant speed (1 cell per time unit) or the particle's last move length",
    )


# --------------------------------------------------------------------------- guidance


class _Guide:
    """What the error term (eqs. 13-14) heads for and what the fitness distance measures.

    ``geodesic=False`` is the paper's: straight toward the target. ``geodesic=True`` is the
    enhanced one, on a roadmap with a distance to the goal at every node: of the nodes 0,
    1, 2, 4, ... ``lookahead`` steps down the roadmap from the particle's node and from
    gbest's node, and the target, the one the particle sees that minimises
    ``|x - c| + dist(c)`` (the length of a real route); that minimum is the distance, and
    the farthest-down of its (near-)ties the carrot. Sharing gbest's nodes keeps estimates
    consistent: a particle on the segment from gbest to its carrot sees that carrot too,
    so its route estimate is no longer than gbest's.

    Two roadmaps: the cell-centre (or elementary-rectangle) lattice of a
    :class:`~planners.metaheuristics.fields.DistanceField` (``lattice``: a particle's own node is the best
    visible one of the four lattice nodes around it), or the corners of the prepared
    visibility graph (:mod:`planners.metaheuristics.roadmap`: a particle's own node is its last carrot,
    and gbest's is gbest's carrot; ``start_node`` is the start's).
    """

    def __init__(
        self, geo: FastGeometry, goal: NDArray[np.float64], field: DistanceField | None = None, lookahead: int = 1,
        corners: CornerField | RouteField | None = None, start_node: int = -1,
    ) -> None:
        self.geo = geo
        self.goal = goal
        self.geodesic = field is not None or corners is not None
        self.lattice = corners is None
        self.start_node = start_node
        if field is not None:
            self.cx, self.cy = field.graph.cx, field.graph.cy
            self.kx, self.ky = self.cx, self.cy
            self.dist = np.ascontiguousarray(field.dist.ravel())
            self.dtrue = self.dist
            succ = field.successor
        elif corners is not None:
            self.cx, self.cy = corners.cx, corners.cy
            pts = corners.offset_points()  # carrots just off the corners (roadmap.CARROT_OFFSET)
            self.kx, self.ky = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
            self.dtrue = corners.dist
            self.dist = np.full(len(self.dtrue), np.nan)  # carrot-point route lengths, filled on demand (_corner_value)
            succ = corners.succ
        else:
            self.dist = self.dtrue = np.zeros(0)
            self.tables = np.zeros((0, 0), dtype=np.int64)
            self.cx = self.cy = self.kx = self.ky = np.zeros(0)
            return
        tables = [succ]  # tables[k][c]: the node 2**k steps down the roadmap from c
        while 2 ** len(tables) <= lookahead:
            tables.append(tables[-1][tables[-1]])
        self.tables = np.ascontiguousarray(np.stack(tables), dtype=np.int64)

    @property
    def args(self) -> tuple[Any, ...]:
        """The guide's part of the kernels' arguments."""
        return (
            self.geodesic, self.lattice, self.dist, self.dtrue, self.tables, self.cx, self.cy, self.kx, self.ky, float(self.goal[0]), float(self.goal[1]),
            *self.geo.kernel_args,
        )

    def reaches(self, point: NDArray[np.float64]) -> bool:
        """Whether the roadmap has a finite value at a node that ``point`` sees."""
        if not self.lattice:
            return self.start_node >= 0
        args = self.geo.kernel_args
        return bool(np.isfinite(_own_node(float(point[0]), float(point[1]), self.dist, self.cx, self.cy, *args, *scratch(args[3], args[4]))[1]))

    def evaluate(
        self, x: NDArray[np.float64], anchor: NDArray[np.float64], anchor_node: int = -1, nodes: NDArray[np.int64] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_], NDArray[np.int64]]:
        """Distance to cover, carrot, whether the target is seen (geodesic only), and the carrot's node, per point.

        ``anchor_node`` and ``nodes`` (the points' own nodes) matter on the corner roadmap only.
        """
        x = np.ascontiguousarray(x, dtype=np.float64)
        own = np.full(len(x), anchor_node, dtype=np.int64) if nodes is None else np.ascontiguousarray(nodes, dtype=np.int64)
        return _evaluate(x, float(anchor[0]), float(anchor[1]), anchor_node, own, *self.args)


def _guide(
    geo: FastGeometry, start: NDArray[np.float64], goal: NDArray[np.float64], lookahead: int,
    roadmap: str = "cells", stop: Callable[[], bool] | None = None,
) -> _Guide | None:
    """The geodesic guide: on the bends of the Polyanya route (``route``, and ``auto`` on
    large maps), on the prepared visibility graph's corners (``corners``), else on the
    cell-centre field, or on the elementary-rectangle field where cell centres miss a gap
    (large clearance); None if none reaches the start."""
    if roadmap == "route" or (roadmap == "auto" and geo.geo.grid.size >= LARGE_CELLS):
        route = route_field(geo.geo, start, goal, None if stop is None else lambda: "stopped" if stop() else None)
        if route is not None:
            guide = _Guide(geo, goal, lookahead=min(lookahead, ROUTE_LOOKAHEAD), corners=route)
            guide.start_node = 0
            if np.isfinite(guide.evaluate(start[None], start, 0, np.array([0]))[0][0]):
                return guide
    graph = corner_graph(geo.geo, stop) if roadmap == "corners" else None
    if graph is not None:
        field, s_adj = corner_field(graph, goal, targets=start, factor=CORNER_REACH)
        assert s_adj is not None  # given targets, corner_field returns their corners
        guide = _Guide(geo, goal, lookahead=min(lookahead, CORNER_LOOKAHEAD), corners=field)
        # the start's node: the best of its tangent corners whose carrot point it sees
        best = np.inf
        for c in s_adj[np.argsort(field.dist[s_adj] + np.hypot(*(field.xy[s_adj] - start).T))][:8].tolist():
            d = float(guide.evaluate(start[None], start, c, np.array([c]))[0][0])
            if d < best:
                best, guide.start_node = d, c
        if guide.start_node >= 0:
            return guide
    g = (float(goal[0]), float(goal[1]))
    for make in (lambda: None, lambda: rect_graph(geo.geo)):
        guide = _Guide(geo, goal, distance_field(geo.geo, g, make()), lookahead)
        if guide.reaches(start):
            return guide
    return None


@nb.njit(cache=True, nogil=True, inline="always")
def _node_xy(c: int, lattice: bool, cx: Any, cy: Any) -> tuple[float, float]:
    """Coordinates of roadmap node ``c`` (flat lattice index, or corner number)."""
    if lattice:
        w = cx.shape[0]
        return cx[c % w], cy[c // w]
    return cx[c], cy[c]


@nb.njit(cache=True, nogil=True)
def _own_node(
    px: float, py: float, dist: Any, cx: Any, cy: Any, xs: Any, ys: Any, cov: Any, bx: Any, by: Any, tx: Any, ty: Any, ts: Any
) -> tuple[int, float]:
    """Of the four lattice nodes around a point, the visible one with least ``dist + |x - node|``.

    (The least one regardless of visibility if none is visible: a node behind a corner
    or a pinch point must not be taken for the particle's own.)
    """
    w, h = cx.shape[0], cy.shape[0]
    i0 = np.searchsorted(cx, px, side="right") - 1
    j0 = np.searchsorted(cy, py, side="right") - 1
    nodes = np.empty(4, dtype=np.int64)
    vals = np.empty(4)
    for m, (di, dj) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
        i = min(max(i0 + di, 0), w - 1)
        j = min(max(j0 + dj, 0), h - 1)
        nodes[m] = j * w + i
        vals[m] = dist[j * w + i] + np.hypot(px - cx[i], py - cy[j])
    order = np.argsort(vals, kind="mergesort")
    for k in order:
        if not np.isfinite(vals[k]):
            break
        c = nodes[k]
        if segment_free_one(px, py, cx[c % w], cy[c // w], xs, ys, cov, bx, by, tx, ty, ts):
            return c, vals[k]
    return nodes[order[0]], np.inf


@nb.njit(cache=True, nogil=True)
def _anchor_nodes(
    ax: float, ay: float, anode: int, geodesic: bool, lattice: bool, dist: Any, dtrue: Any, tables: Any, cx: Any, cy: Any,
    xs: Any, ys: Any, cov: Any, bx: Any, by: Any, tx: Any, ty: Any, ts: Any,
) -> Any:
    """gbest's node and the nodes 1, 2, 4, ... steps down from it (empty for the straight guide)."""
    if not geodesic or np.isnan(ax) or (not lattice and anode < 0):
        return np.empty(0, dtype=np.int64)
    nk = tables.shape[0]
    out = np.empty(1 + nk, dtype=np.int64)
    out[0] = _own_node(ax, ay, dist, cx, cy, xs, ys, cov, bx, by, tx, ty, ts)[0] if lattice else anode
    for k in range(nk):
        out[1 + k] = tables[k, out[0]]
    return out


@nb.njit(cache=True, nogil=True)
def _evaluate_one(
    px: float, py: float, hint: int, shared: Any, geodesic: bool, lattice: bool, dist: Any, dtrue: Any, tables: Any, cx: Any, cy: Any,
    kx: Any, ky: Any, gx: float, gy: float, xs: Any, ys: Any, cov: Any, bx: Any, by: Any, tx: Any, ty: Any, ts: Any,
) -> tuple[float, float, float, bool, int]:
    """One particle's distance to cover, carrot (x, y), whether it sees the target, and the carrot's node.

    ``hint``: the particle's own node on the corner roadmap (-1: none; unused on a lattice).
    Values and visibility are the nodes' (``cx``, ``cy``); the carrot is the node's carrot
    point (``kx``, ``ky``: on the corner roadmap just off the corner), or the node itself
    for a particle already at its carrot point. See :class:`_Guide`.
    """
    if not geodesic:
        return np.hypot(px - gx, py - gy), gx, gy, False, -1  # eqs. 13-14: straight for the target
    if segment_free_one(px, py, gx, gy, xs, ys, cov, bx, by, tx, ty, ts):
        return np.hypot(px - gx, py - gy), gx, gy, True, hint  # the roadmap is never shorter than the line
    nk = tables.shape[0]
    own = _own_node(px, py, dist, cx, cy, xs, ys, cov, bx, by, tx, ty, ts)[0] if lattice else hint
    n_own = 1 + nk if own >= 0 else 0
    nc = n_own + shared.shape[0]
    cand = np.empty(nc, dtype=np.int64)
    val = np.empty(nc)
    if own >= 0:
        cand[0] = own
        for k in range(nk):
            cand[1 + k] = tables[k, own]
    for k in range(shared.shape[0]):
        cand[n_own + k] = shared[k]
    for k in range(nc):
        c = cand[k]
        if lattice:
            qx, qy = _node_xy(c, lattice, cx, cy)
        else:
            qx, qy = kx[c], ky[c]
            _corner_value(c, dist, dtrue, tables[0], cx, cy, kx, ky, gx, gy, xs, ys, cov, bx, by, tx, ty, ts)
        val[k] = np.hypot(px - qx, py - qy) + dist[c]
    d = np.inf
    far = -1
    last = -1
    for k in np.argsort(val, kind="mergesort"):
        if not np.isfinite(val[k]) or (far >= 0 and val[k] > d + 1e-9 * (1.0 + d)):
            break
        c = cand[k]
        if c == last:
            continue
        last = c
        if lattice:
            qx, qy = _node_xy(c, lattice, cx, cy)
        else:
            qx, qy = kx[c], ky[c]
        if segment_free_one(px, py, qx, qy, xs, ys, cov, bx, by, tx, ty, ts):
            if far < 0:
                d = val[k]
            if far < 0 or dtrue[c] < dtrue[far]:
                far = c
    if far < 0:  # sees nothing: head for its own node
        if own < 0:
            return np.inf, px, py, False, own
        qx, qy = _carrot_xy(px, py, own, lattice, cx, cy, kx, ky)
        return np.inf, qx, qy, False, own
    qx, qy = _carrot_xy(px, py, far, lattice, cx, cy, kx, ky)
    return d, qx, qy, False, far


@nb.njit(cache=True, nogil=True)
def _corner_value(
    c: int, val: Any, dtrue: Any, succ: Any, cx: Any, cy: Any, kx: Any, ky: Any, gx: float, gy: float,
    xs: Any, ys: Any, cov: Any, bx: Any, by: Any, tx: Any, ty: Any, ts: Any,
) -> None:
    """Fill ``val[c]`` (NaN: not yet known): the length of a feasible route from corner c's carrot point to the goal.

    The route runs through carrot points: ``c' -> s'`` where that is free, else
    ``c' -> c -> s -> s'`` (always feasible: the carrot points lie in free rectangles at
    their corners, and ``c -> s`` is a graph edge); at a corner linked to the goal, ``c' ->
    goal`` or ``c' -> c -> goal``. Down the chain until a known value, then back up.
    """
    if not np.isnan(val[c]):
        return
    chain = [c]
    u = c
    while True:
        if not np.isfinite(dtrue[u]):
            break
        s = succ[u]
        if s == u or not np.isnan(val[s]):
            break
        chain.append(s)
        u = s
    for k in range(len(chain) - 1, -1, -1):
        u = chain[k]
        if not np.isfinite(dtrue[u]):
            val[u] = np.inf
            continue
        s = succ[u]
        if s == u:  # linked to the goal
            if segment_free_one(kx[u], ky[u], gx, gy, xs, ys, cov, bx, by, tx, ty, ts):
                val[u] = np.hypot(kx[u] - gx, ky[u] - gy)
            else:
                val[u] = np.hypot(kx[u] - cx[u], ky[u] - cy[u]) + dtrue[u]
        elif segment_free_one(kx[u], ky[u], kx[s], ky[s], xs, ys, cov, bx, by, tx, ty, ts):
            val[u] = np.hypot(kx[u] - kx[s], ky[u] - ky[s]) + val[s]
        else:
            val[u] = (
                np.hypot(kx[u] - cx[u], ky[u] - cy[u]) + np.hypot(cx[u] - cx[s], cy[u] - cy[s])
                + np.hypot(cx[s] - kx[s], cy[s] - ky[s]) + val[s]
            )


@nb.njit(cache=True, nogil=True, inline="always")
def _carrot_xy(px: float, py: float, c: int, lattice: bool, cx: Any, cy: Any, kx: Any, ky: Any) -> tuple[float, float]:
    """Where a particle at ``(px, py)`` heading for node ``c`` aims: its carrot point, or the node once there."""
    if lattice:
        return _node_xy(c, lattice, cx, cy)
    if max(abs(px - kx[c]), abs(py - ky[c])) <= 1e-3:
        return cx[c], cy[c]
    return kx[c], ky[c]


@nb.njit(cache=True, nogil=True)
def _evaluate(
    x: Any, ax: float, ay: float, anode: int, own: Any, geodesic: bool, lattice: bool, dist: Any, dtrue: Any, tables: Any, cx: Any, cy: Any,
    kx: Any, ky: Any, gx: float, gy: float, xs: Any, ys: Any, cov: Any, bx: Any, by: Any,
) -> tuple[Any, Any, Any, Any]:
    """:func:`_evaluate_one` for each point, with the anchor (gbest) at ``(ax, ay)`` (node ``anode``)."""
    tx, ty, ts = scratch(bx, by)
    shared = _anchor_nodes(ax, ay, anode, geodesic, lattice, dist, dtrue, tables, cx, cy, xs, ys, cov, bx, by, tx, ty, ts)
    n = x.shape[0]
    d = np.empty(n)
    carrot = np.empty((n, 2))
    sees = np.zeros(n, dtype=np.bool_)
    node = np.empty(n, dtype=np.int64)
    for i in range(n):
        d[i], carrot[i, 0], carrot[i, 1], sees[i], node[i] = _evaluate_one(
            x[i, 0], x[i, 1], own[i], shared, geodesic, lattice, dist, dtrue, tables, cx, cy, kx, ky, gx, gy, xs, ys, cov, bx, by, tx, ty, ts
        )
    return d, carrot, sees, node


# --------------------------------------------------------------------------- one iteration

MOVE_EQS, MOVE_FIRST_PAPER, MOVE_FIRST_ENHANCED = 0, 1, 2


@nb.njit(cache=True, nogil=True)
def _iteration(
    x: Any, v: Any, pbest: Any, pbest_cost: Any, carrot: Any, nodes: Any, gbest: Any, gbest_node: int, gbest_cost: float,
    gbest_togo: float, mode: int, r1: Any, r2: Any, r: Any, w: float, c1: float, c2: float, wd: float, wt: float, particle_speed: bool,
    vmax: Any, no_detour: bool,
    geodesic: bool, lattice: bool, dist: Any, dtrue: Any, tables: Any, cx: Any, cy: Any, kx: Any, ky: Any, gx: float, gy: float,
    xs: Any, ys: Any, cov: Any, bx: Any, by: Any,
) -> tuple[int, float, bool, float]:
    """Move, relocate, score every particle and update pbest (in place); pick the new gbest.

    Returns the new gbest's index (-1 if none), its distance to cover, whether it sees the
    target, and its speed. ``r1``, ``r2``, ``r`` have one column (one draw per particle)
    or two (per particle and axis). ``nodes``: each particle's carrot node (updated in place).
    """
    tx, ty, ts = scratch(bx, by)
    shared = _anchor_nodes(gbest[0], gbest[1], gbest_node, geodesic, lattice, dist, dtrue, tables, cx, cy, xs, ys, cov, bx, by, tx, ty, ts)
    n = x.shape[0]
    per_axis = r1.shape[1] == 2
    cost = np.empty(n)
    d = np.empty(n)
    sees = np.zeros(n, dtype=np.bool_)
    speed = np.ones(n)
    target = np.empty(2)
    for i in range(n):
        for a in range(2):
            ra = a if per_axis else 0
            if mode == MOVE_EQS:
                va = w * v[i, a] + c1 * r1[i, ra] * (pbest[i, a] - x[i, a]) + c2 * r2[i, ra] * (gbest[a] - x[i, a])  # eqs. 9-10
                v[i, a] = min(max(va, -vmax[a]), vmax[a])
                target[a] = x[i, a] + v[i, a] + r[i, ra] * (carrot[i, a] - x[i, a])  # eqs. 11-12, Error = target - x
            elif mode == MOVE_FIRST_PAPER:
                target[a] = x[i, a] + v[i, a]  # section 4.2: the first positions, random within the bounds
            else:
                target[a] = x[i, a] + v[i, a] + r[i, ra] * (carrot[i, a] - x[i, a])
        # section 4.5: an infeasible move is relocated outside the obstacle
        nx, ny = relocate_one(x[i, 0], x[i, 1], target[0], target[1], True, xs, ys, cov, bx, by, tx, ty, ts)
        if particle_speed:
            speed[i] = max(np.hypot(nx - x[i, 0], ny - x[i, 1]), V_FLOOR)
        x[i, 0], x[i, 1] = nx, ny
        d[i], carrot[i, 0], carrot[i, 1], sees[i], nodes[i] = _evaluate_one(
            nx, ny, nodes[i], shared, geodesic, lattice, dist, dtrue, tables, cx, cy, kx, ky, gx, gy, xs, ys, cov, bx, by, tx, ty, ts
        )
        cost[i] = wd * d[i] + wt * d[i] / speed[i]  # eq. 6 as a cost (p_fitness = 1 / cost); t = d / v, eq. 8
        if cost[i] < pbest_cost[i]:
            pbest[i, 0], pbest[i, 1] = nx, ny
            pbest_cost[i] = cost[i]
    # gbest: the best particle that improves on it, moved, (enhanced) is no detour, and is linked to it
    for i in np.argsort(cost, kind="mergesort"):
        if not cost[i] < gbest_cost:
            break
        if max(abs(x[i, 0] - gbest[0]), abs(x[i, 1] - gbest[1])) <= MIN_STEP:
            continue
        if no_detour:
            step = np.hypot(x[i, 0] - gbest[0], x[i, 1] - gbest[1])
            if step + d[i] > gbest_togo * (1 + 1e-12) + DETOUR_SLACK * step:
                continue
        if segment_free_one(gbest[0], gbest[1], x[i, 0], x[i, 1], xs, ys, cov, bx, by, tx, ty, ts):
            seen = sees[i] if geodesic else segment_free_one(x[i, 0], x[i, 1], gx, gy, xs, ys, cov, bx, by, tx, ty, ts)
            return i, d[i], seen, speed[i]
    return -1, np.inf, False, 1.0


# --------------------------------------------------------------------------- solver


def solve(problem: Problem, params: Params, ctx: SearchContext) -> SolverOutput:
    """Run MPSO* (``ctx.variant`` ``"paper"`` or ``"enhanced"``): the gbest path, or None.

    A swarm guided on the corner roadmap that stalls gets a second run on the cell field
    (the corner roadmap's carrot points can leave a narrow S-bend unseen).
    """
    out, corners = _solve(problem, params, ctx)
    if corners and out.path is None and out.stopped is None:
        out, _ = _solve(problem, replace(params, roadmap="cells"), ctx)
    return out


def _solve(problem: Problem, params: Params, ctx: SearchContext) -> tuple[SolverOutput, bool]:
    """One swarm run, and whether it was guided on the corner roadmap."""
    geo = as_fast(problem.geometry)
    rng = ctx.rng
    start = np.array(problem.start, dtype=float)
    goal = np.array(problem.goal, dtype=float)
    enhanced = ctx.variant != "paper"
    n = params.particles
    per_axis = 1 if enhanced else 2  # columns of r1, r2, r: per particle, or per particle and axis
    corners = False

    if geo.segments_free(start[None], goal[None])[0]:  # gbest = start already sees the target
        straight = np.array([start, goal])
        ctx.end_iteration(path_length(straight), n)
        return SolverOutput(straight), corners

    guide = _Guide(geo, goal)
    message = None
    if enhanced:
        geodesic = _guide(geo, start, goal, params.lookahead, params.roadmap, build_stop(ctx))
        if geodesic is not None:
            guide = geodesic
            corners = not guide.lattice
        else:  # no route at all (only without the closed-environment pre-check)
            message = "no distance field reaches the start; straight-line guidance used"

    lo = np.array([geo.bounds[0], geo.bounds[2]])
    hi = np.array([geo.bounds[1], geo.bounds[3]])
    vmax = hi - lo
    x = np.repeat(start[None], n, axis=0)
    pbest = x.copy()
    pbest_cost = np.full(n, np.inf)
    gbest = start.copy()
    gbest_cost = np.inf
    gbest_node = guide.start_node  # gbest's node on the corner roadmap (-1 elsewhere)
    d0, carrot0, _, node0 = guide.evaluate(start[None], start, gbest_node)
    gbest_togo = float(d0[0])  # route estimate from gbest (the no-detour reference)
    gbest_node = int(node0[0])
    carrot = np.repeat(carrot0, n, axis=0)
    nodes = np.full(n, gbest_node, dtype=np.int64)
    path = [start]
    stall = 0
    no_detour = enhanced and guide.geodesic

    for it in range(params.iterations):
        reason = ctx.stop_reason()
        if reason is not None:
            return SolverOutput(None, stopped=reason, message=message), corners
        if it == 0 and not enhanced:
            mode = MOVE_FIRST_PAPER
            v = rng.uniform(lo - start, hi - start, size=(n, 2))  # section 4.2: random within the bounds
            r1 = r2 = r = np.zeros((n, per_axis))
        elif it == 0:
            mode = MOVE_FIRST_ENHANCED  # enhanced: a local first move, with the error term
            v = rng.uniform(-1.0, 1.0, size=(n, 2))
            r1 = r2 = np.zeros((n, 1))
            r = params.r_max * rng.random((n, 1))
        else:
            mode = MOVE_EQS
            r1 = rng.random((n, per_axis))
            r2 = rng.random((n, per_axis))
            r = params.r_max * rng.random((n, per_axis))
        j, d_j, seen, speed_j = _iteration(
            x, v, pbest, pbest_cost, carrot, nodes, gbest, gbest_node, gbest_cost, gbest_togo,
            mode, r1, r2, r, params.w, params.c1, params.c2, params.wd, params.wt, params.speed == "particle",
            vmax, no_detour, *guide.args,
        )
        ctx.count(n)
        if j >= 0:
            gbest = x[j].copy()
            gbest_node = int(nodes[j])
            gbest_togo = d_j
            gbest_cost = params.wd * d_j + params.wt * d_j / speed_j
            path.append(gbest)
            stall = 0
            if seen:
                path.append(goal)
                return _finish(geo, np.array(path), params, ctx, enhanced, message, corners), corners
            if guide.geodesic:
                # Re-estimate gbest as the next candidates will be estimated (its own node's
                # points shared), so the no-detour test compares like with like.
                d_g, _, _, node_g = guide.evaluate(gbest[None], gbest, gbest_node)
                gbest_togo, gbest_node = float(d_g[0]), int(node_g[0])
                gbest_cost = params.wd * gbest_togo + params.wt * gbest_togo / speed_j
        else:
            stall += 1
            if stall >= params.patience:
                ctx.end_iteration(None, n)
                return SolverOutput(None, message=f"no new gbest in {params.patience} iterations: the swarm cannot progress"), corners
            if enhanced and stall % REGROUP_EVERY == 0:  # regroup the swarm on gbest
                x = np.repeat(gbest[None], n, axis=0)
                v = np.zeros((n, 2))
                pbest = x.copy()
                pbest_cost = np.full(n, gbest_cost)
                _, carrot_g, _, node_g = guide.evaluate(gbest[None], gbest, gbest_node)
                carrot = np.repeat(carrot_g, n, axis=0)
                nodes = np.full(n, int(node_g[0]), dtype=np.int64)
        ctx.end_iteration(None, n)
    return SolverOutput(None, message=f"iteration limit {params.iterations} reached before the target"), corners


def _finish(
    geo: FastGeometry, path: NDArray[np.float64], params: Params, ctx: SearchContext, enhanced: bool, message: str | None,
    corners: bool = False,
) -> SolverOutput:
    """Close the iteration that reached the target; the enhanced variant refines the path."""
    if len(path) > 2 and np.abs(path[-1] - path[-2]).max() <= MIN_STEP and geo.segments_free(path[-3:-2], path[-1:])[0]:
        path = np.delete(path, -2, axis=0)  # the last gbest sat on the target
    # The arriving iteration records the swarm's own path; a refinement that shortens it
    # becomes its own, last step of the history (planners.api closes the history).
    ctx.end_iteration(path_length(path), params.particles)
    if enhanced and params.refine:
        reason = ctx.stop_reason()
        if reason in (StopReason.DEADLINE, StopReason.CANCELLED):
            return SolverOutput(path, stopped=reason, message=message)
        # A corner-guided path already follows the optimum's corners: taut first, then short
        # jumps only (long chords cost much there).
        path = refine_checked(geo.geo, path, taut_first=corners, window=CORNER_WINDOW if corners else 0)
    return SolverOutput(path, message=message)
