"""Geodesic distances over the map's prepared visibility graph, for the enhanced MGA* and MPSO*.

Why. The enhanced variants steer by geodesic distance. A whole-map distance field
(:mod:`planners.metaheuristics.fields`) costs a Dijkstra over every free cell centre per query, which on
a 1024² map is most of a plan. The prepared tangent visibility graph
(:mod:`planners.anyangle.visgraph`) has a few thousand corners instead of a million cells, and its
distances are exact any-angle ones, not octile.

What. :func:`corner_field` runs a Dijkstra from one point (start or goal) over the
graph: the sources are the corners the point sees and is tangent at
(:meth:`VisGraph.endpoint_corners`), each at its straight distance. ``dist[c]`` is then
the length of the shortest route from ``c`` to the point whose first edge is tangent at
``c``; that is at least the geodesic distance, and equal to it at every corner of a
shortest path from anywhere (a shortest path bends at corners, tangent on both sides).
So for a free point ``x`` the minimum of ``|x - c| + dist[c]`` over the corners ``c``
that ``x`` sees is its exact geodesic distance (or ``|x - p|`` when it sees the point).
``succ[c]`` is the next corner toward the point (``c`` itself at a source).

With the other endpoint given (``targets``) the search is an A* toward it, and it stops
once ``dist[c] + |c - target|`` exceeds ``factor`` times the target's distance: corners
outside that ellipse are left at ``inf`` (their distances are exact where finite: the
heuristic is consistent); no guide or via node needs them.

:func:`corner_graph` gives the graph to a query that asks for it by name
(``roadmap="corners"``). By default the guidance on large maps comes from the prepared
Polyanya mesh instead, which builds far faster than the graph (``docs/algorithms.md``, ``exact``):
MPSO*'s from the bends of the shortest route (:func:`route_field`), MGA*'s from the mesh's
corners (:func:`planners.anyangle.polyanya.corner_distances`, the same ellipse-bounded distances
as :func:`corner_field`'s).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import NDArray

from ..anyangle import polyanya, visgraph
from ..anyangle.visibility import GridArrays
from ..context import SearchContext
from ..geometry import Geometry
from ..support.heap import lazy_pop, lazy_push

__all__ = [
    "APPROACH", "CARROT_OFFSET", "LARGE_CELLS", "MODES", "CornerField", "RouteField", "build_stop", "corner_field", "corner_graph", "offset_points",
    "route_field",
]

MODES: tuple[str, ...] = ("auto", "cells", "corners", "mesh")
"""MGA*'s ``roadmap`` parameter: who decides (``mesh`` on large maps), the cell field, the visibility graph's
corners, or the corners of the prepared Polyanya mesh."""

LARGE_CELLS = 256 * 256
"""``auto`` guides by the prepared Polyanya mesh on maps with at least this many cells (below: the cell field)."""


def corner_graph(geo: Geometry, stop: Callable[[], bool] | None = None) -> visgraph.VisGraph | None:
    """The prepared visibility graph (built now if missing, like ``exact`` once did), or None (use the cell field).

    For ``roadmap="corners"``, asked for by name: a graph over the cache bound, or a build
    cut short by ``stop``, falls back to the cell field.
    """
    try:
        return visgraph.prepared(geo, stop)
    except (visgraph.TooLarge, visgraph.BuildStopped):
        return None


CARROT_OFFSET = 0.5
"""How far (per axis, at most half the elementary rectangle) a carrot sits off its corner.

