"""Any-angle shortcuts that never raise a path's cost (../shared/DESIGN.md §1c).

Theta*'s line-of-sight shortcuts and the taut pass shorten a path; under a cost layer a
shorter path can be dearer (it cuts through the inflation a robot should keep out of).
With a cost layer, ``thetastar`` therefore starts from A*'s cost-optimal grid path and
keeps a shortcut only where it is feasible and cheaper: a shortest-path pass over the
path's own vertices (one cell apart), in which vertex ``j`` may be reached straight from
one of the vertices before it: each of the 16 before it, then sparser, out to :data:`WINDOW`. The original steps are always candidates,
so the result costs at most A*'s, i.e. at most the 8-connected optimum.
"""

from __future__ import annotations

import itertools
import math

import numba
import numpy as np
from numpy.typing import NDArray

from ..costs import _segment_cost
from ..geometry import TOL, Geometry
from ..geometry.kernels import segment_free

__all__ = ["WINDOW", "cheapest_shortcuts", "densify"]

WINDOW = 384
"""How many vertices back (cells, on a dense grid path) a shortcut may reach."""


def densify(path: NDArray[np.float64]) -> NDArray[np.float64]:
    """The polyline with every segment cut into pieces at most one cell long."""
    pts = [path[:1]]
    for a, b in itertools.pairwise(path):
        k = max(1, math.ceil(float(np.abs(b - a).max()) - 1e-9))
        t = np.arange(1, k + 1)[:, None] / k
        pts.append(a + t * (b - a))
    return np.ascontiguousarray(np.vstack(pts))


@numba.njit(cache=True, nogil=True)
def _offsets(window):
    """1..16, then about 12 % apart up to ``window``: short shortcuts densely, long ones sparsely."""
    out = []
    k = 1
    while k <= window:
        out.append(k)
        k = k + 1 if k < 16 else int(k * 1.125) + 1
    return np.array(out, dtype=np.int64)


@numba.njit(cache=True, nogil=True)
def _pass(pts, factors, window, xs, ys, bx, by, cov, tol):
    n = pts.shape[0]
    best = np.full(n, np.inf)
    prev = np.full(n, -1, dtype=np.int64)
    best[0] = 0.0
    offs = _offsets(window)
    for j in range(1, n):
        qx, qy = pts[j, 0], pts[j, 1]
        best[j] = best[j - 1] + _segment_cost(factors, pts[j - 1, 0], pts[j - 1, 1], qx, qy)
        prev[j] = j - 1
        for o in offs[1:]:
            i = j - o
            if i < 0:
                break
            px, py = pts[i, 0], pts[i, 1]
            if best[i] + math.sqrt((qx - px) ** 2 + (qy - py) ** 2) >= best[j] - 1e-12:
                continue  # every factor is at least 1: the length bounds the cost from below
            c = best[i] + _segment_cost(factors, px, py, qx, qy)
            if c < best[j] - 1e-12 and segment_free(px, py, qx, qy, xs, ys, bx, by, cov, tol):
                best[j] = c
                prev[j] = i
    keep = []
    j = n - 1
    while j >= 0:
        keep.append(j)
        j = prev[j]
    out = np.empty(len(keep), dtype=np.int64)
    for k in range(len(keep)):
        out[k] = keep[len(keep) - 1 - k]
    return out


def cheapest_shortcuts(geo: Geometry, path: NDArray[np.float64], factors: NDArray[np.float64], window: int = WINDOW) -> NDArray[np.float64]:
    """``path`` (feasible) with the cheapest feasible shortcuts between its dense vertices."""
    dense = densify(np.asarray(path, dtype=np.float64))
    bx, by = geo.bands
    keep = _pass(dense, np.ascontiguousarray(factors, dtype=np.float64), int(window), geo.xs, geo.ys, bx, by, geo.covered, TOL)
    return dense[keep]
