"""An independent answer key for round robots, ../shared/DESIGN.md §1b (tests only).

Nothing here imports ``planners``. Written apart from ``planners/disc`` on purpose, with
other choices wherever there is a choice:

* **Feasibility.** A point's clearance is its Euclidean distance to the nearest blocked
  closed square, by brute force over all blocked cells; it is free iff that is
  ``>= r - TOL`` and it lies in the bounds shrunk by ``r``. A segment is free iff its exact
  distance to every blocked square is ``>= r - TOL`` (0 if they meet, by a separating-axis
  test; else the least of the endpoints' distances to the square and the square corners'
  distances to the segment) and both ends are in the shrunk bounds (they are convex).
  :func:`sampled_path_free` is a second, cruder judge: points every ``step`` along the path.
* **Optimum.** Dijkstra on the full tangent graph, built without any convexity logic:
  a circle of radius ``r`` around *every* corner of every blocked square; all four
  bitangents of every pair of circles and both tangents from start and goal to every
  circle are candidate segments (kept if free); the tangent points on one circle,
  sorted by angle, are joined to their angular neighbours by arcs in the direction of
  their orientation, kept if the arc is free, decided by sampling the circle every
  :data:`ARC_SAMPLE` radians (and the ends). The only approximation is that sampling: an
  obstacle poking into an arc by less than a sample spacing would be missed, which on
  grid maps needs a coincidence of measure zero. Quadratic in the corners: use it on
  maps of up to about 8 x 8.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections import defaultdict

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ARC_SAMPLE",
    "TOL",
    "path_free",
    "point_clearance",
    "points_free",
    "reference_disc_optimum",
    "sampled_path_free",
    "segment_free",
]

TOL = 1e-7
"""Distances within this of ``r`` count as touching."""
ARC_SAMPLE = 2e-4
"""Spacing (radians) of the samples that decide whether an arc is free."""


def _squares(grid: ArrayLike) -> NDArray[np.float64]:
    ys, xs = np.nonzero(np.asarray(grid, dtype=bool))
    return np.column_stack([xs, ys]).astype(float)


def point_clearance(grid: ArrayLike, points: ArrayLike) -> NDArray[np.float64]:
    """Euclidean distance from each point to the nearest blocked square (inf: none blocked)."""
    sq = _squares(grid)
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(sq) == 0:
        return np.full(len(pts), np.inf)
    out = np.empty(len(pts))
    chunk = max(1, 2_000_000 // len(sq))
    for k in range(0, len(pts), chunk):
        p = pts[k : k + chunk]
        dx = np.maximum(np.abs(p[:, None, 0] - sq[None, :, 0]) - 0.5, 0.0)
        dy = np.maximum(np.abs(p[:, None, 1] - sq[None, :, 1]) - 0.5, 0.0)
        out[k : k + chunk] = np.sqrt(dx * dx + dy * dy).min(axis=1)
    return out


def _in_bounds(grid: ArrayLike, r: float, pts: NDArray[np.float64]) -> NDArray[np.bool_]:
    h, w = np.asarray(grid).shape
    return (
        (pts[:, 0] >= -0.5 + r - TOL)
        & (pts[:, 0] <= w - 0.5 - r + TOL)
        & (pts[:, 1] >= -0.5 + r - TOL)
        & (pts[:, 1] <= h - 0.5 - r + TOL)
    )


def points_free(grid: ArrayLike, r: float, points: ArrayLike) -> NDArray[np.bool_]:
    """Free for a disc of radius ``r``: clearance ``>= r`` (within TOL) and in the shrunk bounds."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    return (point_clearance(grid, pts) >= r - TOL) & _in_bounds(grid, r, pts)


