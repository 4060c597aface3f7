"""The free cells of a MAPF grid as a compact graph, and per-goal BFS distance tables.

Every kernel of this package works on vertex ids ``0 .. V - 1`` (the free cells in
row-major order) instead of ``(x, y)`` pairs: a configuration is then one int32 array
(hashable as bytes), and neighbour lists are one ``(V, 4)`` table (``-1`` pads a
missing neighbour), so the hot loops never test bounds or obstacles.

The distance tables are exact 4-connected shortest path lengths to each agent's goal
(BFS, unit steps). They are the lower bounds of §5 (sum and max over agents of
``dist[i, start_i]``), the admissible heuristic of the space-time searches, and PIBT's
priorities. Unreachable cells hold :data:`UNREACHABLE`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["UNREACHABLE", "Graph", "bfs_tables", "build_graph"]

UNREACHABLE = np.int32(2**30)
"""Distance of a cell that cannot reach the goal (large, yet safe to add a few times in int32)."""

# neighbour order: right, down, left, up (x+1, y+1, x-1, y-1)
_DX = np.array([1, 0, -1, 0], dtype=np.int64)
_DY = np.array([0, 1, 0, -1], dtype=np.int64)


@dataclass(frozen=True, eq=False)
class Graph:
    """The free cells of a grid. ``cell[y * W + x]`` is a vertex id or -1; ``xy[v]`` is ``[x, y]``."""

    width: int
    height: int
    cell: NDArray[np.int32]
    xy: NDArray[np.int32]
    nbr: NDArray[np.int32]

    @property
    def n_vertices(self) -> int:
        return int(self.xy.shape[0])

    def vertex(self, points: NDArray[np.integer]) -> NDArray[np.int32]:
        """Vertex ids of ``(n, 2)`` ``[x, y]`` points (-1 for blocked cells; points must be in bounds)."""
        p = np.asarray(points, dtype=np.int64)
        return self.cell[p[:, 1] * self.width + p[:, 0]]


def build_graph(blocked: NDArray[np.bool_]) -> Graph:
    """The graph of a bool grid, True where blocked (``grid[y, x]``)."""
    h, w = blocked.shape
    free = ~np.asarray(blocked, dtype=bool).reshape(-1)
    cell = np.full(h * w, -1, dtype=np.int32)
    ids = np.flatnonzero(free)
    cell[ids] = np.arange(ids.size, dtype=np.int32)
    xs = (ids % w).astype(np.int64)
    ys = (ids // w).astype(np.int64)
    nbr = np.full((ids.size, 4), -1, dtype=np.int32)
    for k in range(4):
        nx, ny = xs + _DX[k], ys + _DY[k]
        ok = (nx >= 0) & (nx < w) & (ny >= 0) & (ny < h)
        nb = np.full(ids.size, -1, dtype=np.int32)
        nb[ok] = cell[ny[ok] * w + nx[ok]]
        nbr[:, k] = nb
    xy = np.stack([xs, ys], axis=1).astype(np.int32)
    return Graph(int(w), int(h), cell, xy, nbr)


@njit(cache=True, nogil=True)
def _bfs_into(nbr, source, out, queue):
    """Unit-step distances from ``source`` to every vertex, into ``out`` (pre-filled with UNREACHABLE)."""
    out[source] = 0
    queue[0] = source
    head, tail = 0, 1
    while head < tail:
        u = queue[head]
        head += 1
        du = out[u] + 1
        for k in range(4):
            v = nbr[u, k]
            if v >= 0 and out[v] > du:
                out[v] = du
                queue[tail] = v
                tail += 1


@njit(cache=True, nogil=True)
def _bfs_all(nbr, sources, out):
    queue = np.empty(nbr.shape[0], dtype=np.int32)
    for i in range(sources.shape[0]):
        _bfs_into(nbr, sources[i], out[i], queue)


def bfs_tables(graph: Graph, sources: NDArray[np.int32]) -> NDArray[np.int32]:
    """``(len(sources), V)`` int32: ``out[i, v]`` = 4-connected distance between ``v`` and ``sources[i]``.

    The grid graph is undirected, so a table from goal ``g`` gives every cell's distance *to* ``g``.
    """
    out = np.full((len(sources), graph.n_vertices), UNREACHABLE, dtype=np.int32)
    if len(sources):
        _bfs_all(graph.nbr, np.ascontiguousarray(sources, dtype=np.int32), out)
    return out
