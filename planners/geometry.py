"""The one feasibility test every planner uses: DESIGN.md §1 made exact.

The paper's Distinguish Algorithm samples a segment every 0.5 in x; it misses steep
segments and corners and divides by zero on vertical ones. This module keeps the DA's
role (a single judge of feasibility) but decides it exactly.

Model. With clearance ``d`` every blocked cell ``(i, j)`` becomes the closed square
``[i-½-d, i+½+d] × [j-½-d, j+½+d]``. All square edges lie on a finite set of vertical
lines ``xs`` and horizontal lines ``ys`` (the shrunk map bounds are two more of each).
These lines cut the plane into *elementary rectangles*; each is wholly covered by the
dilated obstacle union or wholly free, so the union is a grid again, just not a uniform
one. Outside the bounds counts as covered. On that grid the three rules are local:

* a point inside an elementary rectangle is blocked iff the rectangle is covered;
* a point on one line (an edge) is blocked iff the rectangles on both sides are
  covered (running along a shared edge is forbidden; touching a boundary is allowed);
* a point on a line crossing (a corner) is blocked iff all four rectangles are covered
  or exactly two diagonally opposite ones are (a *pinch point*).

Tolerance. A coordinate within ``TOL`` of a line counts as on it. Classification is
then constant along a segment between the parameters where it enters or leaves a
band ``line ± TOL``; checking those parameters and the midpoints between them decides
the whole segment exactly. That is vectorised over any number of segments at once.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

__all__ = ["TOL", "Geometry", "path_length"]

TOL = 1e-7
"""Coordinates closer than this are equal (DESIGN.md §1)."""

_MAX_POINTS_PER_BATCH = 1_500_000


def path_length(path: ArrayLike) -> float:
    """Euclidean length of a polyline given as ``(n, 2)`` points."""
    pts = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        return 0.0
    return float(np.hypot(*np.diff(pts, axis=0).T).sum())


def _lines(n_cells: int, d: float) -> NDArray[np.float64]:
    """Sorted, de-duplicated line coordinates along one axis, inside the shrunk bounds."""
    lo, hi = -0.5 + d, n_cells - 0.5 - d
    idx = np.arange(n_cells, dtype=float)
    raw = np.concatenate([idx - 0.5 - d, idx + 0.5 + d, [lo, hi]])
    raw = np.sort(raw[(raw >= lo - TOL) & (raw <= hi + TOL)])
    keep = np.ones(len(raw), dtype=bool)
    keep[1:] = np.diff(raw) > 2 * TOL  # lines closer than the tolerance are one line
    lines = raw[keep]
    lines[0], lines[-1] = lo, hi
    return lines


def _covering_range(mids: NDArray[np.float64], d: float, n_cells: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """For elementary-interval midpoints, the index range of cells whose dilated span holds them."""
    lo = np.floor(mids - 0.5 - d).astype(np.intp) + 1
    hi = np.ceil(mids + 0.5 + d).astype(np.intp) - 1
    return np.clip(lo, 0, n_cells - 1), np.clip(hi, 0, n_cells - 1)


class Geometry:
    """Exact free-space model of one occupancy grid at one clearance.

    Parameters
    ----------
    grid : (H, W) array of bool
        ``grid[y, x]`` is True where the cell is blocked.
    clearance : float
        Safety distance ``d >= 0`` in cell units.
    """

    def __init__(self, grid: NDArray[np.bool_], clearance: float = 0.0) -> None:
        grid = np.asarray(grid, dtype=bool)
        self.grid = grid
        self.clearance = float(clearance)
        h, w = grid.shape
        d = self.clearance
        self.bounds = (-0.5 + d, w - 0.5 - d, -0.5 + d, h - 0.5 - d)
        self.xs = _lines(w, d)
        self.ys = _lines(h, d)
        self.covered = self._cover(grid, d)
        # Band edges: classification can change only where a coordinate crosses these.
        self._bands = (
            np.sort(np.concatenate([self.xs - TOL, self.xs + TOL])),
            np.sort(np.concatenate([self.ys - TOL, self.ys + TOL])),
        )

    def _cover(self, grid: NDArray[np.bool_], d: float) -> NDArray[np.bool_]:
        """Which elementary rectangles the dilated obstacles cover (outside = covered)."""
        h, w = grid.shape
        covered = np.ones((len(self.ys) + 1, len(self.xs) + 1), dtype=bool)
        if len(self.xs) < 2 or len(self.ys) < 2:
            return covered
        if d == 0.0:
            covered[1:-1, 1:-1] = grid  # the lines are the cell edges: rectangles are the cells
            return covered
        mx = (self.xs[:-1] + self.xs[1:]) / 2
        my = (self.ys[:-1] + self.ys[1:]) / 2
        ilo, ihi = _covering_range(mx, d, w)
        jlo, jhi = _covering_range(my, d, h)
        sat = np.zeros((h + 1, w + 1), dtype=np.int64)
        sat[1:, 1:] = grid.cumsum(axis=0).cumsum(axis=1)
        count = (
            sat[np.ix_(jhi + 1, ihi + 1)]
            - sat[np.ix_(jlo, ihi + 1)]
            - sat[np.ix_(jhi + 1, ilo)]
            + sat[np.ix_(jlo, ilo)]
        )
        covered[1:-1, 1:-1] = count > 0
        return covered

    # ------------------------------------------------------------------ points

    @staticmethod
    def _locate(coords: NDArray[np.float64], lines: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        """Elementary interval(s) holding each coordinate: (low cell, high cell, on a line)."""
        n = len(lines)
        k = np.searchsorted(lines, coords)
        kl = np.clip(k - 1, 0, n - 1)
        kr = np.clip(k, 0, n - 1)
        dl = np.abs(coords - lines[kl])
        dr = np.abs(coords - lines[kr])
        near = np.where(dl <= dr, kl, kr)
        on = np.minimum(dl, dr) <= TOL
        # Interval c lies between lines[c-1] and lines[c]; a line k touches intervals k and k+1.
        low = np.where(on, near, k)
        high = np.where(on, near + 1, k)
        return low, high, on

    def points_free(self, points: ArrayLike) -> NDArray[np.bool_]:
        """True for each ``(x, y)`` point that a path may visit (NaN is never free)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        bad = ~np.isfinite(pts).all(axis=1)
        pts = np.where(bad[:, None], 0.0, pts)
        xl, xh, on_x = self._locate(pts[:, 0], self.xs)
        yl, yh, on_y = self._locate(pts[:, 1], self.ys)
        cov = self.covered
        a, b = cov[yl, xl], cov[yl, xh]
        c, e = cov[yh, xl], cov[yh, xh]
        pinch = on_x & on_y & ((a & e & ~b & ~c) | (b & c & ~a & ~e))
        blocked = (a & b & c & e) | pinch
        return ~(blocked | bad)

    def in_bounds(self, points: ArrayLike) -> NDArray[np.bool_]:
        """True for each point inside the (shrunk) map bounds."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        x0, x1, y0, y1 = self.bounds
        with np.errstate(invalid="ignore"):
            return (
                (pts[:, 0] >= x0 - TOL) & (pts[:, 0] <= x1 + TOL) & (pts[:, 1] >= y0 - TOL) & (pts[:, 1] <= y1 + TOL)
            )

    # ---------------------------------------------------------------- segments

    def _crossings(self, a: NDArray[np.float64], b: NDArray[np.float64], axis: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Index range of band edges strictly between a and b, per segment."""
        edges = self._bands[axis]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        i0 = np.searchsorted(edges, lo, side="right")
        i1 = np.searchsorted(edges, hi, side="left")
        return i0, np.maximum(i1 - i0, 0)

    def segments_free(self, p: ArrayLike, q: ArrayLike) -> NDArray[np.bool_]:
        """True for each segment ``p[i] → q[i]`` that is feasible as a whole.

        Exact under DESIGN.md §1 (with ``TOL``); cost is proportional to the number of
        grid lines the segments cross, with no Python loop per segment.
        """
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        q = np.asarray(q, dtype=float).reshape(-1, 2)
        ok = self.points_free(p) & self.points_free(q)
        todo = np.nonzero(ok)[0]
        if len(todo) == 0:
            return ok
        pp, qq = p[todo], q[todo]
        ix0, nx = self._crossings(pp[:, 0], qq[:, 0], 0)
        iy0, ny = self._crossings(pp[:, 1], qq[:, 1], 1)
        nx[pp[:, 0] == qq[:, 0]] = 0
        ny[pp[:, 1] == qq[:, 1]] = 0
        work = 2 * (nx + ny) + 3  # points checked per segment
        cum = np.cumsum(work)
        bad = np.zeros(len(todo), dtype=bool)
        start = 0
        while start < len(todo):
            base = cum[start - 1] if start else 0
            stop = int(np.searchsorted(cum, base + _MAX_POINTS_PER_BATCH, side="right"))
            stop = max(stop, start + 1)
            sl = slice(start, stop)
            bad[sl] = self._segments_blocked(pp[sl], qq[sl], ix0[sl], nx[sl], iy0[sl], ny[sl])
            start = stop
        ok[todo] = ~bad
        return ok

    def _segments_blocked(
        self,
        p: NDArray[np.float64],
        q: NDArray[np.float64],
        ix0: NDArray[np.intp],
        nx: NDArray[np.intp],
        iy0: NDArray[np.intp],
        ny: NDArray[np.intp],
    ) -> NDArray[np.bool_]:
        m = len(p)
        seg_parts = [np.arange(m), np.arange(m)]
        t_parts = [np.zeros(m), np.ones(m)]
        for axis, i0, cnt in ((0, ix0, nx), (1, iy0, ny)):
            total = int(cnt.sum())
            if total == 0:
                continue
            seg = np.repeat(np.arange(m), cnt)
            offs = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            edge = self._bands[axis][np.repeat(i0, cnt) + offs]
            a = p[seg, axis]
            t = (edge - a) / (q[seg, axis] - a)
            seg_parts.append(seg)
            t_parts.append(t)
        seg_all = np.concatenate(seg_parts)
        t_all = np.concatenate(t_parts)
        order = np.lexsort((t_all, seg_all))
        seg_s, t_s = seg_all[order], t_all[order]
        same = seg_s[1:] == seg_s[:-1]
        t_mid = (t_s[1:][same] + t_s[:-1][same]) / 2
        seg_chk = np.concatenate([seg_s, seg_s[1:][same]])
        t_chk = np.concatenate([t_s, t_mid])
        pts = p[seg_chk] + t_chk[:, None] * (q[seg_chk] - p[seg_chk])
        blocked = ~self.points_free(pts)
        return np.bincount(seg_chk, weights=blocked, minlength=m) > 0

    def path_free(self, path: ArrayLike) -> bool:
        """True iff the polyline is feasible: every point, every segment."""
        pts = np.asarray(path, dtype=float).reshape(-1, 2)
        if len(pts) == 0:
            return False
        if len(pts) == 1:
            return bool(self.points_free(pts)[0])
        return bool(self.segments_free(pts[:-1], pts[1:]).all())

    # ------------------------------------------------------------ connectivity

    @cached_property
    def _labels(self) -> NDArray[np.int32]:
        """4-connected components of free elementary rectangles.

        Free rectangles that share an edge are joined through it; rectangles meeting
        only at a corner are not (that corner is a pinch point), so these components
        are exactly the components of the free space.
        """
        labels, _ = ndimage.label(~self.covered)
        return labels

    def component(self, point: ArrayLike) -> int:
        """Label of the free-space component holding a free point (0 if blocked)."""
        pt = np.asarray(point, dtype=float).reshape(1, 2)
        if not self.points_free(pt)[0]:
            return 0
        xl, xh, _ = self._locate(pt[:, 0], self.xs)
        yl, yh, _ = self._locate(pt[:, 1], self.ys)
        lab = self._labels
        for yy in (int(yl[0]), int(yh[0])):
            for xx in (int(xl[0]), int(xh[0])):
                if lab[yy, xx]:
                    return int(lab[yy, xx])
        return 0  # pragma: no cover - a free point always touches a free rectangle

    def connected(self, a: ArrayLike, b: ArrayLike) -> bool:
        """True iff some feasible path joins the free points a and b."""
        ca = self.component(a)
        return ca != 0 and ca == self.component(b)

    # ------------------------------------------------------------------ corners

    @cached_property
    def convex_corners(self) -> NDArray[np.float64]:
        """Convex corners of the dilated obstacle union, as ``(n, 2)`` points.

        A line crossing with exactly one of its four rectangles covered. Pinch points
        (two diagonal) and concave corners (three) are excluded. These, with start and
        goal, are the vertices of the visibility graph that holds the exact optimum.
        """
        cov = self.covered
        n = (
            cov[:-1, :-1].astype(np.int8)
            + cov[:-1, 1:]
            + cov[1:, :-1]
            + cov[1:, 1:]
        )
        jj, ii = np.nonzero(n == 1)
        return np.column_stack([self.xs[ii], self.ys[jj]])

    @cached_property
    def corner_blocked_direction(self) -> NDArray[np.int8]:
        """For each convex corner, the (sx, sy) signs pointing into its covered rectangle."""
        cov = self.covered
        n = cov[:-1, :-1].astype(np.int8) + cov[:-1, 1:] + cov[1:, :-1] + cov[1:, 1:]
        jj, ii = np.nonzero(n == 1)
        sx = np.where(cov[jj, ii] | cov[jj + 1, ii], -1, 1)
        sy = np.where(cov[jj, ii] | cov[jj, ii + 1], -1, 1)
        return np.column_stack([sx, sy]).astype(np.int8)
