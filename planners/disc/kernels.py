"""Compiled loops of the round-robot model (../shared/DESIGN.md §1b).

The exact test itself is :func:`planners.vehicles.footprint.disc_segment_free` (the disc
swept along a segment against every blocked square near it, with the distance transform's
quick accept). That test loops over the segment's whole bounding box, so a long diagonal
segment costs the square of its length; :func:`segment_free` cuts it into pieces no longer
than :data:`PIECE` cells and tests each (the union of the pieces is the segment, so the
answer is the same, exactly), which makes the cost grow with the length instead.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..vehicles.footprint import disc_segment_free

__all__ = ["PIECE", "points_free_many", "segment_free", "segments_free_many"]

PIECE = 4.0
"""Longest piece, in cells, tested as one bounding box."""


@njit(cache=True, nogil=True)
def segment_free(blocked, dist, r, x0, y0, x1, y1):
    """The disc of radius ``r`` swept from ``(x0, y0)`` to ``(x1, y1)`` is free (exact)."""
    length = math.sqrt((x1 - x0) * (x1 - x0) + (y1 - y0) * (y1 - y0))
    if not math.isfinite(length):
        return False
    k = max(1, int(math.ceil(length / PIECE)))  # noqa: RUF046 - an int for numba's typing either way
    if k == 1:
        return disc_segment_free(blocked, dist, r, x0, y0, x1, y1)
    ax = x0
    ay = y0
    for j in range(1, k + 1):
        if j == k:
            bx = x1
            by = y1
        else:
            f = j / k
            bx = x0 + f * (x1 - x0)
            by = y0 + f * (y1 - y0)
        if not disc_segment_free(blocked, dist, r, ax, ay, bx, by):
            return False
        ax = bx
        ay = by
    return True


@njit(cache=True, nogil=True)
def segments_free_many(blocked, dist, r, p, q):
    """:func:`segment_free` for each segment ``p[i] -> q[i]`` (NaN is never free)."""
    n = p.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        out[i] = segment_free(blocked, dist, r, p[i, 0], p[i, 1], q[i, 0], q[i, 1])
    return out


@njit(cache=True, nogil=True)
def points_free_many(blocked, dist, r, pts):
    """Each point is free for the disc (NaN is never free)."""
    n = pts.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        out[i] = disc_segment_free(blocked, dist, r, pts[i, 0], pts[i, 1], pts[i, 0], pts[i, 1])
    return out
