"""The 8-connected grid graph the grid baselines search (A*, Theta*), and what their searches share.

Graph (the MovingAI convention, ../shared/DESIGN.md §1). Nodes are cell centres; node ``i`` is
cell ``(i % W, i // W)``. Moves go to the 8 neighbours, straight ones cost 1 and
diagonal ones sqrt(2). With clearance ``d = 0`` a node is a free cell and a diagonal
needs both orthogonal neighbours free (no corner cutting). With ``d > 0`` a node is a
centre that :meth:`Geometry.points_free` accepts, a straight move one whose segment
:meth:`Geometry.segments_free` accepts, and a diagonal additionally needs the four
straight moves around its unit square (both L-shaped detours exist, which keeps the
graph symmetric and reduces to the MovingAI rule at ``d = 0``). The edges are stored as
one byte per node, bit ``k`` for direction ``k`` of :data:`DX`/:data:`DY`.

Endpoints. An endpoint that is exactly a cell centre *is* that node (a free integer
point is always a valid node). Any other endpoint becomes a virtual node (index ``N``
for the start, ``N + 1`` for the goal, ``N = W * H``) joined by straight segments to
every valid centre within :func:`link_radius` (Chebyshev) whose segment is feasible;
the segment's Euclidean length is the edge cost. The links are exact, so every path
is feasible; a point with no such link is reported, never approximated.

Shared by both searches: the graph and its endpoints, the :class:`SearchState` they run
in (its open list is the indexed heap of :mod:`planners.support.heap`), the kernels' return
codes, :func:`drive` (budgeted slices between termination checks) and
:func:`merge_collinear`. The search kernels live with their algorithms:
:mod:`planners.grid.astar` and :mod:`planners.grid.thetastar` (with Theta*'s line of sight).
(``planners/support/jitcache.py`` keeps numba's disk cache consistent across files.)
"""

from __future__ import annotations

import math
import threading
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Self

import numba
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ..context import SearchContext, SolverOutput
from ..geometry import Geometry
from ..problem import Problem
from ..support.arrays import parent_chain
from . import searchpool
from .searchpool import NodeArrays

__all__ = [
    "COST",
    "DX",
    "DY",
    "EXHAUSTED",
    "FOUND",
    "OVER_BUDGET",
    "RUNNING",
    "SQRT2",
    "Endpoints",
    "GridGraph",
    "SearchState",
    "build_graph",
    "drive",
    "endpoints",
    "graph_moves",
    "link_endpoint",
    "link_radius",
    "mask_clearance",
    "mask_d0",
    "merge_collinear",
    "reset_touched",
    "touch",
    "unlinked_output",
]

SQRT2 = math.sqrt(2.0)
# Direction k: E, W, S, N, SE, SW, NE, NW (y grows downward, row 0 first).
DX = np.array([1, -1, 0, 0, 1, -1, 1, -1], dtype=np.int64)
DY = np.array([0, 0, 1, -1, 1, 1, -1, -1], dtype=np.int64)
COST = np.array([1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2])
_INF = np.inf

RUNNING, FOUND, EXHAUSTED, OVER_BUDGET = 0, 1, 2, 3
"""Kernel return codes: budget used up (call again), goal reached, open list empty,
Theta*'s work budget used up."""


# --------------------------------------------------------------------------- graph


@dataclass(frozen=True)
class GridGraph:
    """Nodes and edges of the grid graph for one problem (see the module docstring)."""

    width: int
    height: int
    valid: NDArray[np.bool_]  # (H*W,) node exists
    mask: NDArray[np.uint8]  # (H*W,) edge bits

    @property
    def n(self) -> int:
        return self.width * self.height


@numba.njit(cache=True)
def _mask_d0_kernel(blocked: NDArray[np.uint8]) -> NDArray[np.uint8]:
    h, w = blocked.shape
    mask = np.zeros(h * w, dtype=np.uint8)
    for y in range(h):
        for x in range(w):
            if blocked[y, x]:
                continue
            e = x + 1 < w and blocked[y, x + 1] == 0
            wst = x > 0 and blocked[y, x - 1] == 0
            s = y + 1 < h and blocked[y + 1, x] == 0
            n = y > 0 and blocked[y - 1, x] == 0
            m = 0
            if e:
                m |= 1
            if wst:
                m |= 2
            if s:
                m |= 4
            if n:
                m |= 8
            if e and s and blocked[y + 1, x + 1] == 0:
                m |= 16
            if wst and s and blocked[y + 1, x - 1] == 0:
                m |= 32
            if e and n and blocked[y - 1, x + 1] == 0:
                m |= 64
            if wst and n and blocked[y - 1, x - 1] == 0:
                m |= 128
            mask[y * w + x] = m
    return mask


