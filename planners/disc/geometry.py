"""The feasibility judge of a round robot (../shared/DESIGN.md §1b): :class:`DiscGeometry`.

A point is free iff its Euclidean distance to every blocked cell's closed square is
``>= r`` (equal is touching, allowed) and it lies in the map bounds shrunk by ``r``; a
segment is free iff all its points are. Both are decided exactly by
:func:`planners.vehicles.footprint.disc_segment_free` (the capsule of the segment against
the blocked squares near it), with its tolerance of 1e-9 on distances; this class only
batches it (:mod:`planners.disc.kernels`) and gives it the interface of
:class:`planners.geometry.Geometry` that :func:`planners.api.plan`'s re-check, the endpoint
checks and the grid graph (:mod:`planners.grid.gridgraph`) read: ``points_free``,
``segments_free``, ``path_free``, ``in_bounds``, ``bounds``, ``connected``, ``grid`` and
``clearance`` (here ``r``: the grid graph's "near an obstacle" radius and its link radius
are valid bounds for a disc of radius ``r`` as for a square of half-width ``r``, since the
disc lies inside that square).

Connectivity. The components of the round robot's free space are not computed exactly.
:meth:`connected` answers with the square model of clearance ``d' = r/√2 − 1e-6``
(:attr:`outer`): a disc-free point is farther than ``d' + TOL`` (Chebyshev) from every
blocked square, so it is strictly free there and never a pinch point, and every disc-free
path is a path of that model too. So "not connected" is a proof (the pre-check never
refuses a reachable goal), while "connected" may be wrong in a passage narrower than the
disc; there the planners search and find nothing, and ``exact``, whose search is
complete, reports that no path exists.
"""

from __future__ import annotations

import hashlib
import math
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..geometry import Geometry
from ..geometry.kernels import as_points, as_segments
from ..vehicles.footprint import CollisionMap
from . import kernels

__all__ = ["DISC_TOL", "DiscGeometry"]

DISC_TOL = 1e-9
"""Distances within this of ``r`` count as touching (that of :func:`disc_segment_free`)."""

OUTER_MARGIN = 1e-6
"""How much smaller than ``r/√2`` the clearance of :attr:`DiscGeometry.outer` is."""


