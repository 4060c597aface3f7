"""Local repair of a navigation mesh after a few cells change (a map version, issue 24 item 3).

A change of a few cells only touches the polygons around it, so rebuilding the whole mesh
(:func:`~.mesh.build_mesh`, linear in the map) does work the change never needed. As in van
Toll et al. (2012, dynamic navigation meshes), the repair:

1. takes the elementary rectangles whose cover changed (their bounding box, the *change*);
2. cuts the polygons that cross the change's rows and reach its columns (one column either
   side: a freed cell joins the runs beside it) at those rows: their parts above and below
   stay, and their part inside, with the change, is cut into new rectangles by the build's
   own rule, in those rows only;
3. gives the new polygons the ids of polygons that vanished (empty polygons, no vertices,
   fill what is left over, and the next repair takes them first), so no other polygon is
   renumbered;
4. walks again the sides of the polygons in and around the rows cut (their T-junctions and
   neighbours changed), recomputes the convex corners on the crossings the change reaches
   (ids of removed corners are reused the same way) and the quadrant polygons of the corners
   around what was cut, and appends the walked vertex lists to the slots the parent shares
   (:mod:`.slots`);
5. updates the components and the dead-end trees around the polygons whose edges changed
   (:mod:`.regions`).

The mesh differs from a full build's (other rectangles), the free space it decomposes does
not, so every query answers the same optimum. When the region is most of the map, or the
empty polygons pile up, a full build is cheaper and :func:`repair_mesh` does that instead.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ...geometry import Geometry
from .mesh import Mesh, _polygons, _side, build_mesh
from .regions import update_components, update_dead_ends
from .slots import place

__all__ = ["repair_mesh"]

MAX_SHARE = 0.25
"""Rebuild instead when the rows to cut again hold more than this share of the rectangles."""
MAX_EMPTY_SHARE = 0.25
"""Rebuild instead when empty polygon ids would exceed this share of the polygons."""


@njit(cache=True, nogil=True)
def _paint(region, box, polys, x0, y0):
    """Mark the rectangles of ``polys`` in ``region`` (window coordinates from ``x0``, ``y0``)."""
    for p in polys:
        region[box[p, 2] - y0 : box[p, 3] - y0 + 1, box[p, 0] - x0 : box[p, 1] - x0 + 1] = True


@njit(cache=True, nogil=True)
def _walk(rect_poly, box, polys):
    """Vertex slots and edge neighbours of ``polys`` only, as :func:`~.mesh._vertices` lists them."""
    total = 0
    for p in polys:
        total += 2 * ((box[p, 1] - box[p, 0] + 1) + (box[p, 3] - box[p, 2] + 1)) + 4
    vi = np.empty(total, dtype=np.int64)
    vj = np.empty(total, dtype=np.int64)
    nb = np.empty(total, dtype=np.int32)
    start = np.empty(len(polys) + 1, dtype=np.int64)
    cnt = 0
    for k in range(len(polys)):
        p = polys[k]
        a, b, jb, jt = box[p, 0], box[p, 1], box[p, 2], box[p, 3]
        start[k] = cnt
        s = cnt
        cnt = _side(rect_poly, p, jb - 1, a, b, 1, True, vj, vi, nb, cnt)
        vj[s:cnt] = jb - 1
        s = cnt
        cnt = _side(rect_poly, p, b + 1, jb, jt, 1, False, vj, vi, nb, cnt)
        vi[s:cnt] = b
        s = cnt
        cnt = _side(rect_poly, p, jt + 1, b, a, -1, True, vj, vi, nb, cnt)
        vj[s:cnt] = jt
        s = cnt
        cnt = _side(rect_poly, p, a - 1, jt, jb, -1, False, vj, vi, nb, cnt)
        vi[s:cnt] = a - 1
    start[len(polys)] = cnt
    return start, vi[:cnt], vj[:cnt], nb[:cnt]


@njit(cache=True, nogil=True)
def _corner_quadrants(cov, rect_poly, corner_at, cpoly, j0, j1, i0, i1):
    """Refresh the quadrant polygons of the corners on crossings ``j0..j1`` x ``i0..i1``."""
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            c = corner_at[j, i]
            if c >= 0:
                cpoly[c, 0] = rect_poly[j + 1, i + 1]
                cpoly[c, 1] = rect_poly[j + 1, i]
                cpoly[c, 2] = rect_poly[j, i]
                cpoly[c, 3] = rect_poly[j, i + 1]


def _changed_box(
    cov: NDArray[np.bool_], old: NDArray[np.bool_], window: tuple[int, int, int, int] | None = None
) -> tuple[int, int, int, int] | None:
    """Rows ``r0..r1`` and columns ``c0..c1`` of every rectangle whose cover differs (None: none).

    ``window`` (rows ``j0..j1``, columns ``i0..i1``) holds every rectangle that may differ: only
    it is compared. Without one the rows come first, comparing the two maps eight bytes at a
    time (a change touches few rows, and a map-sized boolean temporary cost more than the rest
    of a small repair's set-up)."""
    if window is not None:
        j0, j1, i0, i1 = window
    else:
        a, b = np.ascontiguousarray(cov).reshape(-1), np.ascontiguousarray(old).reshape(-1)
        n8 = a.size // 8 * 8
        words = np.flatnonzero(a[:n8].view(np.uint64) != b[:n8].view(np.uint64))
        tail = np.flatnonzero(a[n8:] != b[n8:]) + n8
        if len(words) == 0 and len(tail) == 0:
            return None
        first = int(words[0]) * 8 if len(words) else int(tail[0])
        last = int(tail[-1]) if len(tail) else int(words[-1]) * 8 + 7
        nx = cov.shape[1]
        j0, j1, i0, i1 = first // nx, last // nx, 0, nx - 1
    diff = cov[j0 : j1 + 1, i0 : i1 + 1] != old[j0 : j1 + 1, i0 : i1 + 1]
    rows, cols = np.flatnonzero(diff.any(axis=1)), np.flatnonzero(diff.any(axis=0))
    if len(rows) == 0:
        return None
    return j0 + int(rows[0]), j0 + int(rows[-1]), i0 + int(cols[0]), i0 + int(cols[-1])


def _rectangles_of_cells(geo: Geometry, cells: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """Rows and columns ``(j0, j1, i0, i1)`` of the elementary rectangles whose cover the cells
    ``x0..x1, y0..y1`` (``cells = (x0, y0, x1, y1)``) can change: those within the clearance of
    them, one more each side (a rectangle ``i`` spans the lines ``xs[i-1] .. xs[i]``)."""
    x0, y0, x1, y1 = cells
    d = geo.clearance
    i0 = int(np.searchsorted(geo.xs, x0 - 0.5 - d, "right")) - 1
    i1 = int(np.searchsorted(geo.xs, x1 + 0.5 + d, "left")) + 1
    j0 = int(np.searchsorted(geo.ys, y0 - 0.5 - d, "right")) - 1
    j1 = int(np.searchsorted(geo.ys, y1 + 0.5 + d, "left")) + 1
    return max(j0, 0), min(j1, len(geo.ys)), max(i0, 0), min(i1, len(geo.xs))


def _take_ids(free: NDArray[np.int64], need: int, n: int) -> NDArray[np.int64]:
    """``need`` ids: the lowest free ones first, then new ones from ``n`` up."""
    if need <= len(free):
        return free[:need]
    return np.concatenate([free, np.arange(n, n + need - len(free), dtype=np.int64)])


def _grown(a: NDArray[Any], n: int, fill: Any) -> NDArray[Any]:
    """A copy of ``a`` with ``n`` rows (new rows set to ``fill``)."""
    out = np.empty((n,) + a.shape[1:], dtype=a.dtype)
    k = min(n, len(a))
    out[:k] = a[:k]
    out[k:] = fill
    return out


def repair_mesh(old: Mesh, geo: Geometry, cells: tuple[int, int, int, int] | None = None) -> Mesh:
    """The mesh of ``geo``, made from ``old`` (the mesh of the same map before a change) by local repair.

    ``geo`` must have the same lines as ``old`` (same map size and clearance); otherwise, and
    when the change reaches most of the map, this is :func:`~.mesh.build_mesh`. The old mesh is
    not modified (its map version keeps planning on it); its two map-sized grids share their
    buffers with the new mesh's (:class:`~planners.support.versioned.VersionedGrid`), so the
    repair writes only the cells it changes instead of copying megabytes.

    ``cells`` ``(x0, y0, x1, y1)``, when given, bounds every grid cell that differs from the old
    mesh's map (what a PATCH knows): only the rectangles around it are compared, instead of
    the two maps whole (2 MB read on a 1024² map)."""
    t0 = time.perf_counter()
    cov = np.ascontiguousarray(geo.covered)
    if (
        cov.shape != old.covered.shape
        or not np.array_equal(geo.xs, old.xs)
        or not np.array_equal(geo.ys, old.ys)
        or old.n_polygons == 0
    ):
        return build_mesh(geo)
    reach = None if cells is None else _rectangles_of_cells(geo, cells)
    box_changed = _changed_box(cov, old.covered, reach)
    if box_changed is None:
        return old
    r0, r1, c0, c1 = box_changed

    box, counts = old.box, old.degree
    hit = (counts > 0) & (box[:, 2] <= r1) & (box[:, 3] >= r0) & (box[:, 0] <= c1 + 1) & (box[:, 1] >= c0 - 1)
    removed = np.flatnonzero(hit)
    x0 = min(c0, int(box[removed, 0].min())) if len(removed) else c0
    x1 = max(c1, int(box[removed, 1].max())) if len(removed) else c1
    if (x1 - x0 + 1) * (r1 - r0 + 1) > MAX_SHARE * cov.size:
        return build_mesh(geo)

    # 2. the polygons across the change's rows are cut there: their parts outside those rows stay
    # (the larger one keeps the id); their part inside, with the change, is cut anew by the build's rule
    new_box_rows: list[tuple[int, int, int]] = []  # (polygon, bottom row, top row) of the parts that stay
    moved: list[tuple[int, int, int, int, int]] = []  # (old id, a, b, bottom, top) of parts that need an id
    gone_polys: list[int] = []
    for p in removed.tolist():
        a, b, jb, jt = (int(v) for v in box[p])
        parts = [(lo, hi) for lo, hi in ((jb, r0 - 1), (r1 + 1, jt)) if lo <= hi]
        if not parts:
            gone_polys.append(p)
            continue
        parts.sort(key=lambda part: part[1] - part[0], reverse=True)
        new_box_rows.append((p, *parts[0]))
        if len(parts) == 2:
            moved.append((p, a, b, *parts[1]))
    band = np.empty((len(removed), 4), dtype=np.int64)
    band[:] = box[removed]
    band[:, 2], band[:, 3] = np.maximum(band[:, 2], r0), np.minimum(band[:, 3], r1)
    region = np.zeros((r1 - r0 + 1, x1 - x0 + 1), dtype=np.bool_)
    _paint(region, band, np.arange(len(band), dtype=np.int64), x0, r0)
    region[:, c0 - x0 : c1 - x0 + 1] = True
    local_poly, local_box = _polygons(np.ascontiguousarray(cov[r0 : r1 + 1, x0 : x1 + 1] | ~region))

    # 3. ids: empty ones and those of polygons wholly inside the rows first, then new ones
    n_old = old.n_polygons
    free = np.union1d(np.flatnonzero(counts == 0), np.array(gone_polys, dtype=np.int64)).astype(np.int64)
    taken = _take_ids(free, len(local_box) + len(moved), n_old)
    ids, moved_ids = taken[: len(local_box)], taken[len(local_box) :]
    n = max(n_old, int(taken.max()) + 1 if len(taken) else n_old)
    empty = np.setdiff1d(free, taken)
    if len(empty) > MAX_EMPTY_SHARE * n and len(empty) > 64:
        return build_mesh(geo)
    new_box = _grown(box, n, 0)
    new_box[ids] = local_box + np.array([x0, x0, r0, r0])
    for p, lo, hi in new_box_rows:
        new_box[p, 2], new_box[p, 3] = lo, hi
    # the two map-sized grids are edited in their shared buffers (the parent keeps its values
    # there, see VersionedGrid), inside the boxes written: the rows cut, the parts given a new id
    # and the crossings around the change
    last_j, last_i = cov.shape[0] - 2, cov.shape[1] - 2
    cj0, cj1 = max(r0 - 1, 0), min(r1, last_j)
    ci0, ci1 = max(c0 - 1, 0), min(c1, last_i)
    rect_boxes = [(r0, r1 + 1, x0, x1 + 1)] + [(lo, hi + 1, a, b + 1) for _, a, b, lo, hi in moved]
    with (
        old.rect_poly.edit(rect_boxes) as (rect_version, rect_poly),
        old.corner_at.edit([(cj0, cj1 + 1, ci0, ci1 + 1)]) as (corner_version, corner_at),
    ):
        window = rect_poly[r0 : r1 + 1, x0 : x1 + 1]
        held = local_poly[region]
        window[region] = np.where(held >= 0, ids[np.maximum(held, 0)], -1) if len(ids) else -1
        neighbours: list[NDArray[np.int32]] = []
        for q, (p, a, b, lo, hi) in zip(moved_ids.tolist(), moved, strict=True):
            new_box[q] = (a, b, lo, hi)
            rect_poly[lo : hi + 1, a : b + 1] = q
            neighbours.append(old.enbr[old.slots[p, 0] : old.slots[p, 1]])  # they face q now, not p

        # 4a. convex corners on the crossings whose rectangles changed: removed ones' ids reused
        block = corner_at[cj0 : cj1 + 1, ci0 : ci1 + 1]
        gone = block[block >= 0].astype(np.int64)
        quad = old.cquad.copy()
        quad[gone] = -1
        sub = cov[cj0 : cj1 + 2, ci0 : ci1 + 2].astype(np.int8)
        ne, nw, sw, se = sub[1:, 1:], sub[1:, :-1], sub[:-1, :-1], sub[:-1, 1:]
        jj, ii = np.nonzero(ne + nw + sw + se == 1)
        free_c = np.union1d(np.flatnonzero(old.cquad < 0), gone).astype(np.int64)
        cids = _take_ids(free_c, len(jj), old.n_corners)
        nc = max(old.n_corners, int(cids.max()) + 1 if len(cids) else 0)
        block[:] = -1
        block[jj, ii] = cids
        cx, cy = _grown(old.cx, nc, np.nan), _grown(old.cy, nc, np.nan)
        quad, cpoly = _grown(quad, nc, -1), _grown(old.cpoly, nc, -1)
        cx[cids], cy[cids] = geo.xs[ii + ci0], geo.ys[jj + cj0]
        quad[cids] = np.select([ne[jj, ii] == 1, nw[jj, ii] == 1, sw[jj, ii] == 1], [0, 1, 2], 3).astype(np.int8)
        # the corners around the rows cut and around the parts that took a new id see new polygons
        _corner_quadrants(cov, rect_poly, corner_at, cpoly, max(r0 - 1, 0), min(r1, last_j), max(x0 - 1, 0), min(x1, last_i))
        for _, a, b, lo, hi in moved:
            _corner_quadrants(cov, rect_poly, corner_at, cpoly, max(lo - 1, 0), min(hi, last_j), max(a - 1, 0), min(b, last_i))

        # 4b. the polygons in and around the rows cut walk their sides again; the rest keep their slots
        ring = rect_poly[max(r0 - 1, 0) : r1 + 2, max(x0 - 1, 0) : x1 + 2]
        redo = np.unique(np.concatenate([ring[ring >= 0], moved_ids, *neighbours]).astype(np.int64))
        redo = redo[redo >= 0]
        w_start, vi, vj, w_nb = _walk(rect_poly, new_box, redo)
        source = np.full(n, -1, dtype=np.int64)
        source[n_old:] = -2
        source[empty] = -2
        source[redo] = np.arange(len(redo))
        xs, ys = geo.xs, geo.ys
        assert old.pool is not None
        slots, pool, slot_bytes = place(old.slots, old.pool, source, w_start, xs[vi], ys[vj], corner_at[vj, vi], w_nb)

    # 5. components and dead ends, updated around the polygons whose edges changed
    changed_edges = np.concatenate([redo, empty]).astype(np.int64)
    pcomp = update_components(old.pcomp, slots, pool.enbr, changed_edges)
    pdead, pparent = update_dead_ends(old.pdead, old.pparent, slots, pool.enbr, changed_edges)
    return Mesh(
        xs=xs, ys=ys, rect_poly=rect_version, slots=slots, vx=pool.vx, vy=pool.vy, vcorner=pool.vcorner,
        enbr=pool.enbr, pool=pool, slot_bytes=slot_bytes, cx=cx, cy=cy, cquad=quad, cpoly=cpoly, covered=cov, pcomp=pcomp,
        pdead=pdead, pparent=pparent, max_degree=int((slots[:, 1] - slots[:, 0]).max()), box=new_box, corner_at=corner_version,
        build_s=time.perf_counter() - t0, repaired=True,
    )