A point exactly on a corner sees only a half-plane past the corner's tangent lines: a
swarm aiming at the corner itself piles up on the obstacle boundary, where rounding
decides what it sees. Just off the corner, into the free quadrant opposite the covered
one, a point sees both ways around it."""


APPROACH = CARROT_OFFSET * math.sqrt(2)
"""How far before and after each bend :func:`route_field` puts its approach and departure nodes, along the
route (at most half the segment)."""


def offset_points(a: GridArrays, reach: float = CARROT_OFFSET) -> NDArray[np.float64]:
    """Each corner moved by up to ``reach`` per axis into the free quadrant opposite its covered one.

    The move stays inside that quadrant's elementary rectangle (at most half its side), so
    the point is free.
    """
    return _offsets(a.q0, a.ci, a.cj, a.xs, a.ys, a.cx, a.cy, reach)


def _offsets(
    q0: NDArray[np.integer], ci: NDArray[np.integer], cj: NDArray[np.integer], xs: NDArray[np.float64], ys: NDArray[np.float64],
    cx: NDArray[np.float64], cy: NDArray[np.float64], reach: float,
) -> NDArray[np.float64]:
    """:func:`offset_points` on plain arrays: covered quadrant, line indices and coordinates per corner."""
    q = np.asarray(q0).astype(np.int64)
    sx = np.where((q == 0) | (q == 3), 1.0, -1.0)  # covered quadrant (+,+) 0, (-,+) 1, (-,-) 2, (+,-) 3
    sy = np.where(q <= 1, 1.0, -1.0)
    nx, ny = len(xs), len(ys)
    # the free opposite rectangle spans from the corner's line to the next line in direction -s
    ix = np.clip(np.asarray(ci) - sx.astype(np.int64), 0, nx - 1)
    jy = np.clip(np.asarray(cj) - sy.astype(np.int64), 0, ny - 1)
    gx = np.abs(xs[ix] - cx)
    gy = np.abs(ys[jy] - cy)
    gx = np.where(gx > 0, gx, 2 * reach)
    gy = np.where(gy > 0, gy, 2 * reach)
    return np.column_stack([cx - sx * np.minimum(reach, gx / 2), cy - sy * np.minimum(reach, gy / 2)])


def build_stop(ctx: SearchContext) -> Callable[[], bool]:
    """A build may use half of the time left (the rest is for the search), as ``exact`` does."""
    left = ctx.time_left()
    reserve = left / 2 if math.isfinite(left) else -math.inf
    return lambda: ctx.stop_reason() is not None or ctx.time_left() < reserve


@dataclass
class CornerField:
    """Distances from every corner of ``graph`` to ``point`` (see the module docstring)."""

    graph: visgraph.VisGraph
    point: NDArray[np.float64]
    dist: NDArray[np.float64]
    """(n,) route length from each corner to the point (inf: not reached or cut off)."""
    succ: NDArray[np.int64]
    """(n,) next corner toward the point (itself at a corner that is linked to the point)."""
    sources: NDArray[np.int64]
    """The corners linked to the point (tangent there and seen from it)."""

    @property
    def cx(self) -> NDArray[np.float64]:
        return self.graph.arrays.cx

    @property
    def cy(self) -> NDArray[np.float64]:
        return self.graph.arrays.cy

    @property
    def xy(self) -> NDArray[np.float64]:
        """(n, 2) corner coordinates."""
        return np.column_stack([self.cx, self.cy])

    def offset_points(self, reach: float = CARROT_OFFSET) -> NDArray[np.float64]:
        """(n, 2) points just off each corner into its free opposite quadrant (see :data:`CARROT_OFFSET`)."""
        return offset_points(self.graph.arrays, reach)

    def at(self, corners: NDArray[np.int64], p: NDArray[np.float64]) -> tuple[float, int]:
        """Least ``|p - c| + dist[c]`` over ``corners`` (all seen from ``p``) and its corner (-1 if none)."""
        if len(corners) == 0:
            return math.inf, -1
        a = self.graph.arrays
        val = np.hypot(a.cx[corners] - p[0], a.cy[corners] - p[1]) + self.dist[corners]
        k = int(np.argmin(val))
        return float(val[k]), int(corners[k]) if np.isfinite(val[k]) else -1


@dataclass
class RouteField:
    """The bends of one shortest route to ``point``, in order, as a roadmap (see :func:`route_field`).

    Same fields as :class:`CornerField` where :class:`planners.metaheuristics.mpso` reads them. Around the
    route's ``k``-th bend, node ``3k`` is its approach point (on the route, :data:`APPROACH`
    short of it), node ``3k + 1`` the bend itself, node ``3k + 2`` its departure point (on
    the route, ``APPROACH`` past it); ``succ[i] = i + 1`` (the last node is linked to the
    point); ``dist[i]`` is the route's length from node ``i`` on: exact geodesic distances.
    """

    point: NDArray[np.float64]
    cx: NDArray[np.float64]
    cy: NDArray[np.float64]
    dist: NDArray[np.float64]
    succ: NDArray[np.int64]
    carrots: NDArray[np.float64]
    """(n, 2) where a particle aims for each node: an approach or departure point itself; a
    point just off a bend into its free opposite quadrant (see :data:`CARROT_OFFSET`)."""

    def offset_points(self, reach: float = CARROT_OFFSET) -> NDArray[np.float64]:
        return self.carrots


def route_field(
    geo: Geometry, start: NDArray[np.float64], goal: NDArray[np.float64], stop: Callable[[], str | None] | None = None,
) -> RouteField | None:
    """The shortest route from ``start`` to ``goal`` on the map's prepared Polyanya mesh, as a roadmap to ``goal``.

    Why. A corner field (:func:`corner_field`) needs the prepared visibility graph, slow to
    build on a large map, and a sweep per endpoint per query; the mesh builds far faster
    and one query gives the exact route. Every corner of that
    route is a node whose distance is exact, and the route is the one a swarm guided by
    the whole field would be pulled onto. None: no route with a bend (the caller checks
    straight visibility first), or ``stop`` ended the search.

    The approach and departure points around each bend are there for doors: where the
    route crosses a one-cell door diagonally, the point off its far corner is seen only
    through the door, and a swarm aimed at it from the near side piles up against the
    wall. Both points lie on the route, in the door when the bend is a door's corner: the
    approach point is seen from the near side and sees the far carrot, the departure point
    leads out of a door the bend stands in (on ``8room_000`` the swarm stalled on 16 of 24
    sampled lines with bends alone, on 4 with approach points, on none with both).
    """
    mesh = polyanya.prepare(geo)
    route = polyanya.shortest_path(mesh, start, goal, stop=stop)
    if route.path is None or len(route.path) < 3:
        return None
    bends = np.ascontiguousarray(route.path[1:-1])
    bx, by = bends[:, 0], bends[:, 1]
    seg = np.hypot(*np.diff(route.path[1:], axis=0).T)  # bend k to bend k + 1 (the last: to the goal)
    dist = np.cumsum(seg[::-1])[::-1]
    ci = np.clip(np.searchsorted(mesh.xs, bx), 0, len(mesh.xs) - 1)
    cj = np.clip(np.searchsorted(mesh.ys, by), 0, len(mesh.ys) - 1)
    quad = _covered_quadrant(mesh.covered, ci, cj)
    carrots = _offsets(quad, ci, cj, mesh.xs, mesh.ys, bx, by, CARROT_OFFSET)
    odd = quad < 0  # not a convex corner of the obstacles (cannot happen on a taut route): aim at the bend itself
    carrots[odd] = bends[odd]
    # around each bend, on the route: its approach point APPROACH short of it, its departure point APPROACH past it
    back, approach = _along(bends, route.path[:-2])
    ahead, departure = _along(bends, route.path[2:])
    n = 3 * len(bends)
    xy = np.empty((n, 2))
    xy[0::3], xy[1::3], xy[2::3] = approach, bends, departure
    aims = np.empty((n, 2))
    aims[0::3], aims[1::3], aims[2::3] = approach, carrots, departure
    d = np.empty(n)
    d[0::3], d[1::3], d[2::3] = dist + back, dist, dist - ahead
    succ = np.minimum(np.arange(n, dtype=np.int64) + 1, n - 1)
    return RouteField(
        np.asarray(goal, dtype=np.float64).reshape(2), np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1]), d, succ, aims
    )


def _along(bends: NDArray[np.float64], toward: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per bend, the distance (``APPROACH``, at most half the segment) and the point that far along the route toward ``toward``."""
    step = toward - bends
    length = np.hypot(*step.T)
    far = np.minimum(APPROACH, length / 2)
    return far, bends + step * (far / np.where(length > 0, length, 1.0))[:, None]


