"""The compiled feasibility kernels: the one implementation of ../shared/DESIGN.md §1's test.

:class:`planners.geometry.Geometry` defines the model (its docstring says why the test
is exact) and calls these kernels for ``points_free`` / ``segments_free``; the planners
call them directly from their own compiled loops. Nothing else decides feasibility,
apart from :func:`planners.grid.thetastar.los_d0`, Theta*'s integer cell walk between cell
centres at ``d = 0`` (exact there, and tested against this test).

Arguments. A geometry enters a kernel as its arrays, always in this order:

* ``xs``, ``ys``: the line coordinates (``Geometry.xs``, ``Geometry.ys``), sorted;
* ``bx``, ``by``: the band edges ``line ± tol``, sorted (``Geometry.bands``);
* ``cov``: ``Geometry.covered`` (bool, or any integer type: nonzero is covered);
* ``tol``: ``geometry.TOL``, passed in rather than read as a global so that a kernel
  never holds a stale constant.

Check points. A segment ``p -> q`` is feasible iff ``p``, ``q`` and the points
``p + t (q - p)`` are free for ``t`` = 0, every parameter ``(e - p) / (q - p)`` where a
coordinate crosses a band edge ``e`` strictly between the ends, 1, and the midpoint of
each pair of consecutive parameters. The parameters of one axis are monotone in the
edge index, so merging the two axes' runs gives the sorted order without a sort (ties
give equal points). Same parameters, same operations: the answers do not depend on
how they are batched. The walk stops at the first blocked check point.

Speed without other answers. The walk steps each check point's search from the previous
one's (the same index as a fresh bisection), computes an axis's parameter only when that
axis advances, and reads the rectangles only for a check point classified unlike the last
free one (the point rule depends on the classification alone). Its answers, down to the
floats, equal those of the plain version: ``tests/planners/test_kernel_walk.py`` holds it
to a frozen copy of that version.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BACKOFF",
    "as_points",
    "as_segments",
    "bisect_left",
    "bisect_right",
    "feasible_prefix",
    "locate",
    "point_free",
    "points_free_many",
    "relocate",
    "relocate_many",
    "segment_free",
    "segments_free_many",
    "snap",
]

BACKOFF = 0.9
"""A cut move stops this far into the last free stretch before the obstacle (strictly inside it)."""


# ------------------------------------------------------------------------ inputs


def as_points(a: ArrayLike) -> NDArray[np.float64]:
    """``a`` as the C-contiguous float64 ``(N, 2)`` array the kernels are compiled for."""
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1, 2))


def as_segments(p: ArrayLike, q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Start and end points as two equal ``(N, 2)`` arrays; one point broadcasts against many.

    The kernels index ``q`` by ``p``'s rows without bounds checks, so the shapes must agree.
    """
    p, q = as_points(p), as_points(q)
    if p.shape != q.shape:
        p, q = (np.ascontiguousarray(a) for a in np.broadcast_arrays(p, q))
    return p, q


# ------------------------------------------------------------------------ search


@njit(cache=True, nogil=True)
def bisect_left(a: NDArray[np.float64], v: float) -> int:
    """``np.searchsorted(a, v, side="left")`` for one value."""
    lo = 0
    hi = a.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] < v:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, nogil=True)
def bisect_right(a: NDArray[np.float64], v: float) -> int:
    """``np.searchsorted(a, v, side="right")`` for one value (NaN goes last, as in numpy)."""
    lo = 0
    hi = a.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if v < a[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True, nogil=True, inline="always")
def _step_left(a: NDArray[np.float64], v: float, k: int) -> int:
    """:func:`bisect_left` for a finite ``v``, found by stepping from a hint ``0 <= k <= len(a)``.

    The same index: ``a`` is sorted, so ``a[i] < v`` holds exactly for a prefix, and the
    steps stop at its end from either side. Costs the distance from the hint.
    """
    n = a.shape[0]
    while k < n and a[k] < v:
        k += 1
    while k > 0 and a[k - 1] >= v:
        k -= 1
    return k