def mask_d0(grid: NDArray[np.bool_]) -> NDArray[np.uint8]:
    """Edge bits of the MovingAI graph (``d = 0``): free neighbours, no corner cutting."""
    return _mask_d0_kernel(np.ascontiguousarray(grid, dtype=np.uint8))


def _bits(e: NDArray[np.bool_], s: NDArray[np.bool_], se: NDArray[np.bool_], sw: NDArray[np.bool_]) -> NDArray[np.uint8]:
    """Edge bits from the four forward move arrays (E, S, SE, SW); the others mirror them."""
    h, w = e.shape
    west = np.zeros_like(e)
    west[:, 1:] = e[:, :-1]
    north = np.zeros_like(s)
    north[1:, :] = s[:-1, :]
    ne = np.zeros_like(sw)
    ne[1:, :-1] = sw[:-1, 1:]
    nw = np.zeros_like(se)
    nw[1:, 1:] = se[:-1, :-1]
    out = np.zeros((h, w), dtype=np.uint8)
    for k, arr in enumerate((e, west, s, north, se, sw, ne, nw)):
        out |= arr.astype(np.uint8) << k
    return out.ravel()


def mask_clearance(geo: Geometry) -> tuple[NDArray[np.bool_], NDArray[np.uint8]]:
    """Nodes and edge bits for any clearance, decided by the exact feasibility test.

    Only centres near an obstacle or the map border are tested: a centre whose
    Chebyshev distance to every blocked cell (and to the outside) exceeds
    ``R = ceil(1.5 + d)`` has all its moves at least ``R - ½ - d >= 1`` away from every
    dilated square, so they are free without asking. The others are decided by the
    geometry's exact test; the tests check the result move by move against a graph
    that tests every move.
    """
    grid = np.asarray(geo.grid, dtype=bool)
    h, w = grid.shape
    d = geo.clearance
    r = math.ceil(1.5 + d)
    padded = np.pad(grid, r, constant_values=True)
    near = ndimage.maximum_filter(padded, size=2 * r + 1, mode="constant", cval=True)[r:-r, r:-r]
    valid = ~grid
    ys, xs = np.nonzero(near & valid)
    valid[ys, xs] = geo.points_free(np.column_stack([xs, ys]).astype(float))

    def move(dx: int, dy: int) -> NDArray[np.bool_]:
        ok = np.zeros((h, w), dtype=bool)
        y0, y1 = max(0, -dy), h - max(0, dy)
        x0, x1 = max(0, -dx), w - max(0, dx)
        both = valid[y0:y1, x0:x1] & valid[y0 + dy : y1 + dy, x0 + dx : x1 + dx]
        ok[y0:y1, x0:x1] = both
        yy, xx = np.nonzero(both & near[y0:y1, x0:x1])
        p = np.column_stack([xx + x0, yy + y0]).astype(float)
        ok[yy + y0, xx + x0] = geo.segments_free(p, p + np.array([dx, dy], dtype=float))
        return ok

    e, s = move(1, 0), move(0, 1)
    se, sw = move(1, 1), move(-1, 1)
    # diagonals: the four straight moves around the unit square must exist too
    se[:-1, :-1] &= e[:-1, :-1] & s[:-1, :-1] & s[:-1, 1:] & e[1:, :-1]
    sw[:-1, 1:] &= e[:-1, :-1] & s[:-1, 1:] & s[:-1, :-1] & e[1:, :-1]
    return valid.ravel(), _bits(e, s, se, sw)


_MOVES: weakref.WeakKeyDictionary[Geometry, tuple[NDArray[np.bool_], NDArray[np.uint8]]] = weakref.WeakKeyDictionary()
_MOVES_LOCK = threading.Lock()


def graph_moves(geo: Geometry) -> tuple[NDArray[np.bool_], NDArray[np.uint8]]:
    """Nodes ``(H*W,)`` and edge bits ``(H*W,)`` of the grid graph of ``geo`` (fast path for ``d = 0``).

    The one definition of the 8-connected move graph (MovingAI rule, clearance
    respected); :func:`planners.metaheuristics.fields.grid_graph` reads it too. Kept beside the
    geometry (2 bytes a cell, freed with it): a fleet replans on one map and
    clearance many times, and building the masks is a good part of an A* query
    (``docs/algorithms.md``, "Measurements behind the code"). Callers must not write to the arrays.
    """
    with _MOVES_LOCK:
        hit = _MOVES.get(geo)
    if hit is not None:
        return hit
    if geo.clearance == 0.0:
        grid = np.asarray(geo.grid, dtype=bool)
        moves = ~grid.ravel(), _mask_d0_kernel(np.ascontiguousarray(grid, dtype=np.uint8))
    else:
        moves = mask_clearance(geo)
    with _MOVES_LOCK:
        _MOVES[geo] = moves
    return moves


