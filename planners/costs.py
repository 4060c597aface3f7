"""Nav2-style cost layers and the cost of a path (../shared/DESIGN.md §1c).

Nav2's planners follow a costmap whose inflation keeps a robot in the middle of an
aisle; our paths otherwise hug the walls. A :class:`CostLayer` holds a cost ``c`` per
cell in Nav2's range (0 free … 252, 253 inscribed, 254 lethal, 255 unknown), either
computed from the map by :func:`inflation_layer` (Nav2's ``252·exp(−k·(d − r))``, with
``d`` the exact distance from the cell's centre to the nearest blocked cell's square) or
taken from a costmap someone already has (:func:`from_nav2`, :func:`from_occupancy`).

The cost of a path is ``∫ (1 + weight·min(c, 252)/252) ds``: each segment contributes,
for every cell it crosses, the length of its part inside that cell times that cell's
factor; a part running along a cell edge takes the cheaper side. :func:`path_cost`
computes it exactly, :func:`path_clearance` the smallest Euclidean distance from a path
to the blocked squares (what a result reports beside its cost).

Everything here is in cells; :func:`inflation_layer` takes a ``resolution`` so that the
radii and Nav2's ``cost_scaling_factor`` keep their metric meaning on a map with a frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from .vehicles.footprint import seg_square_dist

__all__ = [
    "FREE",
    "INSCRIBED",
    "LETHAL",
    "MAX_NON_LETHAL",
    "UNKNOWN",
    "CostLayer",
    "Costs",
    "center_distances",
    "from_nav2",
    "from_occupancy",
    "inflation_layer",
    "path_clearance",
    "path_cost",
    "segment_keeps",
]

FREE = 0
MAX_NON_LETHAL = 252
INSCRIBED = 253
LETHAL = 254
UNKNOWN = 255


@dataclass(frozen=True)
class CostLayer:
    """Per-cell costs ``values[y, x]`` (float32, Nav2's 0–255 scale) of one grid."""

    values: NDArray[np.float32]

    def factors(self, weight: float) -> NDArray[np.float64]:
        """``1 + weight·min(c, 252)/252`` per cell: what a unit of length costs there."""
        if weight < 0 or not math.isfinite(weight):
            raise ValueError("weight must be a finite number >= 0")
        c = np.minimum(self.values.astype(np.float64), MAX_NON_LETHAL)
        return np.ascontiguousarray(1.0 + weight * c / MAX_NON_LETHAL)

    def blocked(self, unknown_free: bool = False) -> NDArray[np.bool_]:
        """The cells a sent costmap blocks: lethal ones, and unknown ones unless free."""
        v = self.values
        return (v == LETHAL) | ((v == UNKNOWN) if not unknown_free else np.zeros(v.shape, dtype=bool))


@dataclass(frozen=True, eq=False)
class Costs:
    """A cost layer and its ``weight``: what :func:`planners.plan` ranks paths by."""

    layer: CostLayer
    weight: float = 1.0

    @cached_property
    def factors(self) -> NDArray[np.float64]:
        return self.layer.factors(self.weight)

    def of(self, path: ArrayLike) -> float:
        """The cost of ``path`` (cells) under this layer and weight."""
        return path_cost(path, self.factors)


@njit(cache=True, nogil=True)
def _sq(t: float) -> float:
    """Squared distance along one axis from a centre at offset ``t`` to a unit square."""
    a = abs(t) - 0.5
    return a * a if a > 0.0 else 0.0


@njit(cache=True, nogil=True)
def _center_distances(blocked, cap):
    """Squared exact distances from every cell centre to the nearest blocked square,
    those beyond ``cap`` left at infinity. Separable: rows first (the nearest blocked cell
    in the row decides, the axis term being monotone), then columns within ``cap``."""
    h, w = blocked.shape
    inf = np.inf
    row = np.full((h, w), inf)
    for y in range(h):
        last = -(1 << 40)
        for x in range(w):
            if blocked[y, x]:
                last = x
            if last > -(1 << 40):
                row[y, x] = _sq(float(x - last))
        last = 1 << 40
        for x in range(w - 1, -1, -1):
            if blocked[y, x]:
                last = x
            if last < (1 << 40):
                row[y, x] = min(row[y, x], _sq(float(last - x)))
    col = np.ascontiguousarray(row.T)  # columns as rows: the second pass reads memory in order
    out = np.full((w, h), inf)
    reach = math.floor(cap + 0.5) + 1
    cap2 = cap * cap
    for x in range(w):
        c = col[x]
        for y in range(h):
            best = c[y]
            if best == 0.0:
                out[x, y] = 0.0
                continue
            lo = max(0, y - reach)
            hi = min(h - 1, y + reach)
            for j in range(lo, hi + 1):
                v = c[j]
                if v < best:
                    best = min(best, v + _sq(float(y - j)))
            out[x, y] = best if best <= cap2 else inf
    return out.T


def center_distances(grid: ArrayLike, cap: float) -> NDArray[np.float64]:
    """Exact Euclidean distance from each cell's centre to the nearest blocked cell's
    square, in cells (0 on a blocked cell); ``inf`` where it is more than ``cap``."""
    blocked = np.ascontiguousarray(np.asarray(grid, dtype=bool))
    if cap < 0 or not math.isfinite(cap):
        raise ValueError("cap must be a finite number >= 0")
    return np.sqrt(_center_distances(blocked, float(cap)))


def inflation_layer(
    grid: ArrayLike,
    *,
    robot_radius: float,
    inflation_radius: float,
    cost_scaling_factor: float,
    resolution: float = 1.0,
) -> CostLayer:
    """Nav2's inflation costs of ``grid`` (§1c): 254 on blocked cells, 253 within the
    robot's radius, ``252·exp(−cost_scaling_factor·(d − r))`` out to ``inflation_radius``,
    0 beyond. Radii are in the units of ``resolution`` (metres per cell; 1 for cells)."""
    for name, v in (("robot_radius", robot_radius), ("inflation_radius", inflation_radius)):
        if v < 0 or not math.isfinite(v):
            raise ValueError(f"{name} must be a finite number >= 0")
    if cost_scaling_factor < 0 or not math.isfinite(cost_scaling_factor):
        raise ValueError("cost_scaling_factor must be a finite number >= 0")
    if resolution <= 0 or not math.isfinite(resolution):
        raise ValueError("resolution must be a finite number > 0")
    blocked = np.asarray(grid, dtype=bool)
    d = center_distances(blocked, max(inflation_radius, robot_radius) / resolution) * resolution
    c = np.zeros(blocked.shape, dtype=np.float64)
    near = d <= inflation_radius
    c[near] = MAX_NON_LETHAL * np.exp(-cost_scaling_factor * (d[near] - robot_radius))
    c[d <= robot_radius] = INSCRIBED
    c[blocked] = LETHAL
    return CostLayer(np.ascontiguousarray(np.minimum(c, LETHAL), dtype=np.float32))


def from_nav2(values: ArrayLike) -> CostLayer:
    """A Nav2 costmap's 0–255 values, as they are (``values[y, x]``, row 0 at the origin)."""
    v = np.asarray(values)
    if v.ndim != 2 or v.size == 0:
        raise ValueError("a costmap is a non-empty 2-D array")
    if not np.isfinite(v).all() or (v < 0).any() or (v > UNKNOWN).any():
        raise ValueError("Nav2 costs are numbers from 0 to 255")
    return CostLayer(np.ascontiguousarray(v, dtype=np.float32))


def from_occupancy(values: ArrayLike) -> CostLayer:
    """An OccupancyGrid's 0–100 scaled by 2.52 onto Nav2's range (−1 is unknown, 255).
    As a cost layer it ranks paths only: which cells are blocked stays the map's say."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2 or v.size == 0:
        raise ValueError("an occupancy grid is a non-empty 2-D array")
    if not np.isfinite(v).all() or ((v < 0) & (v != -1)).any() or (v > 100).any():
        raise ValueError("occupancy values are -1 (unknown) or 0 to 100")
    c = np.where(v < 0, UNKNOWN, v * 2.52)
    return CostLayer(np.ascontiguousarray(c, dtype=np.float32))


@njit(cache=True, nogil=True)
def _cell_factor(factors, x, y, on_x, on_y):
    """The factor at a point of cell ``(x, y)``; on a cell edge the cheaper side wins."""
    h, w = factors.shape
    best = np.inf
    for dx in range(-1 if on_x else 0, 1):
        for dy in range(-1 if on_y else 0, 1):
            cx = x + dx
            cy = y + dy
            if 0 <= cx < w and 0 <= cy < h and factors[cy, cx] < best:
                best = factors[cy, cx]
    return best


@njit(cache=True, nogil=True)
def _segment_cost(factors, ax, ay, bx, by):
    """Exact ``∫ factor ds`` along a->b: split at every crossing of a cell edge
    (``x = k + ½`` or ``y = k + ½``) and charge each piece at the cell its midpoint is in."""
    return _segment_cost_below(factors, ax, ay, bx, by, 0.0, np.inf, 0.0)


@njit(cache=True, nogil=True)
def _segment_cost_below(factors, ax, ay, bx, by, base, limit, fmin):
    """:func:`_segment_cost`, or ``inf`` once ``base`` + the cost so far + ``fmin`` × the length
    left reaches ``limit`` (``fmin`` at most every factor: a lower bound, so the cost is not below).

    The crossings of each axis come in order of their parameter, so merging the two runs
    visits the pieces in order without a list or a sort, and a caller that only wants
    a cost below ``limit`` (the shortcut DP of :mod:`planners.grid.costpull`) stops early.
    Same pieces, same operations in the same order: the same floats as the sorted list.
    """
    dx = bx - ax
    dy = by - ay
    length = math.sqrt(dx * dx + dy * dy)
    if length == 0.0:
        return 0.0
    on_x = dx == 0.0 and (ax + 0.5) == math.floor(ax + 0.5)
    on_y = dy == 0.0 and (ay + 0.5) == math.floor(ay + 0.5)
    # per axis: the next edge k + ½ the segment crosses, its step, how many are left, its parameter
    kx, sx, nx, tx = 0, 1, 0, 2.0
    if dx != 0.0:
        lo, hi = math.ceil(min(ax, bx) - 0.5), math.floor(max(ax, bx) - 0.5)
        kx, sx, nx = (lo, 1, hi - lo + 1) if dx > 0.0 else (hi, -1, hi - lo + 1)
        tx = (kx + 0.5 - ax) / dx if nx > 0 else 2.0
    ky, sy, ny, ty = 0, 1, 0, 2.0
    if dy != 0.0:
        lo, hi = math.ceil(min(ay, by) - 0.5), math.floor(max(ay, by) - 0.5)
        ky, sy, ny = (lo, 1, hi - lo + 1) if dy > 0.0 else (hi, -1, hi - lo + 1)
        ty = (ky + 0.5 - ay) / dy if ny > 0 else 2.0
    total = 0.0
    t0 = 0.0
    while True:
        if tx <= ty:  # an exhausted axis waits at 2: past t = 1
            t1 = tx
            nx -= 1
            kx += sx
            tx = (kx + 0.5 - ax) / dx if nx > 0 else 2.0
        else:
            t1 = ty
            ny -= 1
            ky += sy
            ty = (ky + 0.5 - ay) / dy if ny > 0 else 2.0
        if t1 <= 0.0:  # an end on an edge: not a piece
            continue
        t1 = min(t1, 1.0)
        if t1 > t0:
            tm = 0.5 * (t0 + t1)
            f = _cell_factor(factors, math.floor(ax + tm * dx + 0.5), math.floor(ay + tm * dy + 0.5), on_x, on_y)
            total += (t1 - t0) * length * f
            if base + total + (1.0 - t1) * length * fmin >= limit:
                return np.inf
            t0 = t1
        if t1 == 1.0:
            return total


@njit(cache=True, nogil=True)
def _path_cost(factors, pts):
    total = 0.0
    for i in range(len(pts) - 1):
        total += _segment_cost(factors, pts[i, 0], pts[i, 1], pts[i + 1, 0], pts[i + 1, 1])
    return total


def path_cost(path: ArrayLike, factors: NDArray[np.float64]) -> float:
    """§1c's cost of a polyline (``(n, 2)`` points in cells) under per-cell ``factors``
    (:meth:`CostLayer.factors`); with every factor 1 it is the length."""
    pts = np.ascontiguousarray(np.asarray(path, dtype=np.float64).reshape(-1, 2))
    return float(_path_cost(np.ascontiguousarray(factors, dtype=np.float64), pts))


CLEARANCE_PIECE = 32.0
"""Segments are searched in pieces of at most this many cells: a long diagonal's bounding box
holds far more cells than the band around it (nav2_warehouse, exact paths: p50 0.69 → 0.27 ms)."""


@njit(cache=True, nogil=True)
def _nearest_in_window(blocked, ax, ay, bx, by, reach, best):
    """``(best, hit)``: the smaller of ``best`` and the distance from segment ``ab`` to the
    blocked squares within ``reach`` of its bounding box; ``hit`` when one was within ``best``."""
    h, w = blocked.shape
    x0 = max(0, math.ceil(min(ax, bx) - reach - 1e-9))
    x1 = min(w - 1, math.floor(max(ax, bx) + reach + 1e-9))
    y0 = max(0, math.ceil(min(ay, by) - reach - 1e-9))
    y1 = min(h - 1, math.floor(max(ay, by) + reach + 1e-9))
    hit = False
    for y in range(y0, y1 + 1):
        for x in range(x0, x1 + 1):
            if blocked[y, x]:
                d = seg_square_dist(ax, ay, bx, by, float(x), float(y))
                if d <= best:
                    best = d
                    hit = True
                    if best <= 0.0:  # touching: nothing is nearer
                        return best, hit
    return best, hit


@njit(cache=True, nogil=True)
def segment_keeps(blocked, ax, ay, bx, by, floor):
    """True if segment ``ab`` keeps at least ``floor`` from every blocked square (``inf``: no floor)."""
    if floor == np.inf:
        return True
    d, _ = _nearest_in_window(blocked, ax, ay, bx, by, floor + 0.5, floor)
    return d >= floor - 1e-9


@njit(cache=True, nogil=True)
def _path_clearance(blocked, pts, cap):
    """Smallest distance from the polyline (one point: that point) to a blocked square,
    searched in a window around each piece of a segment that shrinks with the best so far;
    ``inf`` if no blocked square is within ``cap``."""
    best = cap
    found = False
    # the inner vertices first, in a small window: a shortest path bends at obstacle corners,
    # so this usually finds a small bound (often 0, the end) before the wide windows below
    for i in range(1, len(pts) - 1):
        best, hit = _nearest_in_window(blocked, pts[i, 0], pts[i, 1], pts[i, 0], pts[i, 1], 1.5, best)
        found |= hit
        if best <= 0.0:
            return 0.0
    for i in range(max(1, len(pts) - 1)):
        j = min(i + 1, len(pts) - 1)
        sx, sy, ex, ey = pts[i, 0], pts[i, 1], pts[j, 0], pts[j, 1]
        n = max(1, math.ceil(math.sqrt((ex - sx) ** 2 + (ey - sy) ** 2) / CLEARANCE_PIECE))
        for k in range(n):
            ax, ay = sx + (ex - sx) * k / n, sy + (ey - sy) * k / n
            bx, by = (ex, ey) if k == n - 1 else (sx + (ex - sx) * (k + 1) / n, sy + (ey - sy) * (k + 1) / n)
            best, hit = _nearest_in_window(blocked, ax, ay, bx, by, best + 0.5, best)
            found |= hit
            if best <= 0.0:
                return 0.0
    return best if found else np.inf


def path_clearance(path: ArrayLike, grid: ArrayLike, cap: float = 64.0) -> float:
    """The smallest Euclidean distance (cells) from the polyline to a blocked cell's
    square; ``inf`` when no blocked cell is within ``cap`` cells of the path (a bound on
    the work, since the search window around a segment grows with the answer)."""
    pts = np.ascontiguousarray(np.asarray(path, dtype=np.float64).reshape(-1, 2))
    blocked = np.ascontiguousarray(np.asarray(grid, dtype=bool))
    if len(pts) == 0:
        raise ValueError("a path has at least one point")
    return float(_path_clearance(blocked, pts, float(cap)))