def _covered_quadrant(covered: NDArray[np.bool_], ci: NDArray[np.int64], cj: NDArray[np.int64]) -> NDArray[np.int64]:
    """Per crossing of lines ``(ci, cj)``: the quadrant (0 NE, 1 NW, 2 SW, 3 SE) of its one covered rectangle, or -1.

    ``covered`` is :attr:`Geometry.covered`: padded by one rectangle of outside all round,
    so the rectangle NE of crossing ``(i, j)`` is ``covered[j + 1, i + 1]``.
    """
    quads = np.stack([covered[cj + 1, ci + 1], covered[cj + 1, ci], covered[cj, ci], covered[cj, ci + 1]])
    return np.where(quads.sum(axis=0) == 1, np.argmax(quads, axis=0), -1)


def corner_field(
    graph: visgraph.VisGraph,
    point: NDArray[np.float64],
    targets: NDArray[np.float64] | None = None,
    factor: float = math.inf,
    sources: NDArray[np.int64] | None = None,
    target_sources: NDArray[np.int64] | None = None,
) -> tuple[CornerField, NDArray[np.int64] | None]:
    """A* from ``point`` toward ``targets`` over ``graph``, stopped past ``factor`` x the target's distance.

    ``targets`` is another free point (the other endpoint): its tangent corners are found
    and returned too, and once they are all settled the search goes on only while
    ``dist[c] + |c - targets|`` is within ``factor`` times the target's distance (an
    ellipse around the route; corners outside it keep ``inf``). ``sources`` /
    ``target_sources``: the two points' tangent corners if the caller has them already.
    """
    a = graph.arrays
    p = np.asarray(point, dtype=np.float64).reshape(2)
    src = graph.endpoint_corners(p) if sources is None else sources
    src_d = np.hypot(a.cx[src] - p[0], a.cy[src] - p[1])
    t_adj = None
    if targets is not None:
        t = np.asarray(targets, dtype=np.float64).reshape(2)
        t_adj = graph.endpoint_corners(t) if target_sources is None else target_sources
        t_off = np.hypot(a.cx[t_adj] - t[0], a.cy[t_adj] - t[1])
    else:
        t_adj = None
        t_off = np.zeros(0)
    dist, succ = _dijkstra(
        graph.off, graph.nbr, a.cx, a.cy, np.asarray(src, dtype=np.int64), src_d,
        np.zeros(0, dtype=np.int64) if t_adj is None else np.asarray(t_adj, dtype=np.int64), t_off, float(factor),
        np.nan if targets is None else float(t[0]), np.nan if targets is None else float(t[1]),
    )
    return CornerField(graph, p, dist, succ, np.asarray(src, dtype=np.int64)), t_adj


