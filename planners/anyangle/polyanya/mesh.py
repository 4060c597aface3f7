"""The navigation mesh Polyanya searches: free space cut into convex (rectangular) polygons.

Free space (../shared/DESIGN.md §1) is the union of the free elementary rectangles of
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

from ...geometry import Geometry
from ...support.versioned import VersionedGrid
from .slots import SlotPool

__all__ = ["Mesh", "build_mesh"]


@dataclass
class Mesh:
    """Plain arrays of one map's mesh at one clearance (see the module docstring).

    Polygon ``p``'s vertices are slots ``slots[p, 0] .. slots[p, 1]-1`` of ``vx``, ``vy``
    (counter-clockwise); slot ``k``'s edge runs to the next slot (cyclically) and faces
    polygon ``enbr[k]`` (-1: wall); ``vcorner[k]`` is the convex-corner id at the slot or -1.
    ``rect_poly[j, i]`` is the polygon holding elementary rectangle ``(j, i)`` (-1 covered).
    The two map-sized grids (``rect_poly``, ``corner_at``) are :class:`VersionedGrid`: the
    meshes of a map's versions share them (:mod:`.repair`), so read them by cell or ``array()``.
    """

    xs: NDArray[np.float64]
    ys: NDArray[np.float64]
    rect_poly: VersionedGrid
    slots: NDArray[np.int64]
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
    pdead: NDArray[np.bool_]
    """Polygons outside the 2-core of the adjacency graph: pendant trees (dead ends)."""
    pparent: NDArray[np.int32]
    """For a dead polygon, its neighbour toward the core (-1 at the root of a tree component)."""
    max_degree: int
    """Most vertices of one polygon (bounds the successors of one expansion)."""
    box: NDArray[np.int64]
    """Each polygon's rectangles: columns ``a..b``, rows ``jb..jt`` (what :mod:`.repair` rewalks)."""
    corner_at: VersionedGrid
    """Convex-corner id at each line crossing ``(j, i)``, or -1 (what :mod:`.repair` renumbers)."""
    pool: SlotPool | None = None
    """The slot arrays ``vx`` .. ``enbr`` are this pool's, shared with the map's other versions (:mod:`.slots`)."""
    slot_bytes: int = 0
    """What this version added to its pool (a cache's accounting: the versions' sum is what the pools hold)."""
    build_s: float = 0.0
    repaired: bool = False
    """Made by :func:`~.repair.repair_mesh` from another version's mesh (False: built whole)."""

    @property
    def n_polygons(self) -> int:
        return len(self.slots)

    @property
    def n_corners(self) -> int:
        return len(self.cx)

    @property
    def nbytes(self) -> int:
        return int(sum(getattr(self, f).nbytes for f in (
            "xs", "ys", "rect_poly", "slots", "cx", "cy", "cquad", "cpoly",
            "covered", "pcomp", "pdead", "pparent", "box", "corner_at"))) + self.slot_bytes

    @property
    def degree(self) -> NDArray[np.int64]:
        """Each polygon's number of vertex slots (0: an empty id, see :mod:`.repair`)."""
        return self.slots[:, 1] - self.slots[:, 0]


@njit(cache=True, nogil=True)
def _polygons(cov):
    """Rectangle -> polygon ids and each polygon's column / row range ``(a, b, jb, jt)``."""
    ny, nx = cov.shape
    rect_poly = np.empty((ny, nx), dtype=np.int32)
    end_below = np.full(nx, -1, dtype=np.int32)  # previous row: last column of the run starting at i, else -1
    end_here = np.full(nx, -1, dtype=np.int32)
    box = np.empty((1024, 4), dtype=np.int64)
    n = 0
    for j in range(ny):
        i = 0
        while i < nx:
            if cov[j, i]:
                rect_poly[j, i] = -1
                i += 1
                continue
            a = i
            while i + 1 < nx and not cov[j, i + 1]:
                i += 1
            b = i
            end_here[a] = b
            if end_below[a] == b:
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
        for k in range(nx):  # the row becomes the one below; forget runs that do not start here
            end_below[k] = end_here[k]
            end_here[k] = -1
    return rect_poly, box[:n].copy()


@njit(cache=True, nogil=True)
def _corners(cov, rect_poly):
    """Convex corners: crossings with exactly one of their four rectangles covered.

    Returns their line indices, covered quadrant (0 NE, 1 NW, 2 SW, 3 SE), the polygon of
    each quadrant, and the crossing -> corner id map.
    """
    ny, nx = cov.shape[0] - 1, cov.shape[1] - 1  # crossings: (len(ys), len(xs))
    cid = np.full((ny, nx), -1, dtype=np.int32)
    n = 0
    for j in range(ny):
        for i in range(nx):
            k = np.int64(cov[j + 1, i + 1]) + cov[j + 1, i] + cov[j, i] + cov[j, i + 1]
            if k == 1:
                cid[j, i] = n
                n += 1
    ci = np.empty(n, dtype=np.int64)
    cj = np.empty(n, dtype=np.int64)
    quad = np.empty(n, dtype=np.int8)
    cpoly = np.empty((n, 4), dtype=np.int32)
    for j in range(ny):
        for i in range(nx):
            c = cid[j, i]
            if c < 0:
                continue
            ci[c], cj[c] = i, j
            rects = ((j + 1, i + 1), (j + 1, i), (j, i), (j, i + 1))  # NE, NW, SW, SE
            for q in range(4):
                rj, ri = rects[q]
                cpoly[c, q] = rect_poly[rj, ri]
                if cov[rj, ri]:
                    quad[c] = q
    return ci, cj, quad, cpoly, cid


