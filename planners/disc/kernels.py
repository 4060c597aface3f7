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

__all__ = ["PIECE", "bitangent_candidates", "points_free_many", "segment_free", "segments_free_many"]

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


@njit(cache=True, nogil=True)
def _window_angle(ax, ay, t0):
    """Angle of the vector ``(ax, ay)`` relative to a window start, in ``[-π, π)``."""
    t = math.atan2(ay, ax) - t0 + math.pi
    return t - 2.0 * math.pi * math.floor(t / (2.0 * math.pi)) - math.pi


@njit(cache=True, nogil=True)
def _interval(lo, hi, i, psi, tol):
    """First free interval of circle ``i`` (rows of ``lo``/``hi``, NaN-padded) holding ``psi``; -1: none."""
    for k in range(lo.shape[1]):
        a = lo[i, k]
        if math.isnan(a):  # no more intervals
            break
        if psi >= a - tol and psi <= hi[i, k] + tol:
            return k
    return -1


@njit(cache=True, nogil=True)
def bitangent_candidates(i, sigma, r, cx, cy, theta0, wqx, wqy, lo, hi, tol):
    """The bitangents leaving corner circle ``i`` in orientation ``sigma`` whose two tangent
    points lie on free arcs (:mod:`planners.disc.exact`, ``_Prepared.leaving``; visibility not tested).

    Outer: ``a = r·rot(e, −σπ/2)`` at both ends, the orientation kept; inner (centres
    ``>= 2r`` apart): ``a = r·rot(e, −σβ)``, ``cos β = 2r/D``, arriving at ``c_j − a``, reversed.
    ``wqx``, ``wqy``: the signs of each window's quadrant, a quick superset test before the angles.
    Returns ``(to, sigma_to, psi, k, psi_to, k_to, src (m, 2), dst (m, 2))``."""
    n = cx.shape[0]
    to = np.empty(2 * n, dtype=np.int64)
    sig = np.empty(2 * n, dtype=np.int64)
    psi = np.empty(2 * n)
    kk = np.empty(2 * n, dtype=np.int64)
    psi_to = np.empty(2 * n)
    k_to = np.empty(2 * n, dtype=np.int64)
    src = np.empty((2 * n, 2))
    dst = np.empty((2 * n, 2))
    m = 0
    xi = cx[i]
    yi = cy[i]
    slack = 4.0 * tol * r
    for j in range(n):
        if j == i:
            continue
        dx = cx[j] - xi
        dy = cy[j] - yi
        d = math.sqrt(dx * dx + dy * dy)
        if d <= 0.0:
            continue
        ex = dx / d
        ey = dy / d
        for kind in range(2):
            if kind == 0:  # a quarter turn, written out
                ax = sigma * r * ey
                ay = -sigma * r * ex
                sj = sigma
            else:
                if d < 2.0 * r - 1e-12:
                    continue
                ang = -sigma * math.acos(min(1.0, 2.0 * r / d))
                c = math.cos(ang)
                s = math.sin(ang)
                ax = r * (c * ex - s * ey)
                ay = r * (s * ex + c * ey)
                sj = -sigma
            if ax * wqx[i] < -slack or ay * wqy[i] < -slack:
                continue  # outside circle i's window quadrant
            bx = ax if kind == 0 else -ax
            by = ay if kind == 0 else -ay
            if bx * wqx[j] < -slack or by * wqy[j] < -slack:
                continue  # the arrival point outside circle j's window
            p = _window_angle(ax, ay, theta0[i])
            k = _interval(lo, hi, i, p, tol)
            if k < 0:
                continue
            if kind == 0:
                qx = cx[j] + ax
                qy = cy[j] + ay
            else:
                qx = cx[j] - ax
                qy = cy[j] - ay
            q = _window_angle(qx - cx[j], qy - cy[j], theta0[j])
            kt = _interval(lo, hi, j, q, tol)
            if kt < 0:
                continue
            to[m] = j
            sig[m] = sj
            psi[m] = p
            kk[m] = k
            psi_to[m] = q
            k_to[m] = kt
            src[m, 0] = xi + ax
            src[m, 1] = yi + ay
            dst[m, 0] = qx
            dst[m, 1] = qy
            m += 1
    return to[:m], sig[:m], psi[:m], kk[:m], psi_to[:m], k_to[:m], src[:m], dst[:m]
