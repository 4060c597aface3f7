"""Whether a path is still feasible on a map, and where it first stops being so.

The verdict is the project's one feasibility test (:meth:`planners.geometry.Geometry.segments_free`,
exact under ../shared/DESIGN.md §1). Where a path fails, the first failing segment is cut
at every parameter where a coordinate enters or leaves a band ``line ± TOL`` of the
geometry; classification is constant on each piece (the geometry module's own argument),
so testing the pieces in order finds the first infeasible one. The point answered is
where that piece starts: the point at which the path enters the obstacle (itself on the
obstacle's boundary, so the last feasible point; the path is infeasible just after it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planners.geometry import TOL, Geometry

__all__ = ["Failure", "first_infeasible"]


@dataclass(frozen=True)
class Failure:
    """Where a path first becomes infeasible (cells)."""

    segment: int
    point: tuple[float, float]
    cell: tuple[int, int] | None
    reason: str
    """``blocked``, ``pinch`` or ``out_of_bounds``."""


def first_infeasible(geo: Geometry, path: ArrayLike) -> Failure | None:
    """None if the polyline (cells) is feasible on ``geo``, else where it first is not."""
    pts = np.asarray(path, dtype=float).reshape(-1, 2)
    if not geo.points_free(pts[:1])[0]:
        return _failure(geo, 0, pts[0], pts[0])
    if len(pts) == 1:
        return None
    ok = geo.segments_free(pts[:-1], pts[1:])
    if ok.all():
        return None
    k = int(np.argmin(ok))
    return _locate(geo, k, pts[k], pts[k + 1])


def _crossings(a: float, b: float, edges: NDArray[np.float64]) -> NDArray[np.float64]:
    """Parameters in (0, 1) where ``a + t (b - a)`` meets a band edge."""
    if a == b:
        return np.empty(0)
    lo, hi = (a, b) if a < b else (b, a)
    sel = edges[np.searchsorted(edges, lo, "right") : np.searchsorted(edges, hi, "left")]
    return (sel - a) / (b - a)


def _locate(geo: Geometry, k: int, p: NDArray[np.float64], q: NDArray[np.float64]) -> Failure:
    bx, by = geo.bands
    ts = np.unique(np.concatenate([[0.0, 1.0], _crossings(p[0], q[0], bx), _crossings(p[1], q[1], by)]))
    ts = ts[(ts >= 0.0) & (ts <= 1.0)]
    mids = (ts[:-1] + ts[1:]) / 2
    # samples in path order: t0, m0, t1, m1, ..., tn
    order = np.empty(len(ts) + len(mids))
    order[0::2] = ts
    order[1::2] = mids
    samples = p + order[:, None] * (q - p)
    free = geo.points_free(samples)
    bad = np.flatnonzero(~free)
    if len(bad) == 0:  # pragma: no cover - the verdict and the pieces agree by construction
        return _failure(geo, k, p, p)
    i = int(bad[0])
    if i % 2 == 1:  # a piece: it starts at the breakpoint before it
        start, inside = order[i - 1], samples[i]
    else:  # a breakpoint: the piece after it says what is there, unless only the point is bad (a pinch)
        start = order[i]
        inside = samples[i + 1] if i + 1 < len(samples) and not free[i + 1] else samples[i]
    return _failure(geo, k, p + _on_line(geo, p, q, start) * (q - p), inside)


def _on_line(geo: Geometry, p: NDArray[np.float64], q: NDArray[np.float64], t: float) -> float:
    """``t`` moved from a band edge to the grid line inside that band (the exact entry point),
    when the point at ``t`` lies within the band of a line; else ``t`` itself."""
    best, gap = float(t), np.inf
    for axis, lines in ((0, geo.xs), (1, geo.ys)):
        d = q[axis] - p[axis]
        if d == 0:
            continue
        c = p[axis] + t * d
        j = _nearest_line(lines, c, 1.5 * TOL)
        if j is not None:
            tl = (lines[j] - p[axis]) / d
            if 0.0 <= tl <= 1.0 and abs(tl - t) < gap:
                best, gap = float(tl), abs(tl - t)
    return best


def _failure(geo: Geometry, k: int, point: NDArray[np.float64], inside: NDArray[np.float64]) -> Failure:
    """The failure at ``point``, classified and given a cell from a sample ``inside`` the infeasible piece."""
    pt = (float(point[0]), float(point[1]))
    if not geo.in_bounds(inside.reshape(1, 2))[0]:
        return Failure(k, pt, None, "out_of_bounds")
    return Failure(k, pt, _cell_at(geo, inside), "pinch" if _is_pinch(geo, inside) else "blocked")


def _is_pinch(geo: Geometry, e: NDArray[np.float64]) -> bool:
    """Whether ``e`` is a line crossing whose covered rectangles are exactly one diagonal pair."""
    ix = _nearest_line(geo.xs, float(e[0]))
    iy = _nearest_line(geo.ys, float(e[1]))
    if ix is None or iy is None:
        return False
    cov = geo.covered  # rectangle (j, i) lies between lines i-1 and i: the crossing (iy, ix) touches rows iy, iy+1
    sw, se, nw, ne = cov[iy, ix], cov[iy, ix + 1], cov[iy + 1, ix], cov[iy + 1, ix + 1]
    return bool((sw and ne and not se and not nw) or (se and nw and not sw and not ne))


def _nearest_line(lines: NDArray[np.float64], c: float, tol: float = TOL) -> int | None:
    i = int(np.searchsorted(lines, c))
    best = None
    for j in (i - 1, i):
        if (
            0 <= j < len(lines)
            and abs(lines[j] - c) <= tol
            and (best is None or abs(lines[j] - c) < abs(lines[best] - c))
        ):
            best = j
    return best


def _cell_at(geo: Geometry, e: NDArray[np.float64]) -> tuple[int, int] | None:
    """The blocked cell whose dilated square holds ``e`` (the nearest such, by Chebyshev then
    Euclidean distance from its centre), or None if there is none (cannot happen in bounds)."""
    grid = geo.grid
    h, w = grid.shape
    reach = 0.5 + geo.clearance + TOL
    x0, x1 = max(0, int(np.floor(e[0] - reach))), min(w - 1, int(np.ceil(e[0] + reach)))
    y0, y1 = max(0, int(np.floor(e[1] - reach))), min(h - 1, int(np.ceil(e[1] + reach)))
    if x0 > x1 or y0 > y1:
        return None
    jj, ii = np.nonzero(grid[y0 : y1 + 1, x0 : x1 + 1])
    if len(ii) == 0:
        return None
    dx, dy = np.abs(ii + x0 - e[0]), np.abs(jj + y0 - e[1])
    inside = (dx <= reach) & (dy <= reach)
    if not inside.any():
        return None
    cheb = np.where(inside, np.maximum(dx, dy), np.inf)
    best = int(np.lexsort((np.hypot(dx, dy), cheb))[0])
    return (int(ii[best] + x0), int(jj[best] + y0))
