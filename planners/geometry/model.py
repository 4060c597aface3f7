"""The one feasibility test every planner uses: ../shared/DESIGN.md §1 made exact.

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
the whole segment exactly. The test itself is compiled, once, in :mod:`planners.geometry.kernels`;
this class builds the arrays it reads (``xs``, ``ys``, ``bands``, ``covered``) and calls it.
"""

from __future__ import annotations

import hashlib
from functools import cached_property, lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from ..support.versioned import VersionedGrid
from . import kernels

__all__ = ["TOL", "Geometry", "path_length"]

TOL = 1e-7
"""Coordinates closer than this are equal (../shared/DESIGN.md §1)."""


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


@lru_cache(maxsize=64)
def _axis(n_cells: int, d: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One axis's lines and the edges of their tolerance bands, shared by every geometry of that
    size and clearance (never written; a map's versions all have them: 0.12 ms of a 1024² map's
    0.22 ms geometry)."""
    lines = _lines(n_cells, d)
    return lines, np.sort(np.concatenate([lines - TOL, lines + TOL]))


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

    _regions: tuple[VersionedGrid | NDArray[np.int32], NDArray[np.int32]] | None = None
    """A decomposition of the free space that answers connectivity (see :meth:`share_regions`)."""

    def __init__(self, grid: NDArray[np.bool_], clearance: float = 0.0) -> None:
        grid = np.asarray(grid, dtype=bool)
        self.grid = grid
        self.clearance = float(clearance)
        h, w = grid.shape
        d = self.clearance
        self.bounds = (-0.5 + d, w - 0.5 - d, -0.5 + d, h - 0.5 - d)
        self.xs, band_x = _axis(w, d)
        self.ys, band_y = _axis(h, d)
        self.covered = self._cover(grid, d)
        # Band edges (x, y): classification can change only where a coordinate crosses
        # these. Public, like xs, ys and covered: the kernels read them (none writes them:
        # geometries of one size and clearance share them).
        self.bands = (band_x, band_y)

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

    def points_free(self, points: ArrayLike) -> NDArray[np.bool_]:
        """True for each ``(x, y)`` point that a path may visit (NaN is never free)."""
        return kernels.points_free_many(kernels.as_points(points), self.xs, self.ys, self.covered, TOL)

    def in_bounds(self, points: ArrayLike) -> NDArray[np.bool_]:
        """True for each point inside the (shrunk) map bounds."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        x0, x1, y0, y1 = self.bounds
        with np.errstate(invalid="ignore"):
            return (
                (pts[:, 0] >= x0 - TOL) & (pts[:, 0] <= x1 + TOL) & (pts[:, 1] >= y0 - TOL) & (pts[:, 1] <= y1 + TOL)
            )

    # ---------------------------------------------------------------- segments

    def segments_free(self, p: ArrayLike, q: ArrayLike) -> NDArray[np.bool_]:
        """True for each segment ``p[i] → q[i]`` that is feasible as a whole.

        Exact under ../shared/DESIGN.md §1 (with ``TOL``); one point broadcasts against many.
        Compiled: a segment costs in proportion to the grid lines it crosses before its
        first blocked point, and a call has little overhead.
        """
        p, q = kernels.as_segments(p, q)
        bx, by = self.bands
        return kernels.segments_free_many(p, q, self.xs, self.ys, bx, by, self.covered, TOL)

    def path_free(self, path: ArrayLike) -> bool:
        """True iff the polyline is feasible: every point, every segment."""
        pts = np.asarray(path, dtype=float).reshape(-1, 2)
        if len(pts) == 0:
            return False
        if len(pts) == 1:
            return bool(self.points_free(pts)[0])
        return bool(self.segments_free(pts[:-1], pts[1:]).all())

    @cached_property
    def content_key(self) -> tuple[str, float]:
        """(digest of the grid, clearance): equal for equal maps, whatever the objects.

        What per-map caches of prepared structures (:mod:`planners.anyangle.polyanya`,
        :mod:`planners.anyangle.visgraph`) are keyed by; computed once per geometry."""
        grid = np.asarray(self.grid, dtype=bool)
        digest = hashlib.blake2b(np.packbits(grid).tobytes(), digest_size=16)  # a bit a cell: 6x faster
        digest.update(repr(grid.shape).encode())
        return digest.hexdigest(), self.clearance

    # ------------------------------------------------------------ connectivity

    @cached_property
    def _labels(self) -> NDArray[np.int32]:
        """4-connected components of free elementary rectangles.

        Free rectangles that share an edge are joined through it; rectangles meeting
        only at a corner are not (that corner is a pinch point), so these components
        are exactly the components of the free space. With shared regions (a mesh's
        polygons) they are read off those, numbered as :meth:`component` numbers them.
        """
        if self._regions is not None:
            regions, comp = np.asarray(self._regions[0]), self._regions[1]
            return np.where(regions >= 0, comp[np.maximum(regions, 0)] + 1, 0).astype(np.int32)
        labels, _ = ndimage.label(~self.covered)
        return labels

    def share_regions(self, regions: VersionedGrid | NDArray[np.int32], region_component: NDArray[np.int32]) -> None:
        """Answer connectivity from a decomposition of the free space built anyway (a navigation
        mesh: ``regions[j, i]`` the polygon holding free rectangle ``(j, i)``, -1 where covered, and
        ``region_component`` each polygon's component), instead of labelling every rectangle again.

        A lookup per query instead of a labelling of the map (tens of ms on 1024² maps, and
        again for each new version of a map). Only the first decomposition counts, and none once
        labels exist: a label read earlier keeps its meaning (matrices compare labels later)."""
        if self._regions is None and "_labels" not in self.__dict__ and regions.shape == self.covered.shape:
            self._regions = (regions, region_component)

    def _label_at(self, j: int, i: int) -> int:
        """The component label of free rectangle ``(j, i)`` (0: covered)."""
        if self._regions is not None and "_labels" not in self.__dict__:
            regions, comp = self._regions
            r = int(regions[j, i])
            return 0 if r < 0 else int(comp[r]) + 1
        return int(self._labels[j, i])

    def component(self, point: ArrayLike) -> int:
        """Label of the free-space component holding a free point (0 if blocked)."""
        pt = np.asarray(point, dtype=float).reshape(1, 2)
        if not self.points_free(pt)[0]:
            return 0
        xl, xh, _ = kernels.locate(float(pt[0, 0]), self.xs, TOL)
        yl, yh, _ = kernels.locate(float(pt[0, 1]), self.ys, TOL)
        for yy in (yl, yh):
            for xx in (xl, xh):
                label = self._label_at(yy, xx)
                if label:
                    return label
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
