"""Grid fields for the enhanced variants: geodesic distance to the goal, and the swarm's view of the geometry.

The paper's MPSO* pulls particles toward the target along the straight line (eqs. 13-14),
which walks them into dead ends; the enhanced variants follow the descent of this field
instead, and the enhanced MGA* samples its initial paths from it. The field is the
8-connected octile distance on free cell centres (no corner cutting, clearance
respected: the MovingAI convention), computed by a compiled Dijkstra. Where a large
clearance leaves a passage without a free cell centre, :func:`rect_graph` gives the
same kind of field on the free elementary rectangles of the geometry, whose
connectivity is exactly the free space's.

The move graph is :func:`planners.grid.gridgraph.graph_moves` (the grid baselines' graph) and
the feasibility test is the compiled one of :mod:`planners.geometry.kernels`, which
``Geometry.segments_free`` itself calls. :class:`FastGeometry` is kept as the view the
swarm's kernels take: the kernel argument tuple and MPSO*'s relocation of blocked moves.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csr_matrix

from ..geometry import TOL, Geometry, kernels
from ..grid.gridgraph import DX, DY, graph_moves
from ..support.heap import heap_pop, heap_push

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
_BIT = [next(j for j in range(len(DX)) if (DX[j], DY[j]) == (dx, dy)) for dx, dy, _ in MOVES]
"""Edge bit of :mod:`planners.grid.gridgraph` for each move of MOVES (whose order the field's tie-breaks keep)."""


# --------------------------------------------------------------------------- the swarm's view
# MPSO*'s compiled loops call these two with the arrays of FastGeometry.kernel_args and
# three scratch buffers (a former implementation needed them); both are the shared kernels.


@nb.njit(cache=True, nogil=True)
def segment_free_one(px: float, py: float, qx: float, qy: float, xs: Any, ys: Any, cov: Any, bx: Any, by: Any, tx: Any, ty: Any, ts: Any) -> bool:
    """:func:`planners.geometry.kernels.segment_free` (``tx``, ``ty``, ``ts`` are unused)."""
    return kernels.segment_free(px, py, qx, qy, xs, ys, bx, by, cov, TOL)


@nb.njit(cache=True, nogil=True)
def relocate_one(
    px: float, py: float, qx: float, qy: float, slide: bool, xs: Any, ys: Any, cov: Any, bx: Any, by: Any, tx: Any, ty: Any, ts: Any
) -> tuple[float, float]:
    """:func:`planners.geometry.kernels.relocate`, one move of :meth:`FastGeometry.feasible_prefix` (``tx``, ``ty``, ``ts`` unused)."""
    return kernels.relocate(px, py, qx, qy, slide, xs, ys, bx, by, cov, TOL)


@nb.njit(cache=True, nogil=True)
def scratch(bx: Any, by: Any) -> tuple[Any, Any, Any]:
    """The (empty) scratch buffers :func:`segment_free_one` and :func:`relocate_one` take."""
    return np.empty(0), np.empty(0), np.empty(0)


class FastGeometry:
    """A :class:`Geometry` plus what MPSO*'s compiled loops need.

    Every attribute is the wrapped geometry's (its ``points_free`` / ``segments_free``
    are the compiled kernels already), so it can be passed wherever a ``Geometry`` is
    read (e.g. to :mod:`planners.metaheuristics.smoothing`).
    """

    def __init__(self, geo: Geometry) -> None:
        self.geo = geo
        # the hot calls bound once, not looked up through __getattr__ on every call
        self.points_free = geo.points_free
        self.segments_free = geo.segments_free
        self.path_free = geo.path_free

    def __getattr__(self, name: str) -> Any:
        return getattr(self.geo, name)

    @property
    def kernel_args(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
        """``(xs, ys, covered, x band edges, y band edges)``, the arguments of :func:`segment_free_one`."""
        return self.geo.xs, self.geo.ys, self.geo.covered, self.geo.bands[0], self.geo.bands[1]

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
        geo = self.geo
        p, q = kernels.as_segments(p, q)
        return kernels.relocate_many(p, q, slide, geo.xs, geo.ys, geo.bands[0], geo.bands[1], geo.covered, TOL)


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
        return self.valid.shape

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
    """The grid baselines' graph (:func:`planners.grid.gridgraph.graph_moves`) as move arrays.

    MovingAI convention: diagonals need the orthogonal steps (no corner cutting); with
    clearance, nodes and moves are decided by the exact test.
    """
    valid, mask = graph_moves(geo)
    h, w = geo.grid.shape
    bits = mask.reshape(h, w)
    ok = np.stack([((bits >> _BIT[k]) & 1).astype(bool) for k in range(len(MOVES))])
    return GridGraph(valid.reshape(h, w), ok)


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
def _dijkstra(ok: Any, dxs: Any, dys: Any, cx: Any, cy: Any, src: Any, src_d: Any) -> Any:
    """Distances to the sources over the moves in ``ok`` (moves are symmetric, lengths from node coordinates).

    The distances do not depend on the heap's order among equal keys: a node settled
    with distance ``d`` can only offer ``d + step > d`` to a neighbour with the same key.
    """
    nm, h, w = ok.shape
    n = h * w
    dist = np.full(n, np.inf)
    hf = np.empty(n)
    hh = np.zeros(n)
    hn = np.empty(n, dtype=np.int32)
    pos = np.full(n, -1, dtype=np.int32)
    done = np.zeros(n, dtype=np.uint8)
    size = 0
    for s in range(src.shape[0]):
        u = src[s]
        if src_d[s] < dist[u]:
            dist[u] = src_d[s]
            size = heap_push(hf, hh, hn, pos, size, u, dist[u], 0.0)
    while size > 0:
        u, size = heap_pop(hf, hh, hn, pos, size)
        done[u] = 1
        du = dist[u]
        uy, ux = u // w, u % w
        for k in range(nm):
            if not ok[k, uy, ux]:
                continue
            v = (uy + dys[k]) * w + ux + dxs[k]
            if done[v]:
                continue
            nd = du + np.hypot(cx[ux + dxs[k]] - cx[ux], cy[uy + dys[k]] - cy[uy])
            if nd < dist[v]:
                dist[v] = nd
                size = heap_push(hf, hh, hn, pos, size, v, nd, 0.0)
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
        around = np.meshgrid(np.arange(max(0, cx - 1), min(w, cx + 2)), np.arange(max(0, cy - 1), min(h, cy + 2)))
        xx, yy = around[0].ravel(), around[1].ravel()
        keep = graph.valid[yy, xx]
        xx, yy = xx[keep], yy[keep]
        centres = np.column_stack([graph.cx[xx], graph.cy[yy]])
        sees = geo.segments_free(np.repeat([[gx, gy]], len(centres), axis=0), centres) if len(centres) else np.zeros(0, bool)
        xx, yy, centres = xx[sees], yy[sees], centres[sees]
        src = (yy * w + xx).astype(np.int64)
        src_d = np.hypot(centres[:, 0] - gx, centres[:, 1] - gy)
    dist = _dijkstra(graph.ok, _DX, _DY, graph.cx, graph.cy, src, src_d)
    return DistanceField(dist.reshape(h, w), graph, (gx, gy))