@njit(cache=True, nogil=True, inline="always")
def _near(c: float, lines: NDArray[np.float64], tol: float, k: int) -> tuple[int, bool]:
    """:func:`locate` given ``k = bisect_left(lines, c)``, as ``(low, on a line)``."""
    n = lines.shape[0]
    kl = min(max(k - 1, 0), n - 1)
    kr = min(max(k, 0), n - 1)
    dl = abs(c - lines[kl])
    dr = abs(c - lines[kr])
    if min(dl, dr) <= tol:
        return (kl if dl <= dr else kr), True
    return k, False


@njit(cache=True, nogil=True)
def locate(c: float, lines: NDArray[np.float64], tol: float) -> tuple[int, int, bool]:
    """Elementary interval(s) holding coordinate ``c``: ``(low, high, on a line)``.

    Interval ``k`` lies between ``lines[k-1]`` and ``lines[k]``; a coordinate within
    ``tol`` of line ``k`` touches intervals ``k`` and ``k + 1``.
    """
    lo, on = _near(c, lines, tol, bisect_left(lines, c))
    return lo, lo + 1 if on else lo, on


@njit(cache=True, nogil=True)
def snap(c: float, lines: NDArray[np.float64], tol: float) -> float:
    """``c`` moved onto the nearest line if it lies within ``tol`` of it."""
    k = bisect_left(lines, c)
    for i in (k - 1, k):
        if 0 <= i < lines.shape[0] and abs(c - lines[i]) <= tol:
            return lines[i]
    return c


# ------------------------------------------------------------------------ points


@njit(cache=True, nogil=True, inline="always")
def _class_free(xl: int, on_x: bool, yl: int, on_y: bool, cov: NDArray[Any]) -> bool:
    """The point rule for a finite point classified by :func:`_near` on both axes.

    Off a line the high interval is the low one, so the four rectangles of the rule
    collapse to one or two and only those are read; a pinch needs both lines.
    """
    a = cov[yl, xl] != 0
    if not on_x:
        return not (a and (not on_y or cov[yl + 1, xl] != 0))
    b = cov[yl, xl + 1] != 0
    if not on_y:
        return not (a and b)
    c = cov[yl + 1, xl] != 0
    e = cov[yl + 1, xl + 1] != 0
    if a and b and c and e:
        return False
    # a pinch point: only two diagonally opposite rectangles covered
    return not ((a and e and not b and not c) or (b and c and not a and not e))


@njit(cache=True, nogil=True)
def point_free(x: float, y: float, xs: NDArray[np.float64], ys: NDArray[np.float64], cov: NDArray[Any], tol: float) -> bool:
    """The point rule of the geometry module docstring (NaN and inf are never free)."""
    if not (np.isfinite(x) and np.isfinite(y)):
        return False
    xl, on_x = _near(x, xs, tol, bisect_left(xs, x))
    yl, on_y = _near(y, ys, tol, bisect_left(ys, y))
    return _class_free(xl, on_x, yl, on_y, cov)


@njit(cache=True, nogil=True)
def points_free_many(pts, xs, ys, cov, tol):
    """:func:`point_free` for each row of ``pts`` ``(N, 2)``."""
    out = np.empty(pts.shape[0], dtype=np.bool_)
    for i in range(pts.shape[0]):
        out[i] = point_free(pts[i, 0], pts[i, 1], xs, ys, cov, tol)
    return out


# ---------------------------------------------------------------------- segments


@njit(cache=True, nogil=True)
def _band_run(a: float, b: float, edges: NDArray[np.float64]) -> tuple[int, int]:
    """First index and number of the band edges strictly between ``a`` and ``b`` (none if equal)."""
    if a == b:
        return 0, 0
    i0 = bisect_right(edges, min(a, b))
    return i0, max(bisect_left(edges, max(a, b)) - i0, 0)


