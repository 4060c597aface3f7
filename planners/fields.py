"""Grid fields for the enhanced variants: geodesic distance to the goal, and a fast segment test.

The paper's MPSO* pulls particles toward the target along the straight line (eqs. 13-14),
which walks them into dead ends; the enhanced variants follow the descent of this field
instead, and the enhanced MGA* samples its initial paths from it. The field is the
8-connected octile distance on free cell centres (no corner cutting, clearance
respected: the MovingAI convention), computed by a compiled Dijkstra. Where a large
clearance leaves a passage without a free cell centre, :func:`rect_graph` gives the
same kind of field on the free elementary rectangles of the geometry, whose
connectivity is exactly the free space's.

A swarm checks a few dozen short segments per iteration. ``Geometry.segments_free`` is
exact but costs ~0.3 ms per call in numpy overhead whatever the batch size, which alone
would exceed a 5 ms budget; :class:`FastGeometry` runs the *same* test (same check
points, same floating-point operations, hence bit-identical answers, see
``tests/planners/test_mpso.py``) in a numba kernel, at about a microsecond per segment.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csr_matrix

from .geometry import TOL, Geometry

__all__ = [
    "MOVES",
    "DistanceField",
    "FastGeometry",
    "GridGraph",
    "distance_field",
    "grid_graph",
    "rect_graph",
]

SQRT2 = float(np.sqrt(2.0))
MOVES: tuple[tuple[int, int, float], ...] = (
    (1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
    (1, 1, SQRT2), (1, -1, SQRT2), (-1, 1, SQRT2), (-1, -1, SQRT2),
)
_DX = np.array([m[0] for m in MOVES], dtype=np.int64)
_DY = np.array([m[1] for m in MOVES], dtype=np.int64)

_BACKOFF = 0.9
"""Relocation stops this far into the last free stretch of a blocked move (DESIGN: strictly inside it)."""


# --------------------------------------------------------------------------- exact segment kernel
# These mirror Geometry.points_free / Geometry.segments_free operation for operation: a
# segment is feasible iff its endpoints and every check point are free, the check points
# being the parameters where a coordinate crosses a band ``line ± TOL`` and the midpoints
# between consecutive ones (see the geometry module docstring for why that is exact).


@nb.njit(cache=True, nogil=True)
def _bisect_left(a: Any, v: float) -> int:
    lo, hi = 0, a.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] < v:
            lo = mid + 1
        else:
            hi = mid
    return lo


@nb.njit(cache=True, nogil=True)
def _bisect_right(a: Any, v: float) -> int:
    lo, hi = 0, a.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if v < a[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@nb.njit(cache=True, nogil=True)
def _locate(c: float, lines: Any) -> tuple[int, int, bool]:
    n = lines.shape[0]
    k = _bisect_left(lines, c)
    kl = min(max(k - 1, 0), n - 1)
    kr = min(max(k, 0), n - 1)
    dl = abs(c - lines[kl])
    dr = abs(c - lines[kr])
    near = kl if dl <= dr else kr
    if min(dl, dr) <= TOL:
        return near, near + 1, True
    return k, k, False


@nb.njit(cache=True, nogil=True)
def _point_free(x: float, y: float, xs: Any, ys: Any, cov: Any) -> bool:
    if not (np.isfinite(x) and np.isfinite(y)):
        return False
    xl, xh, onx = _locate(x, xs)
    yl, yh, ony = _locate(y, ys)
    a = cov[yl, xl]
    b = cov[yl, xh]
    c = cov[yh, xl]
    e = cov[yh, xh]
    if a and b and c and e:
        return False
    # a pinch point: only two diagonally opposite rectangles covered
    return not (onx and ony and ((a and e and not b and not c) or (b and c and not a and not e)))


@nb.njit(cache=True, nogil=True)
def _crossings(a: float, b: float, edges: Any, out: Any) -> int:
    """Parameters t in increasing order where a + t (b - a) crosses a band edge strictly inside."""
    if a == b:
        return 0
    lo, hi = min(a, b), max(a, b)
    i0 = _bisect_right(edges, lo)
    i1 = _bisect_left(edges, hi)
    n = max(i1 - i0, 0)
    d = b - a
    for j in range(n):
        i = i0 + j if d > 0 else i1 - 1 - j
        out[j] = (edges[i] - a) / d
    return n


@nb.njit(cache=True, nogil=True)
def _segment_ts(px: float, py: float, qx: float, qy: float, bx: Any, by: Any, tx: Any, ty: Any, ts: Any) -> int:
    """Sorted check parameters 0, crossings..., 1 of one segment into ``ts``; returns their count."""
    nxc = _crossings(px, qx, bx, tx)
    nyc = _crossings(py, qy, by, ty)
    ts[0] = 0.0
    m = 1
    i = 0
    j = 0
    while i < nxc or j < nyc:  # merge of two increasing sequences == sorting them
        if j >= nyc or (i < nxc and tx[i] <= ty[j]):
            ts[m] = tx[i]
            i += 1
        else:
            ts[m] = ty[j]
            j += 1
        m += 1
    ts[m] = 1.0
    return m + 1


@nb.njit(cache=True, nogil=True)
def segment_free_one(px: float, py: float, qx: float, qy: float, xs: Any, ys: Any, cov: Any, bx: Any, by: Any, tx: Any, ty: Any, ts: Any) -> bool:
    """One segment of :meth:`FastGeometry.segments_free` (``tx``, ``ty``, ``ts`` are scratch buffers)."""
    if not (_point_free(px, py, xs, ys, cov) and _point_free(qx, qy, xs, ys, cov)):
        return False
    m = _segment_ts(px, py, qx, qy, bx, by, tx, ty, ts)
    for k in range(m):
        if k > 0:
            t = (ts[k] + ts[k - 1]) / 2
            if not _point_free(px + t * (qx - px), py + t * (qy - py), xs, ys, cov):
                return False
        t = ts[k]
        if not _point_free(px + t * (qx - px), py + t * (qy - py), xs, ys, cov):
            return False
    return True


@nb.njit(cache=True, nogil=True)
def scratch(bx: Any, by: Any) -> tuple[Any, Any, Any]:
    """Scratch buffers for :func:`segment_free_one` on a geometry with band edges ``bx``, ``by``."""
    return np.empty(bx.shape[0] + 1), np.empty(by.shape[0] + 1), np.empty(bx.shape[0] + by.shape[0] + 3)


@nb.njit(cache=True, nogil=True)
def _segments_free_kernel(p: Any, q: Any, xs: Any, ys: Any, cov: Any, bx: Any, by: Any) -> Any:
    n = p.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    tx, ty, ts = scratch(bx, by)
    for s in range(n):
        out[s] = segment_free_one(p[s, 0], p[s, 1], q[s, 0], q[s, 1], xs, ys, cov, bx, by, tx, ty, ts)
    return out


@nb.njit(cache=True, nogil=True)
def _prefix_one(px: float, py: float, qx: float, qy: float, xs: Any, ys: Any, cov: Any, bx: Any, by: Any, tx: Any, ty: Any, ts: Any) -> tuple[float, float, bool]:
    """Where the move p -> q (p free) must stop to stay feasible, and whether it was cut short."""
    m = _segment_ts(px, py, qx, qy, bx, by, tx, ty, ts)
    k_block = -1  # the first check parameter at or after which the move is blocked
    for k in range(m):
        if k > 0:
            t = (ts[k] + ts[k - 1]) / 2
            if not _point_free(px + t * (qx - px), py + t * (qy - py), xs, ys, cov):
                k_block = k - 1  # the open interval after ts[k-1] is blocked; ts[k-1] was free
                break
        t = ts[k]
        if not _point_free(px + t * (qx - px), py + t * (qy - py), xs, ys, cov):
            k_block = k  # ts[k] is blocked; the open interval before it was free
            break
    if k_block == -1:
        if _point_free(qx, qy, xs, ys, cov):
            return qx, qy, False
        k_block = m - 1
    # Classification is constant on open intervals between check parameters: stop inside
    # the last non-empty free one, near its far end, and verify that point.
    k = k_block
    while k > 0 and not ts[k] > ts[k - 1]:
        k -= 1
    if k > 0:
        for frac in (_BACKOFF, 0.5):
            t = ts[k - 1] + frac * (ts[k] - ts[k - 1])
            rx, ry = px + t * (qx - px), py + t * (qy - py)
            if _point_free(rx, ry, xs, ys, cov):
                # A stop within TOL of a grid line is put exactly on it (when that stays
                # feasible): "touching" then holds for any tolerance, not just ours.
                sx, sy = _snap(rx, xs), _snap(ry, ys)
                if (sx != rx or sy != ry) and segment_free_one(px, py, sx, sy, xs, ys, cov, bx, by, tx, ty, ts):
                    return sx, sy, True
                return rx, ry, True
    return px, py, True


@nb.njit(cache=True, nogil=True)
def _snap(c: float, lines: Any) -> float:
    """``c`` moved onto the nearest line if it lies within TOL of it."""
    k = _bisect_left(lines, c)
    for i in (k - 1, k):
        if 0 <= i < lines.shape[0] and abs(c - lines[i]) <= TOL:
            return lines[i]
    return c


@nb.njit(cache=True, nogil=True)
def relocate_one(
    px: float, py: float, qx: float, qy: float, slide: bool, xs: Any, ys: Any, cov: Any, bx: Any, by: Any, tx: Any, ty: Any, ts: Any
) -> tuple[float, float]:
    """One move of :meth:`FastGeometry.feasible_prefix` (``tx``, ``ty``, ``ts`` are scratch buffers)."""
    if not _point_free(px, py, xs, ys, cov):
        return px, py  # stays where it is
    rx, ry, cut = _prefix_one(px, py, qx, qy, xs, ys, cov, bx, by, tx, ty, ts)
    if cut and slide:
        # the rest of the move along the obstacle face: keep one component of it, the farther-going
        ax, ay, _ = _prefix_one(rx, ry, qx, ry, xs, ys, cov, bx, by, tx, ty, ts)
        bx_, by_, _ = _prefix_one(rx, ry, rx, qy, xs, ys, cov, bx, by, tx, ty, ts)
        if abs(ax - rx) >= abs(by_ - ry):
            return ax, ay
        return bx_, by_
    return rx, ry


@nb.njit(cache=True, nogil=True)
def _prefix_kernel(p: Any, q: Any, xs: Any, ys: Any, cov: Any, bx: Any, by: Any, slide: bool) -> Any:
    """Feasible end of each move p -> q (p free); with ``slide``, a cut move goes on along one axis."""
    n = p.shape[0]
    out = np.empty_like(p)
    tx, ty, ts = scratch(bx, by)
    for s in range(n):
        out[s, 0], out[s, 1] = relocate_one(p[s, 0], p[s, 1], q[s, 0], q[s, 1], slide, xs, ys, cov, bx, by, tx, ty, ts)
    return out


@nb.njit(cache=True, nogil=True)
def _points_free_kernel(pts: Any, xs: Any, ys: Any, cov: Any) -> Any:
    out = np.empty(pts.shape[0], dtype=np.bool_)
    for i in range(pts.shape[0]):
        out[i] = _point_free(pts[i, 0], pts[i, 1], xs, ys, cov)
    return out


class FastGeometry:
    """A :class:`Geometry` whose point and segment tests run in a compiled kernel.

    Answers are identical to the wrapped geometry's (the kernel repeats its arithmetic);
    every other attribute is the wrapped geometry's, so it can be passed wherever a
    ``Geometry`` is read (e.g. to :mod:`planners.smoothing`).
    """

    def __init__(self, geo: Geometry) -> None:
        self.geo = geo
        self._xs = np.ascontiguousarray(geo.xs, dtype=np.float64)
        self._ys = np.ascontiguousarray(geo.ys, dtype=np.float64)
        self._cov = np.ascontiguousarray(geo.covered, dtype=np.bool_)
        self._bx = np.sort(np.concatenate([self._xs - TOL, self._xs + TOL]))
        self._by = np.sort(np.concatenate([self._ys - TOL, self._ys + TOL]))

    def __getattr__(self, name: str) -> Any:
        return getattr(self.geo, name)

    @property
    def kernel_args(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
        """``(xs, ys, covered, x band edges, y band edges)``, the arguments of :func:`segment_free_one`."""
        return self._xs, self._ys, self._cov, self._bx, self._by

    @staticmethod
    def _pts(a: ArrayLike) -> NDArray[np.float64]:
        return np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1, 2))

    def points_free(self, points: ArrayLike) -> NDArray[np.bool_]:
        return _points_free_kernel(self._pts(points), self._xs, self._ys, self._cov)

    def segments_free(self, p: ArrayLike, q: ArrayLike) -> NDArray[np.bool_]:
        return _segments_free_kernel(self._pts(p), self._pts(q), self._xs, self._ys, self._cov, self._bx, self._by)

    def path_free(self, path: ArrayLike) -> bool:
        pts = self._pts(path)
        if len(pts) == 0:
            return False
        if len(pts) == 1:
            return bool(self.points_free(pts)[0])
        return bool(self.segments_free(pts[:-1], pts[1:]).all())

    def feasible_prefix(self, p: ArrayLike, q: ArrayLike, slide: bool = False) -> NDArray[np.float64]:
        """For each move ``p[i] -> q[i]`` from a free point, where it must stop to stay feasible.

        ``q[i]`` itself when the move is feasible; otherwise a point just before the first
        obstacle contact (on the obstacle boundary or within a fraction of a cell of it), so
        ``p[i] -> result[i]`` is feasible. A blocked ``p[i]`` is returned unchanged.

        With ``slide``, a cut move continues from the contact point by the remainder of
        the move along x only or along y only (whichever goes farther), itself cut at the
        next contact: it slides along the face it met. The result is then a free point
        reachable by two feasible segments, not necessarily one.
        """
        return _prefix_kernel(self._pts(p), self._pts(q), self._xs, self._ys, self._cov, self._bx, self._by, slide)


def as_fast(geo: Geometry | FastGeometry) -> FastGeometry:
    """The fast wrapper of ``geo`` (itself if it already is one)."""
    return geo if isinstance(geo, FastGeometry) else FastGeometry(geo)


# --------------------------------------------------------------------------- the grid graph


def _orth_and_diag(valid: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Per move of MOVES, which nodes may take it (8, H, W): both ends usable, diagonals
    only with both orthogonal steps and the far corner usable (no corner cutting)."""
    h, w = valid.shape
    ok = np.zeros((len(MOVES), h, w), dtype=bool)
    for k, (dx, dy, _) in enumerate(MOVES[:4]):
        ok[k] = valid & _shift_valid(valid, dx, dy)
    index = {(m[0], m[1]): k for k, m in enumerate(MOVES)}
    for k, (dx, dy, _) in enumerate(MOVES[4:], start=4):
        ok[k] = ok[index[(dx, 0)]] & ok[index[(0, dy)]] & _shift_valid(valid, dx, dy)
    return ok


