"""Nearest feasible point to a blocked start or goal (Nav2's ``tolerance``), exactly.

Under ../shared/DESIGN.md §1 the free space is the union of the *closed* free elementary
rectangles of :class:`~planners.geometry.Geometry` (the cells of the non-uniform grid
cut by the dilated obstacles' edges), minus the pinch points where two free rectangles
meet only at a corner. So the nearest feasible point to ``p`` is the projection of ``p``
onto the nearest free rectangle (a clip per axis); only when that projection is a pinch
point is the infimum not attained, and the point is nudged ``NUDGE`` into the rectangle.
No cell search: distances are exact Euclidean distances in cell units.

The search runs in square windows around ``p`` that double until the nearest free
rectangle found lies inside the window (every rectangle outside is farther), so a goal
next to free space costs a few rectangles even on a 16 M-cell map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .geometry import TOL, Geometry

__all__ = ["NUDGE", "Nearest", "blocking_cells", "nearest_feasible"]

NUDGE = 1e-6
"""How far into a free rectangle a pinch-point projection is moved (10 x the tolerance)."""


@dataclass(frozen=True)
class Nearest:
    """The nearest feasible point and its Euclidean distance from the query point (cell units)."""

    point: tuple[float, float]
    distance: float


def _window(lines: NDArray[np.float64], lo: float, hi: float) -> tuple[int, int]:
    """Indices ``a..b`` (inclusive) of the elementary intervals ``[lines[i-1], lines[i]]`` meeting ``[lo, hi]``."""
    a = max(1, int(np.searchsorted(lines, lo, side="left")))
    b = min(len(lines) - 1, int(np.searchsorted(lines, hi, side="right")))
    return a, b


def nearest_feasible(
    geo: Geometry,
    point: tuple[float, float],
    *,
    component: int | None = None,
    max_distance: float = math.inf,
) -> Nearest | None:
    """The feasible point nearest to ``point``, or None when none lies within ``max_distance``.

    ``component`` (a label of ``geo.component``) restricts the answer to the free space
    connected to it, e.g. the goal nearest to what the start can reach.
    """
    q = _Query(geo, float(point[0]), float(point[1]), geo._labels if component is not None else None, component)
    px, py, xs, ys = q.px, q.py, geo.xs, geo.ys
    if len(xs) < 2 or len(ys) < 2:
        return None
    x_span = max(px - xs[0], xs[-1] - px, 0.0)
    y_span = max(py - ys[0], ys[-1] - py, 0.0)
    whole = max(x_span, y_span)
    r = 2.0
    while True:
        i0, i1 = _window(xs, px - r, px + r)
        j0, j1 = _window(ys, py - r, py + r)
        found = _nearest_in(q, i0, i1, j0, j1)
        if found is not None and found.distance <= r:
            return found if found.distance <= max_distance else None
        if r >= whole or r >= max_distance:
            return found if found is not None and found.distance <= max_distance else None
        r *= 2.0


@dataclass(frozen=True)
class _Query:
    """A search for the free point nearest to ``(px, py)``, optionally within one component's label."""

    geo: Geometry
    px: float
    py: float
    labels: NDArray[np.int32] | None
    component: int | None


def _nearest_in(q: _Query, i0: int, i1: int, j0: int, j1: int) -> Nearest | None:
    """The nearest free point in the rectangles of columns ``i0..i1`` and rows ``j0..j1``."""
    if i0 > i1 or j0 > j1:
        return None
    best: Nearest | None = None
    rows = max(1, _BLOCK_RECTS // (i1 - i0 + 1))
    for a in range(j0, j1 + 1, rows):  # bounded memory on a 4096² map at clearance > 0
        found = _nearest_block(q, i0, i1, a, min(j1, a + rows - 1))
        if found is not None and (best is None or found.distance < best.distance):
            best = found
    return best


_BLOCK_RECTS = 1 << 21
"""Rectangles scored at once (a few tens of MB of temporaries)."""


def _nearest_block(q: _Query, i0: int, i1: int, j0: int, j1: int) -> Nearest | None:
    geo, px, py = q.geo, q.px, q.py
    xs, ys = geo.xs, geo.ys
    free = ~geo.covered[j0 : j1 + 1, i0 : i1 + 1]
    if q.labels is not None:
        free &= q.labels[j0 : j1 + 1, i0 : i1 + 1] == q.component
    if not free.any():
        return None
    x0, x1 = xs[i0 - 1 : i1], xs[i0 : i1 + 1]
    y0, y1 = ys[j0 - 1 : j1], ys[j0 : j1 + 1]
    dx = np.maximum(np.maximum(x0 - px, px - x1), 0.0)
    dy = np.maximum(np.maximum(y0 - py, py - y1), 0.0)
    d2 = np.where(free, dy[:, None] ** 2 + dx[None, :] ** 2, np.inf)
    flat = d2.ravel()
    k = min(8, flat.size)
    order = np.argpartition(flat, k - 1)[:k]
    order = order[np.argsort(flat[order], kind="stable")]
    for idx in order:
        if not math.isfinite(flat[idx]):
            break
        jj, ii = divmod(int(idx), free.shape[1])
        rect = (x0[ii], x1[ii], y0[jj], y1[jj])
        pt = _project(geo, px, py, rect)
        if pt is not None:
            return Nearest(pt, math.hypot(pt[0] - px, pt[1] - py))
    return None  # pragma: no cover - eight pinched rectangles in a row


def _project(
    geo: Geometry, px: float, py: float, rect: tuple[float, float, float, float]
) -> tuple[float, float] | None:
    """``p`` clipped into the closed rectangle; nudged off a pinch point; None if still blocked."""
    ax, bx, ay, by = rect
    q = (float(min(max(px, ax), bx)), float(min(max(py, ay), by)))
    if geo.points_free(np.array([q]))[0]:
        return q
    cx, cy = (ax + bx) / 2, (ay + by) / 2
    q = (q[0] + math.copysign(NUDGE, cx - q[0]), q[1] + math.copysign(NUDGE, cy - q[1]))
    return q if geo.points_free(np.array([q]))[0] else None


def blocking_cells(grid: NDArray[np.bool_], clearance: float, point: tuple[float, float]) -> NDArray[np.intp]:
    """The blocked cells ``(x, y)`` whose squares dilated by ``clearance`` hold ``point`` (boundary included).

    What a message names as the reason a point is blocked (empty when only the map's
    shrunk bounds or a pinch point refuse it).
    """
    h, w = grid.shape
    reach = 0.5 + clearance + TOL
    px, py = float(point[0]), float(point[1])
    xa, xb = max(0, math.ceil(px - reach)), min(w - 1, math.floor(px + reach))
    ya, yb = max(0, math.ceil(py - reach)), min(h - 1, math.floor(py + reach))
    if xa > xb or ya > yb:
        return np.zeros((0, 2), dtype=np.intp)
    jj, ii = np.nonzero(grid[ya : yb + 1, xa : xb + 1])
    return np.column_stack((ii + xa, jj + ya)).astype(np.intp)