@njit(cache=True, nogil=True, inline="always")  # a call costs short segments (docs/algorithms.md, measurements)
def _walk_from(px, py, qx, qy, xs, ys, bx, by, cov, tol, kx, ky, fxl, fxo, fyl, fyo):
    """:func:`_walk` with search hints ``kx``, ``ky`` and a classification known free.

    ``kx``, ``ky`` are any indices into ``xs``, ``ys`` (``0..len``); each check point's
    :func:`bisect_left` is stepped from the previous one's (the same index). ``(fxl, fxo,
    fyl, fyo)`` is the :func:`_near` classification of a free point (``fxl = -1``: none);
    a check point classified the same is free (:func:`point_free` depends on nothing
    else), so its rectangles are read only when the classification changes. The
    parameters and check points are computed exactly as in the module docstring's order.
    """
    dx = qx - px
    dy = qy - py
    ix0, nx = _band_run(px, qx, bx)
    iy0, ny = _band_run(py, qy, by)
    # the edges in the order the walk meets them; an axis's parameter is computed when it advances
    ex, sx = (ix0, 1) if dx > 0 else (ix0 + nx - 1, -1)
    ey, sy = (iy0, 1) if dy > 0 else (iy0 + ny - 1, -1)
    tx = (bx[ex] - px) / dx if nx > 0 else 0.0
    ty = (by[ey] - py) / dy if ny > 0 else 0.0
    i = 0
    j = 0
    a = -1.0
    b = 0.0
    while True:
        last = False
        if i < nx and (j >= ny or tx <= ty):
            t = tx
            i += 1
            if i < nx:
                ex += sx
                tx = (bx[ex] - px) / dx
        elif j < ny:
            t = ty
            j += 1
            if j < ny:
                ey += sy
                ty = (by[ey] - py) / dy
        else:
            t = 1.0
            last = True
        for half in range(2):  # the midpoint (b + t) / 2, then t itself
            if half == 0:
                s = (b + t) / 2
            else:
                if t > b:
                    a = b
                    b = t
                s = t
            x = px + s * dx
            y = py + s * dy
            if not (np.isfinite(x) and np.isfinite(y)):
                return False, a, b
            kx = _step_left(xs, x, kx)
            ky = _step_left(ys, y, ky)
            xl, on_x = _near(x, xs, tol, kx)
            yl, on_y = _near(y, ys, tol, ky)
            if xl != fxl or on_x != fxo or yl != fyl or on_y != fyo:  # else free, like the known point
                if not _class_free(xl, on_x, yl, on_y, cov):
                    return False, a, b
                fxl, fxo, fyl, fyo = xl, on_x, yl, on_y
        if last:
            return True, a, b


@njit(cache=True, nogil=True, inline="always")
def _walk(px, py, qx, qy, xs, ys, bx, by, cov, tol):
    """Visit the check points of ``p -> q`` after ``t = 0`` in order, up to the first blocked one.

    ``p`` must be free (so ``t = 0``, the same point, is). Returns ``(clear, a, b)``:
    ``clear`` when every check point through ``t = 1`` is free; ``a < b`` the last two
    distinct parameters reached, so the open stretch between them is free (classification
    is constant there); ``a = -1`` when no parameter above 0 was reached.
    """
    # p is not taken as free here (a caller may break the contract): no classification is known
    return _walk_from(
        px, py, qx, qy, xs, ys, bx, by, cov, tol, bisect_left(xs, px), bisect_left(ys, py), -1, False, -1, False
    )