def _point_seg(px: NDArray[np.float64], py: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    v = b - a
    vv = float(v @ v)
    t = np.zeros_like(px) if vv == 0 else np.clip(((px - a[0]) * v[0] + (py - a[1]) * v[1]) / vv, 0.0, 1.0)
    return np.hypot(a[0] + t * v[0] - px, a[1] + t * v[1] - py)


def _segment_square_distance(a: NDArray[np.float64], b: NDArray[np.float64], sq: NDArray[np.float64]) -> NDArray[np.float64]:
    """Exact distance from segment a-b to each unit square centred at ``sq`` rows."""
    lo, hi = sq - 0.5, sq + 0.5
    # separating axes: x, y, and the segment's normal
    sep = (np.maximum(a[0], b[0]) < lo[:, 0]) | (np.minimum(a[0], b[0]) > hi[:, 0])
    sep |= (np.maximum(a[1], b[1]) < lo[:, 1]) | (np.minimum(a[1], b[1]) > hi[:, 1])
    nrm = np.array([a[1] - b[1], b[0] - a[0]])
    off = float(nrm @ a)
    proj = np.stack([c @ nrm for c in (np.column_stack([lo[:, 0], lo[:, 1]]), np.column_stack([lo[:, 0], hi[:, 1]]),
                                       np.column_stack([hi[:, 0], lo[:, 1]]), np.column_stack([hi[:, 0], hi[:, 1]]))])
    sep |= (proj.max(axis=0) < off) | (proj.min(axis=0) > off)
    dist = np.zeros(len(sq))
    if sep.any():
        s = sq[sep]
        d = np.minimum(_box_dist(a, s), _box_dist(b, s))
        for cx in (-0.5, 0.5):
            for cy in (-0.5, 0.5):
                d = np.minimum(d, _point_seg(s[:, 0] + cx, s[:, 1] + cy, a, b))
        dist[sep] = d
    return dist


def _box_dist(p: NDArray[np.float64], sq: NDArray[np.float64]) -> NDArray[np.float64]:
    dx = np.maximum(np.abs(p[0] - sq[:, 0]) - 0.5, 0.0)
    dy = np.maximum(np.abs(p[1] - sq[:, 1]) - 0.5, 0.0)
    return np.hypot(dx, dy)


def segment_free(grid: ArrayLike, r: float, a: ArrayLike, b: ArrayLike) -> bool:
    """The disc swept from a to b stays in the shrunk bounds and ``>= r`` from every blocked square."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if not _in_bounds(grid, r, np.array([a, b])).all():
        return False
    sq = _squares(grid)
    if len(sq) == 0:
        return True
    return bool(_segment_square_distance(a, b, sq).min() >= r - TOL)


def path_free(grid: ArrayLike, r: float, path: ArrayLike) -> bool:
    """Every segment of the polyline is free (:func:`segment_free`)."""
    pts = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(pts) == 1:
        return bool(points_free(grid, r, pts)[0])
    return all(segment_free(grid, r, pts[i], pts[i + 1]) for i in range(len(pts) - 1))


def sampled_path_free(grid: ArrayLike, r: float, path: ArrayLike, step: float = 0.01) -> bool:
    """Points every ``step`` along the polyline (and its vertices) are all free."""
    pts = np.asarray(path, dtype=float).reshape(-1, 2)
    samples = [pts]
    for p, q in itertools.pairwise(pts):
        k = max(1, math.ceil(float(np.hypot(*(q - p))) / step))
        t = np.linspace(0.0, 1.0, k + 1)[:, None]
        samples.append(p + t * (q - p))
    return bool(points_free(grid, r, np.concatenate(samples)).all())


# --------------------------------------------------------------------------- optimum


def _circle_free_mask(grid: ArrayLike, r: float, c: NDArray[np.float64], n: int) -> NDArray[np.bool_]:
    ang = np.arange(n) * (2 * math.pi / n)
    pts = c + r * np.column_stack([np.cos(ang), np.sin(ang)])
    return points_free(grid, r, pts)


def reference_disc_optimum(grid: ArrayLike, r: float, start: ArrayLike, goal: ArrayLike) -> float:
    """Length of the shortest path of a disc of radius ``r`` (inf: none), by the full tangent graph."""
    grid = np.asarray(grid, dtype=bool)
    s = np.asarray(start, dtype=float)
    g = np.asarray(goal, dtype=float)
    if segment_free(grid, r, s, g):
        return float(np.hypot(*(g - s)))
    sq = _squares(grid)
    corners = sorted({(x + dx, y + dy) for x, y in sq.tolist() for dx in (-0.5, 0.5) for dy in (-0.5, 0.5)})
    cs = np.array(corners, dtype=float).reshape(-1, 2)
    n_samp = math.ceil(2 * math.pi / ARC_SAMPLE)
    # tangent points: per circle, a list of (angle, orientation, node id)
    on: dict[int, list[tuple[float, int, int]]] = defaultdict(list)
    coords: list[NDArray[np.float64]] = [s, g]
    edges: dict[int, list[tuple[int, float]]] = defaultdict(list)

    def node(ci: int, p: NDArray[np.float64], orient: int) -> int:
        coords.append(p)
        k = len(coords) - 1
        d = p - cs[ci]
        on[ci].append((math.atan2(d[1], d[0]) % (2 * math.pi), orient, k))
        return k

    def add_segment(p: NDArray[np.float64], q: NDArray[np.float64], u: int | None, v: int | None, ui: int, uo: int, vi: int, vo: int) -> None:
        # u/v: existing node ids (start/goal) or None (a tangent point on circle ui/vi)
        if not segment_free(grid, r, p, q):
            return
        a = u if u is not None else node(ui, p, uo)
        b = v if v is not None else node(vi, q, vo)
        edges[a].append((b, float(np.hypot(*(q - p)))))

    def orient(p: NDArray[np.float64], q: NDArray[np.float64], c: NDArray[np.float64], at: NDArray[np.float64]) -> int:
        """+1 if, moving p -> q, the centre c lies to the left at the point ``at`` (turning with growing angle)."""
        d = q - p
        w = c - at
        return 1 if d[0] * w[1] - d[1] * w[0] > 0 else -1

    def tangents_from(p: NDArray[np.float64], c: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        d = float(np.hypot(*(p - c)))
        if d < r - TOL:
            return []
        base = math.atan2(*(p - c)[::-1])
        gam = math.acos(min(1.0, r / d))
        return [c + r * np.array([math.cos(base + sgn * gam), math.sin(base + sgn * gam)]) for sgn in (1, -1)]

    for ci, c in enumerate(cs):
        for t in tangents_from(s, c):
            if np.hypot(*(t - s)) < 1e-12:
                for o in (1, -1):
                    k = node(ci, t, o)
                    edges[0].append((k, 0.0))
            else:
                add_segment(s, t, 0, None, -1, 0, ci, orient(s, t, c, t))
        for t in tangents_from(g, c):
            if np.hypot(*(t - g)) < 1e-12:
                for o in (1, -1):
                    k = node(ci, t, o)
                    edges[k].append((1, 0.0))
            else:
                add_segment(t, g, None, 1, ci, orient(t, g, c, t), -1, 0)
    for i in range(len(cs)):
        for j in range(len(cs)):
            if i == j:
                continue
            ci, cj = cs[i], cs[j]
            d = float(np.hypot(*(cj - ci)))
            base = math.atan2(*(cj - ci)[::-1])
            # outer: both ends offset by the same normal
            for sgn in (1, -1):
                nrm = r * np.array([math.cos(base + sgn * math.pi / 2), math.sin(base + sgn * math.pi / 2)])
                p, q = ci + nrm, cj + nrm
                add_segment(p, q, None, None, i, orient(p, q, ci, p), j, orient(p, q, cj, q))
            if d >= 2 * r - 1e-12:
                beta = math.acos(min(1.0, 2 * r / d))
                for sgn in (1, -1):
                    a = r * np.array([math.cos(base + sgn * beta), math.sin(base + sgn * beta)])
                    p, q = ci + a, cj - a
                    if np.hypot(*(q - p)) < 1e-12:
                        # touching circles (a passage exactly 2r wide): roll over from one to the
                        # other at the contact point, the turn reversing
                        if points_free(grid, r, p[None])[0]:
                            for o in (1, -1):
                                edges[node(i, p, o)].append((node(j, p, -o), 0.0))
                        continue
                    add_segment(p, q, None, None, i, orient(p, q, ci, p), j, orient(p, q, cj, q))
    # arcs between angular neighbours of one orientation
    for ci, pts in on.items():
        mask = _circle_free_mask(grid, r, cs[ci], n_samp)
        for o in (1, -1):
            lst = sorted((a, k) for a, oo, k in pts if oo == o)
            if len(lst) < 2:
                continue
            for (a0, k0), (a1, k1) in zip(lst, lst[1:] + [(lst[0][0] + 2 * math.pi, lst[0][1])]):
                sweep = a1 - a0
                if sweep <= 0:
                    if k0 != k1:
                        # equal angles: the same point
                        edges[k0].append((k1, 0.0))
                        edges[k1].append((k0, 0.0))
                    continue
                i0 = math.ceil(a0 / ARC_SAMPLE - 1e-9)
                i1 = math.floor(a1 / ARC_SAMPLE + 1e-9)
                idx = np.arange(i0, i1 + 1) % n_samp
                if not mask[idx].all():
                    continue
                if o == 1:
                    edges[k0].append((k1, r * sweep))
                else:
                    edges[k1].append((k0, r * sweep))
    dist = defaultdict(lambda: math.inf)
    dist[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        if u == 1:
            return d
        for v, w in edges[u]:
            if d + w < dist[v]:
                dist[v] = d + w
                heapq.heappush(heap, (d + w, v))
    return math.inf
