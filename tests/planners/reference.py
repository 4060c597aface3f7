"""A deliberately simple, independent answer key for docs/design.md §1 (tests only).

Nothing here imports ``planners``: feasibility is decided from the grid by brute
force, so tests can check the library's geometry and planners against it.

Model (docs/design.md §1). Blocked cell ``(x, y)`` with clearance ``d`` is the closed
square ``[x-½-d, x+½+d] × [y-½-d, y+½+d]``; the map's outside is four more closed
"slabs" beyond the shrunk bounds ``[-½+d, W-½-d] × [-½+d, H-½-d]``. Around a point
P the lines ``x = Px`` and ``y = Py`` split a small neighbourhood into four open
quadrants. A closed square covers P's north-east quadrant iff
``x0 <= Px < x1`` and ``y0 <= Py < y1`` (likewise for the others), where each
coordinate of P is first snapped onto an edge within ``TOL``. Then

* P lies in the interior of the union iff all four quadrants are covered;
* P is a pinch point iff exactly two diagonally opposite quadrants are covered;
* P is feasible otherwise (touching a boundary, a concave or a convex corner).

A segment is feasible iff all its points are. Along a segment the snapped quadrant
pattern can change only where a coordinate crosses an edge or an edge ``± TOL``; the
segment is checked at all those parameters and at the midpoints between them.

The shortest feasible path bends only at convex corners of the union (exactly one
quadrant covered), and every such corner is a corner of some dilated square, so
:func:`reference_shortest_length` runs Dijkstra on the all-pairs visibility graph of
start, goal and those corners. It is quadratic in the number of corners: use it on
small maps (up to about 10 x 10). :func:`reference_path_feasible` looks only at the
cells near each point and is fine on large maps.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["TOL", "reference_convex_corners", "reference_path_feasible", "reference_point_feasible", "reference_segment_feasible", "reference_shortest_length"]

TOL = 1e-7
"""docs/design.md §1: coordinates closer than this are equal."""

_BIG = 1e9


class _Map:
    """A grid with clearance: blocked cells, bounds, and the quadrant test."""

    def __init__(self, grid: ArrayLike, clearance: float) -> None:
        self.grid = np.asarray(grid, dtype=bool)
        self.h, self.w = self.grid.shape
        self.d = float(clearance)
        d = self.d
        self.x_lo, self.x_hi = -0.5 + d, self.w - 0.5 - d
        self.y_lo, self.y_hi = -0.5 + d, self.h - 0.5 - d
        self.reach = math.ceil(d) + 2  # cells farther (in rounded index) cannot touch a point
        self.slabs = np.array(
            [
                [self.x_lo - _BIG, self.x_lo, self.y_lo - _BIG, self.y_hi + _BIG],
                [self.x_hi, self.x_hi + _BIG, self.y_lo - _BIG, self.y_hi + _BIG],
                [self.x_lo - _BIG, self.x_hi + _BIG, self.y_lo - _BIG, self.y_lo],
                [self.x_lo - _BIG, self.x_hi + _BIG, self.y_hi, self.y_hi + _BIG],
            ]
        )

    def squares_near(self, px: NDArray[np.float64], py: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, K, 4) boxes [x0, x1, y0, y1] that may touch each point (NaN where none)."""
        r = self.reach
        off = np.arange(-r, r + 1)
        cx = np.rint(px)[:, None, None] + off[None, None, :]
        cy = np.rint(py)[:, None, None] + off[None, :, None]
        cx, cy = np.broadcast_arrays(cx, cy)
        cx = cx.reshape(len(px), -1)
        cy = cy.reshape(len(px), -1)
        inside = (cx >= 0) & (cx < self.w) & (cy >= 0) & (cy < self.h)
        blocked = np.zeros(cx.shape, dtype=bool)
        blocked[inside] = self.grid[cy[inside].astype(int), cx[inside].astype(int)]
        e = 0.5 + self.d
        boxes = np.stack([cx - e, cx + e, cy - e, cy + e], axis=-1)
        boxes[~blocked] = np.nan  # comparisons with NaN are False: such a box covers nothing
        slabs = np.broadcast_to(self.slabs, (len(px), 4, 4))
        return np.concatenate([boxes, slabs], axis=1)

    def quadrants(self, pts: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(N, 4) covered flags for the quadrants NE, NW, SW, SE ("N" = larger y)."""
        px, py = pts[:, 0], pts[:, 1]
        b = self.squares_near(px, py)
        x0, x1, y0, y1 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
        X, Y = px[:, None], py[:, None]
        with np.errstate(invalid="ignore"):
            right = (x0 - TOL <= X) & (X < x1 - TOL)
            left = (x0 + TOL < X) & (X <= x1 + TOL)
            up = (y0 - TOL <= Y) & (Y < y1 - TOL)
            down = (y0 + TOL < Y) & (Y <= y1 + TOL)
        return np.stack([(right & up).any(1), (left & up).any(1), (left & down).any(1), (right & down).any(1)], axis=1)

    def feasible(self, pts: NDArray[np.float64]) -> NDArray[np.bool_]:
        q = self.quadrants(pts)
        interior = q.all(axis=1)
        pinch = (q[:, 0] & q[:, 2] & ~q[:, 1] & ~q[:, 3]) | (q[:, 1] & q[:, 3] & ~q[:, 0] & ~q[:, 2])
        return ~(interior | pinch)

    def edge_values(self, lo: float, hi: float) -> NDArray[np.float64]:
        """Every coordinate in [lo, hi] where the snapped quadrant pattern may change."""
        e = 0.5 + self.d
        m = np.arange(math.floor(lo) - self.reach - 1, math.ceil(hi) + self.reach + 2, dtype=float)
        lines = np.concatenate([m - e, m + e, [self.x_lo, self.x_hi, self.y_lo, self.y_hi]])
        vals = np.concatenate([lines - TOL, lines, lines + TOL])
        return vals[(vals > lo) & (vals < hi)]

    def segment_feasible(self, p: NDArray[np.float64], q: NDArray[np.float64]) -> bool:
        ts = [np.array([0.0, 1.0])]
        for axis in (0, 1):
            a, b = p[axis], q[axis]
            if a != b:
                v = self.edge_values(min(a, b), max(a, b))
                ts.append((v - a) / (b - a))
        t = np.unique(np.concatenate(ts))
        t = np.concatenate([t, (t[1:] + t[:-1]) / 2])
        pts = p[None, :] + t[:, None] * (q - p)[None, :]
        return bool(self.feasible(pts).all())


def _as_points(path: ArrayLike) -> NDArray[np.float64]:
    pts = np.asarray(path, dtype=float).reshape(-1, 2)
    if not np.isfinite(pts).all():
        raise ValueError("path contains non-finite coordinates")
    return pts


def reference_point_feasible(grid: ArrayLike, points: ArrayLike, clearance: float = 0.0) -> NDArray[np.bool_]:
    """Feasibility of each ``(x, y)`` point (``grid[y][x]`` truthy = blocked)."""
    return _Map(grid, clearance).feasible(_as_points(points))


def reference_segment_feasible(grid: ArrayLike, p: Sequence[float], q: Sequence[float], clearance: float = 0.0) -> bool:
    """True iff every point of the segment p-q is feasible."""
    return _Map(grid, clearance).segment_feasible(np.asarray(p, dtype=float), np.asarray(q, dtype=float))


def reference_path_feasible(grid: ArrayLike, path: ArrayLike, clearance: float = 0.0) -> bool:
    """True iff the polyline ``path`` ((n, 2) points) is feasible under docs/design.md §1.

    Rules 1-3 of §1: inside the shrunk bounds, never in the interior of the union of
    dilated blocked squares (so not along an edge shared by two of them), never on a
    pinch point; with ``TOL = 1e-7``. An empty path is not feasible.

    >>> reference_path_feasible([[1, 0], [0, 1]], [[1, 0], [0, 1]])  # through the pinch
    False
    >>> reference_path_feasible([[0, 0, 0], [0, 1, 0], [0, 0, 0]], [[0, 1], [1, 0]])  # touches a corner
    True
    """
    pts = _as_points(path)
    if len(pts) == 0:
        return False
    m = _Map(grid, clearance)
    if len(pts) == 1:
        return bool(m.feasible(pts)[0])
    return all(m.segment_feasible(pts[k], pts[k + 1]) for k in range(len(pts) - 1))


def reference_convex_corners(grid: ArrayLike, clearance: float = 0.0) -> NDArray[np.float64]:
    """Corners of dilated squares with exactly one covered quadrant, sorted, as (n, 2)."""
    m = _Map(grid, clearance)
    ys, xs = np.nonzero(m.grid)
    e = 0.5 + m.d
    cand = np.concatenate([np.column_stack([xs + sx * e, ys + sy * e]) for sx in (-1, 1) for sy in (-1, 1)]) if len(xs) else np.zeros((0, 2))
    cand = np.unique(np.round(cand, 9), axis=0)
    if len(cand) == 0:
        return cand
    q = m.quadrants(cand)
    return cand[q.sum(axis=1) == 1]


def reference_shortest_length(grid: ArrayLike, start: Sequence[float], goal: Sequence[float], clearance: float = 0.0) -> float:
    """Length of the shortest feasible start-goal path, ``math.inf`` if there is none.

    A* (straight-line distance to the goal: consistent) over the visibility graph on start,
    goal and :func:`reference_convex_corners`, its edges tested when a vertex is expanded and
    only where they would improve a distance (the segment test is the cost; the graph and
    the optimum are those of the all-pairs graph). Raises ``ValueError`` if start or goal is
    not a feasible point.

    >>> round(reference_shortest_length([[0, 0, 0], [0, 1, 0], [0, 0, 0]], (0, 0), (2, 2)), 6)  # sqrt(10)
    3.162278
    """
    m = _Map(grid, clearance)
    s = np.asarray(start, dtype=float)
    g = np.asarray(goal, dtype=float)
    ok = m.feasible(np.array([s, g]))
    if not ok.all():
        raise ValueError(f"{'start' if not ok[0] else 'goal'} is not a feasible point")
    verts = np.vstack([s, g, reference_convex_corners(grid, clearance)])
    n = len(verts)
    to_goal = [float(math.hypot(*(g - v))) for v in verts]
    dist = [math.inf] * n
    closed = [False] * n
    dist[0] = 0.0
    heap = [(to_goal[0], 0.0, 0)]
    while heap:
        _, du, u = heapq.heappop(heap)
        if closed[u] or du > dist[u]:
            continue
        closed[u] = True
        if u == 1:
            return du
        for v in range(n):
            if closed[v]:
                continue
            dv = du + float(math.hypot(*(verts[v] - verts[u])))
            if dv < dist[v] and m.segment_feasible(verts[u], verts[v]):
                dist[v] = dv
                heapq.heappush(heap, (dv + to_goal[v], dv, v))
    return math.inf


def reference_shortest_lengths(
    grid: ArrayLike, sources: ArrayLike, targets: ArrayLike, clearance: float = 0.0
) -> NDArray[np.float64]:
    """:func:`reference_shortest_length` for every source and target at once (``inf``: no path, or an
    endpoint that is not feasible): one all-pairs visibility graph on the feasible endpoints and the
    convex corners, then Dijkstra from each source. The same judge, built once per map instead of
    once per pair."""
    m = _Map(grid, clearance)
    src = np.asarray(sources, dtype=float).reshape(-1, 2)
    dst = np.asarray(targets, dtype=float).reshape(-1, 2)
    ends = np.vstack([src, dst])
    ok = m.feasible(ends)
    verts = np.vstack([ends, reference_convex_corners(grid, clearance)])
    usable = np.concatenate([ok, np.ones(len(verts) - len(ends), dtype=bool)])
    n = len(verts)
    adj: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for i in range(n):
        for j in range(i + 1, n):
            if usable[i] and usable[j] and m.segment_feasible(verts[i], verts[j]):
                w = float(math.hypot(*(verts[j] - verts[i])))
                adj[i].append((j, w))
                adj[j].append((i, w))
    out = np.full((len(src), len(dst)), math.inf)
    for a in range(len(src)):
        if not ok[a]:
            continue
        dist = [math.inf] * n
        dist[a] = 0.0
        heap = [(0.0, a)]
        while heap:
            du, u = heapq.heappop(heap)
            if du > dist[u]:
                continue
            for v, w in adj[u]:
                if du + w < dist[v]:
                    dist[v] = du + w
                    heapq.heappush(heap, (du + w, v))
        for b in range(len(dst)):
            if ok[len(src) + b]:
                out[a, b] = dist[len(src) + b]
    return out