@nb.njit(cache=True, nogil=True)
def _dijkstra(off, nbr, cx, cy, src, src_d, tgt, tgt_off, factor, hx, hy):
    """Multi-source A* over the CSR graph (edge length = corner distance), lazy heap (:func:`planners.support.heap.lazy_push`).

    The key is ``dist + |v - (hx, hy)|`` (consistent, so settled distances are exact;
    ``hx = nan``: plain Dijkstra). Returns (dist, succ). Stops when the popped key exceeds
    ``factor * min(dist[t] + tgt_off)`` once every target is settled (no targets: runs to
    the end): what is left is the corners ``c`` with ``dist[c] + |c - h|`` within the bound,
    an ellipse around the route when ``h`` is the target point.
    """
    use_h = not np.isnan(hx)
    n = cx.shape[0]
    dist = np.full(n, np.inf)
    succ = np.arange(n)
    done = np.zeros(n, dtype=np.uint8)
    cap = nbr.shape[0] + src.shape[0] + 1
    hf, hh, hn = np.empty(cap), np.zeros(cap), np.empty(cap, dtype=np.int64)
    size = 0
    for s in range(src.shape[0]):
        u = src[s]
        if src_d[s] < dist[u]:
            dist[u] = src_d[s]
            size = lazy_push(hf, hh, hn, size, u, src_d[s] + (math.hypot(cx[u] - hx, cy[u] - hy) if use_h else 0.0), 0.0)
    tmark = np.zeros(n, dtype=np.uint8)
    left = 0
    for k in range(tgt.shape[0]):
        if tmark[tgt[k]] == 0:
            tmark[tgt[k]] = 1
            left += 1
    bound = np.inf
    if tgt.shape[0] == 0:
        left = -1
    while size > 0:
        u, key, size = lazy_pop(hf, hh, hn, size)
        if done[u]:
            continue
        if key > bound:
            break
        d = dist[u]
        done[u] = 1
        if left > 0 and tmark[u]:
            left -= 1
            if left == 0:
                best = np.inf
                for k in range(tgt.shape[0]):
                    best = min(best, dist[tgt[k]] + tgt_off[k])
                bound = best * factor
        ux, uy = cx[u], cy[u]
        for k in range(off[u], off[u + 1]):
            v = nbr[k]
            if done[v]:
                continue
            nd = d + math.hypot(cx[v] - ux, cy[v] - uy)
            if nd < dist[v]:
                dist[v] = nd
                succ[v] = u
                size = lazy_push(hf, hh, hn, size, v, nd + (math.hypot(cx[v] - hx, cy[v] - hy) if use_h else 0.0), 0.0)
    # corners cut off past the bound keep inf (and themselves as successor)
    for u in range(n):
        if not done[u]:
            dist[u] = np.inf
            succ[u] = u
    return dist, succ