@njit(cache=True, nogil=True)
def _components(slots, enbr):
    """Connected components of the polygon adjacency graph (= free-space components)."""
    n = slots.shape[0]
    comp = np.full(n, -1, dtype=np.int32)
    stack = np.empty(n, dtype=np.int64)
    label = 0
    for s in range(n):
        if comp[s] >= 0:
            continue
        comp[s] = label
        top = 1
        stack[0] = s
        while top > 0:
            top -= 1
            p = stack[top]
            for k in range(slots[p, 0], slots[p, 1]):
                q = enbr[k]
                if q >= 0 and comp[q] < 0:
                    comp[q] = label
                    stack[top] = q
                    top += 1
        label += 1
    return comp


@njit(cache=True, nogil=True)
def _side(rect_poly, p, fixed, lo, hi, step, horizontal, vj, vi, nb_out, cnt):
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
def _vertices(rect_poly, box):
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


@njit(cache=True, nogil=True)
def _live_degree(slots, enbr, dead, p):
    """How many neighbours of polygon ``p`` are not dead."""
    d = 0
    for k in range(slots[p, 0], slots[p, 1]):
        q = enbr[k]
        if q >= 0 and not dead[q]:
            d += 1
    return d


@njit(cache=True, nogil=True)
def _peel(slots, enbr, dead, parent, deg, stack, top):
    """Peel from the polygons on ``stack`` (``top`` of them, each of degree <= 1) until none is left.

    ``deg[p]`` is p's live degree, or -1 where not counted yet (counted when a peel first
    reaches p: a local restart, :mod:`.regions`, counts only what it reaches). A peeled
    polygon's parent is its last live neighbour (-1: none, the root of a tree component)."""
    while top > 0:
        top -= 1
        p = stack[top]
        if dead[p]:
            continue
        dead[p] = True
        for k in range(slots[p, 0], slots[p, 1]):
            q = enbr[k]
            if q < 0 or dead[q]:
                continue
            parent[p] = q
            if deg[q] < 0:
                deg[q] = _live_degree(slots, enbr, dead, q)  # p is dead already: not counted
            else:
                deg[q] -= 1
            if deg[q] <= 1:
                stack[top] = q
                top += 1


@njit(cache=True, nogil=True)
def _dead_ends(slots, enbr):
    """Peel polygons of degree <= 1 until none is left: what is peeled hangs off in trees.

    A shortest path between two points outside such a tree never enters it (the tree
    is simply connected and attached by one edge: the part inside could be replaced by
    the segment along that edge), so the search skips dead polygons unless the start
    or the goal lies in their tree.
    """
    n = slots.shape[0]
    dead = np.zeros(n, dtype=np.bool_)
    parent = np.full(n, -1, dtype=np.int32)
    deg = np.empty(n, dtype=np.int64)
    stack = np.empty(n, dtype=np.int64)
    top = 0
    for p in range(n):
        deg[p] = _live_degree(slots, enbr, dead, p)
        if deg[p] <= 1:
            stack[top] = p
            top += 1
    _peel(slots, enbr, dead, parent, deg, stack, top)
    return dead, parent


def build_mesh(geo: Geometry, orientation: str = "rows") -> Mesh:
    """The mesh of ``geo``'s free space (see the module docstring).

    ``orientation``: "rows" joins runs along rows first, "columns" along columns,
    "best" builds both and keeps the one with fewer polygons. On the bench maps the
    two differ by a few per cent in polygons and search effort, so the default skips
    the second build.
    """
    import time

    t0 = time.perf_counter()
    cov = np.ascontiguousarray(geo.covered)
    rect_poly, box = _polygons(cov)
    if orientation != "rows":
        rp_t, box_t = _polygons(np.ascontiguousarray(cov.T))
        if orientation == "columns" or len(box_t) < len(box):
            rect_poly, box = np.ascontiguousarray(rp_t.T), np.ascontiguousarray(box_t[:, [2, 3, 0, 1]])
    pstart, vi, vj, enbr = _vertices(rect_poly, box)
    slots = np.ascontiguousarray(np.column_stack([pstart[:-1], pstart[1:]]))
    xs, ys = geo.xs, geo.ys
    ci, cj, cquad, cpoly, corner_id = _corners(cov, rect_poly)
    pcomp = _components(slots, enbr)
    pdead, pparent = _dead_ends(slots, enbr)
    pool = SlotPool.exact(np.ascontiguousarray(xs[vi]), np.ascontiguousarray(ys[vj]), corner_id[vj, vi].copy(), enbr)
    return Mesh(
        xs=xs, ys=ys, rect_poly=VersionedGrid(rect_poly), slots=slots,
        vx=pool.vx, vy=pool.vy, vcorner=pool.vcorner, enbr=pool.enbr, pool=pool,
        slot_bytes=pool.capacity * SlotPool.SLOT_BYTES, cx=np.ascontiguousarray(xs[ci]), cy=np.ascontiguousarray(ys[cj]), cquad=cquad,
        cpoly=cpoly, covered=cov, pcomp=pcomp, pdead=pdead, pparent=pparent,
        max_degree=int(np.diff(pstart).max()) if len(box) else 0, box=np.ascontiguousarray(box, dtype=np.int64),
        corner_at=VersionedGrid(corner_id), build_s=time.perf_counter() - t0,
    )
