"""The plain arrays the exact planner's kernels read, and the point and segment tests on them.

Everything works on the elementary-rectangle grid of :mod:`planners.geometry`
(``xs``, ``ys``, ``covered``; rectangle ``(j, i)`` spans ``[xs[i-1], xs[i]] x
[ys[j-1], ys[j]]``; index 0 and the last index are the outside, always covered).
Line of sight is the shared exact test of :mod:`planners.geometry.kernels`; ``tol`` is passed
in rather than read as a global.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ...geometry import TOL, Geometry
from ...geometry.kernels import as_segments, segments_free_many
from ...support.arrays import parent_chain
from ...support.heap import heap_arrays

__all__ = ["CornerSearch", "GridArrays", "is_covered", "segments_free"]


class GridArrays:
    """The plain arrays the kernels read, built from a :class:`Geometry` (a few ms).

    Attributes
    ----------
    xs, ys : line coordinates; bx, by : band edges (lines +- TOL, sorted).
    cov : covered elementary rectangles, bool ``(len(ys)+1, len(xs)+1)`` (``Geometry.covered``).
    cx, cy : convex corner coordinates; ci, cj : their line indices.
    q0 : pseudo-angle where each corner's covered quadrant starts (0, 1, 2 or 3).
    cid : ``(len(ys), len(xs))`` int32, corner number at each line crossing or -1.
    """

    def __init__(self, geo: Geometry) -> None:
        self.xs = geo.xs
        self.ys = geo.ys
        self.bx, self.by = geo.bands
        self.cov = geo.covered
        corners = np.asarray(geo.convex_corners, dtype=np.float64).reshape(-1, 2)
        signs = np.asarray(geo.corner_blocked_direction, dtype=np.int64).reshape(-1, 2)
        self.cx = np.ascontiguousarray(corners[:, 0])
        self.cy = np.ascontiguousarray(corners[:, 1])
        # Corner coordinates are copied from xs/ys, so searchsorted finds them exactly.
        self.ci = np.searchsorted(self.xs, self.cx).astype(np.int64)
        self.cj = np.searchsorted(self.ys, self.cy).astype(np.int64)
        if len(corners) and not (np.array_equal(self.xs[self.ci], self.cx) and np.array_equal(self.ys[self.cj], self.cy)):
            raise AssertionError("convex corners do not lie on line crossings")  # pragma: no cover
        sx, sy = signs[:, 0], signs[:, 1]  # covered quadrant (+,+) -> 0, (-,+) -> 1, (-,-) -> 2, (+,-) -> 3
        self.q0 = np.where(sy > 0, np.where(sx > 0, 0.0, 1.0), np.where(sx < 0, 2.0, 3.0))
        self.cid = np.full((len(self.ys), len(self.xs)), -1, dtype=np.int32)
        self.cid[self.cj, self.ci] = np.arange(len(corners))
        self.tol = float(TOL)

    @property
    def n(self) -> int:
        return len(self.cx)

    def vertices(
        self, start: NDArray[np.float64], goal: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(x, y, q0)`` of a corner search's vertices: the corners, then the start (``n``) and the goal (``n + 1``)."""
        return (
            np.concatenate([self.cx, [start[0], goal[0]]]),
            np.concatenate([self.cy, [start[1], goal[1]]]),
            np.concatenate([self.q0, [0.0, 0.0]]),
        )


@dataclass
class CornerSearch:
    """The arrays of one A* over ``m`` vertices (corners, start ``m - 2``, goal ``m - 1``), in their initial state.

    ``hf, hh, hn, hpos`` are the open list (:func:`planners.support.heap.heap_arrays`).
    """

    g: NDArray[np.float64]
    parent: NDArray[np.int64]
    closed: NDArray[np.uint8]
    hf: NDArray[np.float64]
    hh: NDArray[np.float64]
    hn: NDArray[np.integer]
    hpos: NDArray[np.integer]

    @classmethod
    def of(cls, m: int) -> CornerSearch:
        return cls(np.full(m, np.inf), np.full(m, -1, dtype=np.int64), np.zeros(m, dtype=np.uint8), *heap_arrays(m))

    def path(self, vx: NDArray[np.float64], vy: NDArray[np.float64], start: NDArray[np.float64], goal: NDArray[np.float64]) -> NDArray[np.float64]:
        """The path the parent pointers hold from the start to the goal, ``[start, corners..., goal]``."""
        m = len(self.g)
        idx = parent_chain(self.parent, m - 1, m - 2)
        path = np.column_stack([vx[idx], vy[idx]])
        path[0], path[-1] = start, goal
        return path


def segments_free(arrays: GridArrays, p: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.bool_]:
    """:func:`planners.geometry.kernels.segment_free` over ``(N, 2)`` arrays (for tests and batch callers)."""
    p, q = as_segments(p, q)
    a = arrays
    return segments_free_many(p, q, a.xs, a.ys, a.bx, a.by, a.cov, a.tol)


@njit(cache=True)
def is_covered(j, i, cov):
    """True if rectangle ``(j, i)`` is covered; anything outside the map counts as covered."""
    if i <= 0 or j <= 0 or i >= cov.shape[1] - 1 or j >= cov.shape[0] - 1:
        return True
    return cov[j, i] != 0