def _move_masks(geo: Geometry) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Usable cell centres (H, W) and, per move of MOVES, which cells may take it (8, H, W).

    MovingAI convention: a diagonal move needs both orthogonal moves (no corner cutting).
    With clearance 0, a move between free centres is always feasible; with clearance each
    move is also checked by the exact segment test.
    """
    h, w = geo.grid.shape
    fast = as_fast(geo)
    if geo.clearance == 0.0:
        valid = ~np.asarray(geo.grid, dtype=bool)
    else:
        ys, xs = np.mgrid[0:h, 0:w]
        valid = fast.points_free(np.column_stack([xs.ravel(), ys.ravel()]).astype(float)).reshape(h, w)
    ok = _orth_and_diag(valid)
    if geo.clearance != 0.0:
        for k, (dx, dy, _) in enumerate(MOVES):
            yy, xx = np.nonzero(ok[k])
            if len(yy):
                p = np.column_stack([xx, yy]).astype(float)
                ok[k, yy, xx] = fast.segments_free(p, p + (dx, dy))
    return valid, ok


def _shift_valid(valid: NDArray[np.bool_], dx: int, dy: int) -> NDArray[np.bool_]:
    """``out[y, x] = valid[y + dy, x + dx]`` (False outside)."""
    h, w = valid.shape
    out = np.zeros_like(valid)
    out[max(0, -dy) : h - max(0, dy), max(0, -dx) : w - max(0, dx)] = valid[
        max(0, dy) : h - max(0, -dy), max(0, dx) : w - max(0, -dx)
    ]
    return out


class GridGraph:
    """Usable nodes on a (possibly non-uniform) lattice and the feasible 8-connected moves between them.

    Node ``(i, j)`` (column ``i``, row ``j``) sits at ``(cx[i], cy[j])``; for the cell-centre
    graph those are the integers. A move's length is the distance between its nodes.
    """

    def __init__(self, valid: NDArray[np.bool_], ok: NDArray[np.bool_], cx: NDArray[np.float64] | None = None, cy: NDArray[np.float64] | None = None) -> None:
        h, w = valid.shape
        self.valid = valid  # (H, W): node usable
        self.ok = ok  # (8, H, W): move k of MOVES allowed from the node
        self.cx = np.arange(w, dtype=np.float64) if cx is None else np.ascontiguousarray(cx, dtype=np.float64)
        self.cy = np.arange(h, dtype=np.float64) if cy is None else np.ascontiguousarray(cy, dtype=np.float64)

    @property
    def shape(self) -> tuple[int, int]:
        return self.valid.shape  # type: ignore[return-value]

    @property
    def points(self) -> NDArray[np.float64]:
        """``(H*W, 2)`` node coordinates in flat order."""
        xx, yy = np.meshgrid(self.cx, self.cy)
        return np.column_stack([xx.ravel(), yy.ravel()])

    @cached_property
    def matrix(self) -> csr_matrix:
        """(H*W, H*W) sparse matrix of edge lengths (scipy.sparse.csgraph form)."""
        h, w = self.shape
        rows, cols, vals = [], [], []
        for k, (dx, dy, _) in enumerate(MOVES):
            yy, xx = np.nonzero(self.ok[k])
            rows.append(yy * w + xx)
            cols.append((yy + dy) * w + (xx + dx))
            vals.append(np.hypot(self.cx[xx + dx] - self.cx[xx], self.cy[yy + dy] - self.cy[yy]))
        r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
        return csr_matrix((v, (r, c)), shape=(h * w, h * w))


def grid_graph(geo: Geometry) -> GridGraph:
    """The MovingAI-convention graph: diagonals need both orthogonal steps (no corner cutting)."""
    return GridGraph(*_move_masks(geo))


def rect_graph(geo: Geometry) -> GridGraph:
    """The graph of the free elementary rectangles (``Geometry.covered``), node = rectangle centre.

    Its components are exactly the free-space components, so it reaches through gaps that
    hold no cell centre (at a large clearance). A move between edge-neighbours crosses a
    free shared edge inside the two rectangles; a diagonal one needs the whole 2 x 2 block
    free and passes through its free common corner: all moves are feasible.
    """
    xs, ys = geo.xs, geo.ys
    cx = np.concatenate([[xs[0] - 0.5], (xs[:-1] + xs[1:]) / 2, [xs[-1] + 0.5]])
    cy = np.concatenate([[ys[0] - 0.5], (ys[:-1] + ys[1:]) / 2, [ys[-1] + 0.5]])
    valid = ~np.asarray(geo.covered, dtype=bool)
    return GridGraph(valid, _orth_and_diag(valid), cx, cy)


# --------------------------------------------------------------------------- Dijkstra


@nb.njit(cache=True, nogil=True)
def _heap_up(hk: Any, hn: Any, pos: Any, i: int) -> None:
    key, node = hk[i], hn[i]
    while i > 0:
        parent = (i - 1) >> 1
        if hk[parent] <= key:
            break
        hk[i], hn[i] = hk[parent], hn[parent]
        pos[hn[i]] = i
        i = parent
    hk[i], hn[i] = key, node
    pos[node] = i


@nb.njit(cache=True, nogil=True)
def _heap_down(hk: Any, hn: Any, pos: Any, i: int, size: int) -> None:
    key, node = hk[i], hn[i]
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and hk[c + 1] < hk[c]:
            c += 1
        if hk[c] >= key:
            break
        hk[i], hn[i] = hk[c], hn[c]
        pos[hn[i]] = i
        i = c
    hk[i], hn[i] = key, node
    pos[node] = i


@nb.njit(cache=True, nogil=True)
def _dijkstra(ok: Any, dxs: Any, dys: Any, cx: Any, cy: Any, src: Any, src_d: Any) -> Any:
    """Distances to the sources over the moves in ``ok`` (moves are symmetric, lengths from node coordinates)."""
    nm, h, w = ok.shape
    n = h * w
    dist = np.full(n, np.inf)
    hk = np.empty(n)
    hn = np.empty(n, dtype=np.int64)
    pos = np.full(n, -1, dtype=np.int64)  # -1 never queued, -2 settled, else heap index
    size = 0
    for s in range(src.shape[0]):
        u = src[s]
        d = src_d[s]
        if d < dist[u]:
            dist[u] = d
            if pos[u] == -1:
                hk[size], hn[size] = d, u
                size += 1
                _heap_up(hk, hn, pos, size - 1)
            else:
                hk[pos[u]] = d
                _heap_up(hk, hn, pos, pos[u])
    while size > 0:
        u = hn[0]
        du = hk[0]
        pos[u] = -2
        size -= 1
        if size > 0:
            hk[0], hn[0] = hk[size], hn[size]
            pos[hn[0]] = 0
            _heap_down(hk, hn, pos, 0, size)
        uy, ux = u // w, u % w
        for k in range(nm):
            if not ok[k, uy, ux]:
                continue
            v = (uy + dys[k]) * w + ux + dxs[k]
            if pos[v] == -2:
                continue
            nd = du + np.hypot(cx[ux + dxs[k]] - cx[ux], cy[uy + dys[k]] - cy[uy])
            if nd < dist[v]:
                dist[v] = nd
                if pos[v] == -1:
                    hk[size], hn[size] = nd, v
                    size += 1
                    _heap_up(hk, hn, pos, size - 1)
                else:
                    hk[pos[v]] = nd
                    _heap_up(hk, hn, pos, pos[v])
    return dist


@nb.njit(cache=True, nogil=True)
def _successor(dist: Any, ok: Any, dxs: Any, dys: Any, cx: Any, cy: Any) -> Any:
    """Steepest-descent next cell of every cell (itself where no neighbour is closer)."""
    nm, h, w = ok.shape
    succ = np.arange(h * w)
    for u in range(h * w):
        du = dist[u]
        if not np.isfinite(du):
            continue
        uy, ux = u // w, u % w
        best = np.inf
        for k in range(nm):
            if not ok[k, uy, ux]:
                continue
            v = (uy + dys[k]) * w + ux + dxs[k]
            step = np.hypot(cx[ux + dxs[k]] - cx[ux], cy[uy + dys[k]] - cy[uy])
            if dist[v] < du and step + dist[v] < best:
                best = step + dist[v]
                succ[u] = v
    return succ


class DistanceField:
    """Geodesic distance from every node (cell centre) of a graph to the goal (inf: cut off).

    Attributes
    ----------
    dist : (H, W) distances; a source node holds its straight distance to the goal.
    graph : the :class:`GridGraph` it was computed on (node ``(i, j)`` at ``(graph.cx[i], graph.cy[j])``).
    goal : the goal point.
    """

    def __init__(self, dist: NDArray[np.float64], graph: GridGraph, goal: tuple[float, float]) -> None:
        self.dist = dist
        self.graph = graph
        self.goal = goal

    def at(self, points: ArrayLike) -> NDArray[np.float64]:
        """Distance at the nearest node (cell centre) of each point (inf outside or blocked)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        return self.dist[_nearest(self.graph.cy, pts[:, 1]), _nearest(self.graph.cx, pts[:, 0])]

    @cached_property
    def successor(self) -> NDArray[np.int64]:
        """Flat index of the next cell down the field from each cell (itself at the bottom)."""
        return _successor(self.dist.ravel(), self.graph.ok, _DX, _DY, self.graph.cx, self.graph.cy)

    def descent(self, cell: tuple[int, int]) -> list[tuple[int, int]]:
        """Nodes ``(column, row)`` from ``cell`` down the field, by steepest descent on the graph.

        The chain ends at the goal's node, or for a goal off the nodes at a node that sees
        the goal; it is just ``[cell]`` for a cut-off node. (On the cell graph the indices
        are the cell centres' coordinates.)
        """
        h, w = self.dist.shape
        x, y = cell
        succ = self.successor
        u = y * w + x
        out = [(x, y)]
        for _ in range(h * w):
            v = int(succ[u])
            if v == u:
                break
            u = v
            out.append((u % w, u // w))
        return out


def _nearest(coords: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.intp]:
    """Index of the nearest of the sorted ``coords`` to each value."""
    k = np.clip(np.searchsorted(coords, v), 1, len(coords) - 1)
    return np.where(np.abs(v - coords[k - 1]) <= np.abs(coords[k] - v), k - 1, k)


def distance_field(geo: Geometry, goal: tuple[float, float], graph: GridGraph | None = None) -> DistanceField:
    """Dijkstra from the goal over ``graph`` (default :func:`grid_graph`; or :func:`rect_graph`).

    A goal on a usable node is the single source (on the cell graph: the pure MovingAI
    octile distance). Otherwise the sources are the usable nodes among the 3 x 3 around
    the goal's nearest node that see it, each starting at its straight distance to it.
    """
    graph = grid_graph(geo) if graph is None else graph
    h, w = graph.shape
    gx, gy = float(goal[0]), float(goal[1])
    cx = int(_nearest(graph.cx, np.array([gx]))[0])
    cy = int(_nearest(graph.cy, np.array([gy]))[0])
    if gx == graph.cx[cx] and gy == graph.cy[cy] and graph.valid[cy, cx]:
        src = np.array([cy * w + cx], dtype=np.int64)
        src_d = np.zeros(1)
    else:
        xx, yy = np.meshgrid(np.arange(max(0, cx - 1), min(w, cx + 2)), np.arange(max(0, cy - 1), min(h, cy + 2)))
        xx, yy = xx.ravel(), yy.ravel()
        keep = graph.valid[yy, xx]
        xx, yy = xx[keep], yy[keep]
        centres = np.column_stack([graph.cx[xx], graph.cy[yy]])
        sees = as_fast(geo).segments_free(np.repeat([[gx, gy]], len(centres), axis=0), centres) if len(centres) else np.zeros(0, bool)
        xx, yy, centres = xx[sees], yy[sees], centres[sees]
        src = (yy * w + xx).astype(np.int64)
        src_d = np.hypot(centres[:, 0] - gx, centres[:, 1] - gy)
    dist = _dijkstra(graph.ok, _DX, _DY, graph.cx, graph.cy, src, src_d)
    return DistanceField(dist.reshape(h, w), graph, (gx, gy))
