"""The navigation mesh Polyanya searches: free space cut into convex (rectangular) polygons.

Free space (DESIGN.md §1) is the union of the free elementary rectangles of
:class:`planners.geometry.Geometry`, so it is a rectilinear polygonal domain. The mesh:

1. joins each row's maximal run of free rectangles into one strip;
2. stacks strips of consecutive rows that span exactly the same columns into one
   rectangle (a polygon; convex, which is all Polyanya needs);
3. lists each polygon's vertices counter-clockwise, splitting its sides wherever the
   polygon across them changes (T-junctions), so every edge faces exactly one
   neighbour or is a wall (-1).

Rectangles that touch only at a corner (a pinch point) are never neighbours: an edge
is shared only along a segment of positive length, so the search cannot pass a pinch.

Convex corners of the obstacle union (one of the four rectangles around a line
crossing covered) are the only points a shortest path bends at; each gets an id, the
quadrant its covered rectangle lies in (0 NE, 1 NW, 2 SW, 3 SE) and the polygon of each
free quadrant, which is what the search needs to turn round it.

Built with one pass of compiled loops over the rectangles (linear in their number).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy import ndimage

from ..geometry import Geometry

__all__ = ["Mesh", "build_mesh"]


@dataclass
class Mesh:
    """Plain arrays of one map's mesh at one clearance (see the module docstring).

    Polygon ``p``'s vertices are slots ``pstart[p] .. pstart[p+1]-1`` of ``vx``, ``vy``
    (counter-clockwise); slot ``k``'s edge runs to the next slot (cyclically) and faces
    polygon ``enbr[k]`` (-1: wall); ``vcorner[k]`` is the convex-corner id at the slot or -1.
    ``rect_poly[j, i]`` is the polygon holding elementary rectangle ``(j, i)`` (-1 covered).
    """

    xs: NDArray[np.float64]
    ys: NDArray[np.float64]
    rect_poly: NDArray[np.int32]
    pbox: NDArray[np.float64]
    pstart: NDArray[np.int64]
    vx: NDArray[np.float64]
    vy: NDArray[np.float64]
    vcorner: NDArray[np.int32]
    enbr: NDArray[np.int32]
    cx: NDArray[np.float64]
    cy: NDArray[np.float64]
    cquad: NDArray[np.int8]
    cpoly: NDArray[np.int32]
    covered: NDArray[np.bool_]
    pcomp: NDArray[np.int32]
    """Free-space component of each polygon (start and goal in different ones: no path)."""
    max_degree: int
    """Most vertices of one polygon (bounds the successors of one expansion)."""
    build_s: float = 0.0

    @property
    def n_polygons(self) -> int:
        return len(self.pstart) - 1

    @property
    def n_corners(self) -> int:
        return len(self.cx)

    @property
    def nbytes(self) -> int:
        return int(sum(getattr(self, f).nbytes for f in (
            "xs", "ys", "rect_poly", "pbox", "pstart", "vx", "vy", "vcorner", "enbr", "cx", "cy", "cquad", "cpoly",
            "covered", "pcomp")))


@njit(cache=True, nogil=True)
def _polygons(free):  # type: ignore[no-untyped-def]
    """Rectangle -> polygon ids and each polygon's column / row range ``(a, b, jb, jt)``."""
    ny, nx = free.shape
    rect_poly = np.full((ny, nx), -1, dtype=np.int32)
    run_end = np.zeros((ny, nx), dtype=np.int32)  # for a run's first rectangle: its last column
    box = np.empty((16, 4), dtype=np.int64)
    n = 0
    for j in range(ny):
        i = 0
        while i < nx:
            if not free[j, i]:
                i += 1
                continue
            a = i
            while i + 1 < nx and free[j, i + 1]:
                i += 1
            b = i
            run_end[j, a] = b
            p = -1
            if j > 0 and free[j - 1, a] and (a == 0 or not free[j - 1, a - 1]) and run_end[j - 1, a] == b:
                p = rect_poly[j - 1, a]  # the strip below spans the same columns: extend its polygon
                box[p, 3] = j
            else:
                if n == box.shape[0]:
                    grown = np.empty((2 * n, 4), dtype=np.int64)
                    grown[:n] = box
                    box = grown
                p = n
                box[p, 0], box[p, 1], box[p, 2], box[p, 3] = a, b, j, j
                n += 1
            for k in range(a, b + 1):
                rect_poly[j, k] = p
            i += 1
    return rect_poly, box[:n].copy()