class DiscGeometry:
    """Exact free space of a disc of radius ``r > 0`` on one occupancy grid.

    Parameters
    ----------
    grid : (H, W) array of bool, ``grid[y, x]`` True where the cell is blocked.
    radius : the robot's radius ``r > 0`` in cell units.
    """

    def __init__(self, grid: NDArray[np.bool_], radius: float) -> None:
        grid = np.asarray(grid, dtype=bool)
        r = float(radius)
        if not (math.isfinite(r) and r > 0):
            raise ValueError(f"radius must be a finite number > 0, got {radius!r}")
        self.grid = grid
        self.radius = r
        self.clearance = r
        h, w = grid.shape
        self.bounds = (-0.5 + r, w - 0.5 - r, -0.5 + r, h - 0.5 - r)
        cmap = CollisionMap.build(grid)
        self.blocked = cmap.blocked
        self.dist = cmap.dist
        """Distance transform (cell centre to the nearest blocked centre): the quick accept."""

    # ------------------------------------------------------------------ points

    def points_free(self, points: ArrayLike) -> NDArray[np.bool_]:
        """True for each ``(x, y)`` point the disc may occupy (NaN is never free)."""
        return kernels.points_free_many(self.blocked, self.dist, self.radius, kernels_points(points))

    def in_bounds(self, points: ArrayLike) -> NDArray[np.bool_]:
        """True for each point inside the map bounds shrunk by ``r``."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        x0, x1, y0, y1 = self.bounds
        t = DISC_TOL
        with np.errstate(invalid="ignore"):
            return (pts[:, 0] >= x0 - t) & (pts[:, 0] <= x1 + t) & (pts[:, 1] >= y0 - t) & (pts[:, 1] <= y1 + t)

    def clearance_of(self, points: ArrayLike) -> NDArray[np.float64]:
        """Exact Euclidean distance from each point to the nearest blocked square (inf: none).

        Brute force over the blocked cells within the distance transform's bound; for
        messages and measurements, not for the search."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        ys, xs = np.nonzero(self.grid)
        out = np.full(len(pts), np.inf)
        if len(xs) == 0:
            return out
        for k, (px, py) in enumerate(pts):
            dx = np.maximum(np.abs(px - xs) - 0.5, 0.0)
            dy = np.maximum(np.abs(py - ys) - 0.5, 0.0)
            out[k] = float(np.sqrt(dx * dx + dy * dy).min())
        return out

    # ---------------------------------------------------------------- segments

    def segments_free(self, p: ArrayLike, q: ArrayLike) -> NDArray[np.bool_]:
        """True for each segment ``p[i] -> q[i]`` the disc can sweep (one point broadcasts)."""
        pp, qq = as_segments(p, q)
        return kernels.segments_free_many(self.blocked, self.dist, self.radius, pp, qq)

    def path_free(self, path: ArrayLike) -> bool:
        """True iff the polyline is feasible for the disc: every point of every segment."""
        pts = np.asarray(path, dtype=float).reshape(-1, 2)
        if len(pts) == 0:
            return False
        if len(pts) == 1:
            return bool(self.points_free(pts)[0])
        return bool(self.segments_free(pts[:-1], pts[1:]).all())

    # ------------------------------------------------------------ connectivity

    @cached_property
    def outer(self) -> Geometry:
        """The square model of clearance ``r/√2 − 1e-6``: its free space holds the disc's
        (see the module docstring), so its answers are necessary conditions."""
        return Geometry(self.grid, max(0.0, self.radius / math.sqrt(2.0) - OUTER_MARGIN))

    def connected(self, a: ArrayLike, b: ArrayLike) -> bool:
        """False only when no feasible path can join the free points a and b (see the module docstring)."""
        return bool(self.outer.connected(a, b))

    def fits_somewhere(self, points: ArrayLike = ()) -> bool:
        """Some point of the map is free for the disc: one of ``points``, a cell centre or a grid vertex.

        Sampled, so a False may be wrong where the disc fits only between the samples;
        :meth:`planners.problem.Problem.create` asks only after both endpoints were found
        blocked (a request it refuses either way), so a wrong False changes the code, never
        the outcome."""
        h, w = self.grid.shape
        if 2 * self.radius > min(w, h) + 2 * DISC_TOL:
            return False
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(pts) and self.points_free(pts).any():
            return True
        # quick: a centre whose distance-transform bound already clears r (and in the bounds)
        x0, x1, y0, y1 = self.bounds
        inner = self.dist[math.ceil(y0) : math.floor(y1) + 1, math.ceil(x0) : math.floor(x1) + 1]
        if inner.size and (inner - math.sqrt(0.5) >= self.radius).any():
            return True
        for off in (0.0, 0.5):
            ys, xs = np.mgrid[0:h, 0:w].astype(float) + off
            cand = np.column_stack([xs.ravel(), ys.ravel()])
            cand = cand[self.in_bounds(cand)]
            if len(cand) and self.points_free(cand).any():
                return True
        return False

    @cached_property
    def content_key(self) -> tuple[str, float]:
        """(digest of the grid marked as a disc model, radius): equal for equal maps and radii."""
        grid = np.asarray(self.grid, dtype=bool)
        digest = hashlib.blake2b(np.packbits(grid).tobytes(), digest_size=16)  # a bit a cell, as Geometry's
        digest.update(repr(grid.shape).encode() + b"disc")
        return digest.hexdigest(), self.radius


def kernels_points(points: ArrayLike) -> NDArray[np.float64]:
    """Points as a contiguous ``(n, 2)`` float array (what the kernels take)."""
    return as_points(points)