def build_graph(problem: Problem) -> GridGraph:
    """The grid graph of ``problem`` (see :func:`graph_moves`)."""
    h, w = problem.grid.shape
    valid, mask = graph_moves(problem.geometry)
    return GridGraph(w, h, valid, mask)


# ----------------------------------------------------------------------- endpoints


@dataclass(frozen=True)
class Endpoints:
    """Where start and goal enter the graph.

    ``start_node`` is a cell index or ``N`` (virtual, linked to ``start_links``);
    ``goal_node`` is a cell index or ``N + 1`` (virtual, linked to ``goal_links``).
    Links are ``(nodes int64, costs float64)``, sorted by node, empty for a real node.
    """

    start: tuple[float, float]
    goal: tuple[float, float]
    start_node: int
    goal_node: int
    start_links: tuple[NDArray[np.int64], NDArray[np.float64]]
    goal_links: tuple[NDArray[np.int64], NDArray[np.float64]]

    def unlinked(self, n: int) -> str | None:
        """Which virtual endpoint has no link into the graph (None: both enter it)."""
        if self.start_node == n and len(self.start_links[0]) == 0:
            return "start"
        if self.goal_node == n + 1 and len(self.goal_links[0]) == 0:
            return "goal"
        return None

    def goal_extra(self, n: int) -> NDArray[np.float64]:
        """Dense cost from each node to a virtual goal (inf: no link); empty for a cell goal."""
        if self.goal_node < n:
            return np.zeros(0)
        extra = np.full(n + 2, _INF)
        extra[self.goal_links[0]] = self.goal_links[1]
        return extra

    def node_xy(self, v: int, w: int, n: int) -> tuple[float, float]:
        """Coordinates of node ``v`` (a cell centre, or the virtual start / goal point)."""
        if v < n:
            return float(v % w), float(v // w)
        return self.start if v == n else self.goal

    def coords(self, nodes: NDArray[np.int64], w: int, n: int) -> NDArray[np.float64]:
        """:meth:`node_xy` of each node, as an ``(len(nodes), 2)`` array."""
        out = np.column_stack([nodes % w, nodes // w]).astype(float)
        out[nodes == n] = self.start
        out[nodes == n + 1] = self.goal
        return out


def link_radius(clearance: float) -> int:
    """Chebyshev radius, in cells, searched for centres to link a non-centre endpoint to."""
    return 2 + math.ceil(clearance)


def link_endpoint(
    graph: GridGraph, geo: Geometry, point: tuple[float, float]
) -> tuple[int, NDArray[np.int64], NDArray[np.float64]]:
    """Node of a cell-centre endpoint, else ``(-1, linked nodes, segment lengths)``."""
    px, py = float(point[0]), float(point[1])
    w, h = graph.width, graph.height
    if px == round(px) and py == round(py) and 0 <= px < w and 0 <= py < h:
        node = int(py) * w + int(px)
        if graph.valid[node]:
            return node, np.zeros(0, np.int64), np.zeros(0)
    r = link_radius(geo.clearance)
    xs = np.arange(max(0, math.ceil(px - r)), min(w - 1, math.floor(px + r)) + 1)
    ys = np.arange(max(0, math.ceil(py - r)), min(h - 1, math.floor(py + r)) + 1)
    cx, cy = np.meshgrid(xs, ys)
    nodes = (cy * w + cx).ravel()
    keep = graph.valid[nodes]
    nodes = nodes[keep]
    centres = np.column_stack([nodes % w, nodes // w]).astype(float)
    ok = geo.segments_free(np.repeat([[px, py]], len(nodes), axis=0), centres)
    nodes, centres = nodes[ok], centres[ok]
    order = np.argsort(nodes, kind="stable")
    costs = np.hypot(centres[:, 0] - px, centres[:, 1] - py)
    return -1, nodes[order].astype(np.int64), costs[order]


def endpoints(graph: GridGraph, problem: Problem) -> Endpoints:
    """Enter ``problem.start`` and ``problem.goal`` into the graph (see module docstring)."""
    geo = problem.geometry
    s_node, s_nodes, s_costs = link_endpoint(graph, geo, problem.start)
    g_node, g_nodes, g_costs = link_endpoint(graph, geo, problem.goal)
    n = graph.n
    return Endpoints(
        problem.start,
        problem.goal,
        s_node if s_node >= 0 else n,
        g_node if g_node >= 0 else n + 1,
        (s_nodes, s_costs),
        (g_nodes, g_costs),
    )


# ------------------------------------------------------------------ search state
# The open list is the indexed heap of :mod:`planners.support.heap` (keys f, then h, then node).


@dataclass
class SearchState:
    """Arrays of one search over ``N + 2`` nodes (cells, virtual start, virtual goal).

    Kept outside the kernels so a search can run in budgeted slices, with the caller
    asking the termination test in between. The node arrays come from
    :mod:`planners.grid.searchpool`: a kernel records in ``touched`` (count in ``counters[4]``)
    every node whose entries it changes, and :meth:`release` (or leaving the ``with``
    block) resets just those and hands the arrays back for the next search.
    """

    arrays: NodeArrays
    counters: NDArray[np.int64]  # [heap size, expansions, line-of-sight checks, Theta*'s work units, touched]
    root: int = -1  # the start node (its own parent)
    released: bool = False

    g = property(lambda self: self.arrays.g)
    parent = property(lambda self: self.arrays.parent)
    closed = property(lambda self: self.arrays.closed)
    checked = property(lambda self: self.arrays.checked)
    pos = property(lambda self: self.arrays.pos)
    hf = property(lambda self: self.arrays.hf)
    hh = property(lambda self: self.arrays.hh)
    hn = property(lambda self: self.arrays.hn)
    touched = property(lambda self: self.arrays.touched)

    @classmethod
    def start(cls, n_nodes: int, node: int, h0: float) -> SearchState:
        """The state before the first expansion; ``parent`` is only ever read where ``g`` is finite (set together)."""
        st = cls(arrays=searchpool.take(n_nodes), counters=np.zeros(5, dtype=np.int64))
        st.root = node
        st.g[node] = 0.0
        st.parent[node] = node
        st.checked[node] = 1
        st.hf[0], st.hh[0], st.hn[0], st.pos[node] = h0, h0, node, 0
        st.touched[0] = node
        st.counters[0] = 1
        st.counters[4] = 1
        return st

    def path_nodes(self, goal: int) -> NDArray[np.int64]:
        """Node ids from the start to ``goal`` along the parent pointers (compiled: A*'s paths have thousands)."""
        return parent_chain(self.parent, goal, self.root)

    def release(self) -> None:
        """Reset the touched entries and return the arrays to the pool (the state is unusable after; twice is once)."""
        if self.released:
            return
        self.released = True
        a = self.arrays
        reset_touched(a.touched, int(self.counters[4]), a.g, a.closed, a.checked, a.pos)
        self.counters[4] = 0
        searchpool.give_back(a)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


@numba.njit(cache=True)
def reset_touched(touched, count, g, closed, checked, pos):
    """Put the entries of the first ``count`` touched nodes back to their clean values."""
    for i in range(count):
        v = touched[i]
        g[v] = np.inf
        closed[v] = 0
        checked[v] = 0
        pos[v] = -1


@numba.njit(cache=True)
def octile(dx: float, dy: float) -> float:
    """Octile distance of a ``(dx, dy)`` offset: the 8-connected grid's exact length without obstacles."""
    dx = abs(dx)
    dy = abs(dy)
    if dx < dy:
        return dy + (SQRT2 - 1.0) * dx
    return dx + (SQRT2 - 1.0) * dy


@numba.njit(cache=True)
def touch(v, g, touched, counters):
    """Record ``v`` for the reset the first time a kernel changes its entries (``g`` still inf)."""
    if g[v] == np.inf:
        touched[counters[4]] = v
        counters[4] += 1


# -------------------------------------------------------------------------- paths


def merge_collinear(path: NDArray[np.float64]) -> NDArray[np.float64]:
    """Drop interior vertices that continue straight on (same direction, exact test)."""
    pts = np.asarray(path, dtype=float)
    if len(pts) <= 2:
        return pts
    a = pts[1:-1] - pts[:-2]
    b = pts[2:] - pts[1:-1]
    straight = (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] == 0) & ((a * b).sum(axis=1) > 0)
    keep = np.ones(len(pts), dtype=bool)
    keep[1:-1] = ~straight
    return pts[keep]


# ------------------------------------------------------------------------- driving

SLICE = 1 << 18
"""Expansions per kernel call: a short slice of work, so deadlines and cancels are honoured."""


def drive(step: Callable[[int], int], ctx: SearchContext, budget: int | None = None) -> int | str:
    """Run ``step(budget)`` until FOUND or EXHAUSTED, asking ``ctx`` before each slice.

    ``budget`` defaults to :data:`SLICE`. Returns the kernel status, or the
    :class:`StopReason` that interrupted it.
    """
    budget = max(1, SLICE if budget is None else budget)
    while True:
        stop = ctx.stop_reason()
        if stop is not None:
            return stop
        status = step(budget)
        if status != RUNNING:
            return status


def unlinked_output(problem: Problem, which: str) -> SolverOutput:
    """A virtual endpoint sees no centre: the straight segment if it is free, else no path."""
    geo = problem.geometry
    if geo.segments_free([problem.start], [problem.goal])[0]:
        return SolverOutput(np.array([problem.start, problem.goal], dtype=float))
    r = link_radius(problem.clearance)
    return SolverOutput(
        None, message=f"the {which} sees no usable cell centre within {r} cells, so it cannot enter the grid graph"
    )
