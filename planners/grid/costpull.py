"""Any-angle shortcuts that never raise a path's cost (../shared/DESIGN.md §1c).

Theta*'s line-of-sight shortcuts and the taut pass shorten a path; under a cost layer a
shorter path can be dearer (it cuts through the inflation a robot should keep out of).
With a cost layer, ``thetastar`` therefore starts from A*'s cost-optimal grid path and
keeps a shortcut only where it is feasible and cheaper: a shortest-path pass over the
path's own vertices (one cell apart), in which vertex ``j`` may be reached straight from
one of the vertices before it: each of the 16 before it, then sparser, out to :data:`WINDOW`. The original steps are always candidates,
so the result costs at most A*'s, i.e. at most the 8-connected optimum.

Most candidates cannot win, so each is tested cheapest first: its length (every factor
is at least 1, so the length bounds its cost from below), then its cost walked cell by
cell and dropped as soon as the part walked plus the length left reaches the best so
far, and only a cheaper one is checked for feasibility: first against
:func:`roomy_cells` (a byte a sample), then, where that cannot tell, by the exact test.
Every test is exact or errs on the side of the exact test, so the DP's answer is that of
testing every candidate in full (nav2_warehouse, 30 pairs: 82 % fall to the length, the
feasibility of 92 % of the rest is decided by the cells; p95 155 → 23 ms). The candidates
of a vertex are tried farthest first: the cheapest way in is usually a long shortcut, and
once it is known the length bound drops most of the nearer ones (the warehouse's 30 bench
paths: p50 4.3 → 2.0 ms, p95 21 → 9.9 ms, the same costs).
"""

from __future__ import annotations

import itertools
import math
import threading
import weakref

import numba
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ..costs import _segment_cost_below, segment_keeps
from ..geometry import TOL, Geometry
from ..geometry.kernels import segment_free

__all__ = ["WINDOW", "cheapest_shortcuts", "densify", "roomy_cells"]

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


def roomy_cells(geo: Geometry) -> NDArray[np.uint8]:
    """1 on the cells whose every point is farther than ``d + ½`` from a blocked cell (max-norm,
    with ``d`` the clearance) and from the map's edge, with a margin: a robot square placed
    anywhere within one cell of such a centre is free (:func:`_samples_roomy`).

    A blocked cell's dilated square is ``d + ½`` from it, so a cell ``k`` cells (max-norm)
    from every blocked cell qualifies when ``k − 1 ≥ d + ½``; outside the map counts as
    blocked, as in the model. Built once per geometry (a cell a byte, freed with it).
    """
    with _ROOMY_LOCK:
        hit = _ROOMY.get(geo)
    if hit is None:
        r = math.ceil(geo.clearance + 1.5 + 1e-6) - 1  # blocked within r (max-norm): not roomy
        near = ndimage.maximum_filter(np.asarray(geo.grid, dtype=np.uint8), size=2 * r + 1, mode="constant", cval=1)
        hit = np.ascontiguousarray(near == 0, dtype=np.uint8)
        with _ROOMY_LOCK:
            _ROOMY[geo] = hit
    return hit


_ROOMY: weakref.WeakKeyDictionary[Geometry, NDArray[np.uint8]] = weakref.WeakKeyDictionary()
_ROOMY_LOCK = threading.Lock()


@numba.njit(cache=True, nogil=True)
def _samples_roomy(roomy, px, py, qx, qy):
    """True if ``p -> q`` is feasible by :func:`roomy_cells` alone (False: ask the exact test).

    Samples at most one cell apart (max-norm) put every point of the segment within ½ of
    a sample and so within 1 of the centre of the sample's cell; if all those cells are
    roomy, the robot square at every point is clear of every dilated obstacle.
    """
    h, w = roomy.shape
    m = max(1, math.ceil(max(abs(qx - px), abs(qy - py))))
    for k in range(m + 1):
        t = k / m
        x = math.floor(px + t * (qx - px) + 0.5)
        y = math.floor(py + t * (qy - py) + 0.5)
        if not (0 <= x < w and 0 <= y < h) or roomy[y, x] == 0:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _pass(pts, factors, window, roomy, xs, ys, bx, by, cov, tol, blocked, floor):
    n = pts.shape[0]
    best = np.full(n, np.inf)
    prev = np.full(n, -1, dtype=np.int64)
    best[0] = 0.0
    offs = _offsets(window)
    for j in range(1, n):
        qx, qy = pts[j, 0], pts[j, 1]
        best[j] = best[j - 1] + _segment_cost_below(factors, pts[j - 1, 0], pts[j - 1, 1], qx, qy, 0.0, np.inf, 1.0)
        prev[j] = j - 1
        for o in offs[:0:-1]:  # farthest first: a long shortcut found early bounds the rest by length
            i = j - o
            if i < 0:
                continue
            px, py = pts[i, 0], pts[i, 1]
            lim = best[j] - 1e-12
            if best[i] + math.sqrt((qx - px) ** 2 + (qy - py) ** 2) >= lim:
                continue  # every factor is at least 1: the length bounds the cost from below
            # the walk stops only on a bound clearly past lim (1e-9: its partial sums round)
            c = best[i] + _segment_cost_below(factors, px, py, qx, qy, best[i], lim + 1e-9 * (1.0 + abs(lim)), 1.0)
            if (
                c < lim
                and (_samples_roomy(roomy, px, py, qx, qy) or segment_free(px, py, qx, qy, xs, ys, bx, by, cov, tol))
                and segment_keeps(blocked, px, py, qx, qy, floor)
            ):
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


def cheapest_shortcuts(
    geo: Geometry,
    path: NDArray[np.float64],
    factors: NDArray[np.float64],
    window: int = WINDOW,
    floor: float = math.inf,
) -> NDArray[np.float64]:
    """``path`` (feasible) with the cheapest feasible shortcuts between its dense vertices, each
    keeping at least ``floor`` from every blocked cell (:func:`planners.costs.segment_keeps`)."""
    dense = densify(np.asarray(path, dtype=np.float64))
    bx, by = geo.bands
    f = np.ascontiguousarray(factors, dtype=np.float64)
    blocked = (
        np.ascontiguousarray(np.asarray(geo.grid, dtype=bool))
        if floor != math.inf
        else np.zeros((1, 1), dtype=np.bool_)
    )
    keep = _pass(
        dense, f, int(window), roomy_cells(geo), geo.xs, geo.ys, bx, by, geo.covered, TOL, blocked, float(floor)
    )
    return dense[keep]