@njit(cache=True, nogil=True)
def _side(rect_poly, p, fixed, lo, hi, step, horizontal, vj, vi, nb_out, cnt):  # type: ignore[no-untyped-def]
    """Walk one side: append the slot at its start and one at every change of neighbour.

    ``horizontal``: the side runs along a row line; the neighbour rectangles lie in row
    ``fixed`` and columns ``lo, lo+step, .., hi``. Slot line indices: for a side walked
    east, the vertex before column k is at x-line k-1; walked west, after column k at x-line k.
    """
    prev = -2
    k = lo
    while True:
        nb = rect_poly[fixed, k] if horizontal else rect_poly[k, fixed]
        if nb != prev:
            nb_out[cnt] = nb
            line = k - 1 if step > 0 else k
            if horizontal:
                vi[cnt] = line
                vj[cnt] = -1  # filled by the caller (the side's own line)
            else:
                vj[cnt] = line
                vi[cnt] = -1
            cnt += 1
            prev = nb
        if k == hi:
            break
        k += step
    return cnt


@njit(cache=True, nogil=True)
def _vertices(rect_poly, box):  # type: ignore[no-untyped-def]
    """Counter-clockwise vertex slots (line indices) and edge neighbours of every polygon."""
    n = box.shape[0]
    cap = 8 * n + 16
    vi = np.empty(cap, dtype=np.int64)
    vj = np.empty(cap, dtype=np.int64)
    nb = np.empty(cap, dtype=np.int32)
    pstart = np.empty(n + 1, dtype=np.int64)
    cnt = 0
    for p in range(n):
        a, b, jb, jt = box[p, 0], box[p, 1], box[p, 2], box[p, 3]
        need = 2 * ((b - a + 1) + (jt - jb + 1)) + 4
        if cnt + need > vi.shape[0]:
            m = max(2 * vi.shape[0], cnt + need)
            vi2 = np.empty(m, dtype=np.int64)
            vj2 = np.empty(m, dtype=np.int64)
            nb2 = np.empty(m, dtype=np.int32)
            vi2[:cnt] = vi[:cnt]
            vj2[:cnt] = vj[:cnt]
            nb2[:cnt] = nb[:cnt]
            vi, vj, nb = vi2, vj2, nb2
        pstart[p] = cnt
        s = cnt
        cnt = _side(rect_poly, p, jb - 1, a, b, 1, True, vj, vi, nb, cnt)  # bottom, eastwards
        vj[s:cnt] = jb - 1
        s = cnt
        cnt = _side(rect_poly, p, b + 1, jb, jt, 1, False, vj, vi, nb, cnt)  # right, northwards
        vi[s:cnt] = b
        s = cnt
        cnt = _side(rect_poly, p, jt + 1, b, a, -1, True, vj, vi, nb, cnt)  # top, westwards
        vj[s:cnt] = jt
        s = cnt
        cnt = _side(rect_poly, p, a - 1, jt, jb, -1, False, vj, vi, nb, cnt)  # left, southwards
        vi[s:cnt] = a - 1
    pstart[n] = cnt
    return pstart, vi[:cnt].copy(), vj[:cnt].copy(), nb[:cnt].copy()


def build_mesh(geo: Geometry) -> Mesh:
    """The mesh of ``geo``'s free space (see the module docstring)."""
    import time

    t0 = time.perf_counter()
    cov = np.ascontiguousarray(geo.covered)
    rect_poly, box = _polygons(~cov)
    pstart, vi, vj, enbr = _vertices(rect_poly, box)
    xs, ys = geo.xs, geo.ys
    # Convex corners: line crossings (jy, ix) with exactly one of the four rectangles covered.
    quads = np.stack([cov[1:, 1:], cov[1:, :-1], cov[:-1, :-1], cov[:-1, 1:]])  # NE, NW, SW, SE of crossing (j, i)
    count = quads.sum(axis=0)
    cj, ci = np.nonzero(count == 1)
    cquad = np.argmax(quads[:, cj, ci], axis=0).astype(np.int8)
    corner_id = np.full(count.shape, -1, dtype=np.int32)
    corner_id[cj, ci] = np.arange(len(cj), dtype=np.int32)
    cpoly = np.stack([rect_poly[cj + 1, ci + 1], rect_poly[cj + 1, ci], rect_poly[cj, ci], rect_poly[cj, ci + 1]], axis=1)
    labels, _ = ndimage.label(~cov)
    pcomp = labels[box[:, 2], box[:, 0]].astype(np.int32) if len(box) else np.zeros(0, dtype=np.int32)
    pbox = np.column_stack([xs[box[:, 0] - 1], xs[box[:, 1]], ys[box[:, 2] - 1], ys[box[:, 3]]]) if len(box) else np.zeros((0, 4))
    return Mesh(
        xs=xs, ys=ys, rect_poly=rect_poly, pbox=np.ascontiguousarray(pbox), pstart=pstart,
        vx=np.ascontiguousarray(xs[vi]), vy=np.ascontiguousarray(ys[vj]), vcorner=corner_id[vj, vi].copy(),
        enbr=enbr, cx=np.ascontiguousarray(xs[ci]), cy=np.ascontiguousarray(ys[cj]), cquad=cquad,
        cpoly=np.ascontiguousarray(cpoly.astype(np.int32)), covered=cov, pcomp=pcomp,
        max_degree=int(np.diff(pstart).max()) if len(box) else 0, build_s=time.perf_counter() - t0,
    )