@njit(cache=True, nogil=True)
def segment_free(px, py, qx, qy, xs, ys, bx, by, cov, tol):
    """True iff the segment ``p -> q`` is feasible as a whole (see the module docstring)."""
    if not (np.isfinite(px) and np.isfinite(py)):
        return False
    kx = bisect_left(xs, px)
    ky = bisect_left(ys, py)
    xl, on_x = _near(px, xs, tol, kx)
    yl, on_y = _near(py, ys, tol, ky)
    if not (_class_free(xl, on_x, yl, on_y, cov) and point_free(qx, qy, xs, ys, cov, tol)):
        return False
    return _walk_from(px, py, qx, qy, xs, ys, bx, by, cov, tol, kx, ky, xl, on_x, yl, on_y)[0]


@njit(cache=True, nogil=True)
def segments_free_many(p, q, xs, ys, bx, by, cov, tol):
    """:func:`segment_free` for each pair of rows of ``p``, ``q`` ``(N, 2)``."""
    out = np.empty(p.shape[0], dtype=np.bool_)
    for k in range(p.shape[0]):
        out[k] = segment_free(p[k, 0], p[k, 1], q[k, 0], q[k, 1], xs, ys, bx, by, cov, tol)
    return out


# ------------------------------------------------------------ feasible prefixes


@njit(cache=True, nogil=True)
def feasible_prefix(px, py, qx, qy, xs, ys, bx, by, cov, tol):
    """Where the move ``p -> q`` from a free ``p`` must stop to stay feasible: ``(x, y, cut)``.

    ``q`` itself (``cut`` False) when the move is feasible. Otherwise a point inside the
    last free stretch of check parameters before the first blocked check point, at
    :data:`BACKOFF` of it (or its middle), so ``p -> result`` is feasible; a stop within
    ``tol`` of a grid line is put exactly on it when that stays feasible, so "touching"
    holds for any tolerance. ``p`` itself if no stretch qualifies.
    """
    clear, a, b = _walk(px, py, qx, qy, xs, ys, bx, by, cov, tol)
    if clear and point_free(qx, qy, xs, ys, cov, tol):
        return qx, qy, False
    if a >= 0.0:
        for frac in (BACKOFF, 0.5):
            t = a + frac * (b - a)
            rx = px + t * (qx - px)
            ry = py + t * (qy - py)
            if point_free(rx, ry, xs, ys, cov, tol):
                sx = snap(rx, xs, tol)
                sy = snap(ry, ys, tol)
                if (sx != rx or sy != ry) and segment_free(px, py, sx, sy, xs, ys, bx, by, cov, tol):
                    return sx, sy, True
                return rx, ry, True
    return px, py, True


@njit(cache=True, nogil=True)
def relocate(px, py, qx, qy, slide, xs, ys, bx, by, cov, tol):
    """MPSO*'s move ``p -> q`` relocated outside the obstacle (paper section 4.5).

    A blocked ``p`` stays where it is. A cut move stops at :func:`feasible_prefix`; with
    ``slide`` it then goes on by the rest of the move along x only or along y only
    (whichever goes farther), itself cut at the next contact: it slides along the face it
    met, so the result is reachable by two feasible segments.
    """
    if not point_free(px, py, xs, ys, cov, tol):
        return px, py
    rx, ry, cut = feasible_prefix(px, py, qx, qy, xs, ys, bx, by, cov, tol)
    if cut and slide:
        ax, ay, _ = feasible_prefix(rx, ry, qx, ry, xs, ys, bx, by, cov, tol)
        cx, cy, _ = feasible_prefix(rx, ry, rx, qy, xs, ys, bx, by, cov, tol)
        if abs(ax - rx) >= abs(cy - ry):
            return ax, ay
        return cx, cy
    return rx, ry


@njit(cache=True, nogil=True)
def relocate_many(p, q, slide, xs, ys, bx, by, cov, tol):
    """:func:`relocate` for each pair of rows of ``p``, ``q`` ``(N, 2)``."""
    out = np.empty_like(p)
    for k in range(p.shape[0]):
        out[k, 0], out[k, 1] = relocate(p[k, 0], p[k, 1], q[k, 0], q[k, 1], slide, xs, ys, bx, by, cov, tol)
    return out
