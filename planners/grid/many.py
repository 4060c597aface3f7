"""Many-target Dijkstra on the 8-connected grid graph: ``astar`` rows of a distance matrix.

One search per source over :mod:`planners.grid.gridgraph`'s graph (cell centres, the MovingAI
metric), stopped when every target cell is settled: a row costs one search to its farthest
target. Points must be cell centres (the virtual endpoints of single plans are per pair).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numba
import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidParameter
from ..geometry import Geometry
from ..support.heap import heap_pop, heap_push
from . import gridgraph as gg

__all__ = ["GridRows"]

Row = tuple[NDArray[np.float64], list[NDArray[np.float64] | None] | None, int, str | None]


class GridRows:
    """``astar`` rows: one Dijkstra over the grid graph per source, ended when every target is settled."""

    def __init__(self, geo: Geometry, src: NDArray[np.float64], dst: NDArray[np.float64], paths: bool,
                 stop: Callable[[], str | None] | None, owns: NDArray[np.bool_] | None = None) -> None:
        """``owns[i, j]``: row ``i`` searches for target ``j`` (an all-to-all matrix mirrors the
        rest, the graph's moves costing the same both ways); None: every target."""
        for name, pts in (("sources", src), ("targets", dst)):
            if not np.array_equal(pts, np.round(pts)):
                raise InvalidParameter(f"an astar matrix needs cell centres (integer {name}); use exact for other points")
        self.paths, self.stop, self.owns = paths, stop, owns
        self.w = int(geo.grid.shape[1])
        self.valid, self.mask = gg.graph_moves(geo)
        self.src = (src[:, 1] * self.w + src[:, 0]).astype(np.int64)
        self.dst = (dst[:, 1] * self.w + dst[:, 0]).astype(np.int64)

    def row(self, i: int) -> Row:
        """Source ``i``'s distances (inf: no path), its paths when asked, its pops, why it stopped."""
        n, m = len(self.valid), len(self.dst)
        out = np.full(m, math.inf)
        s = int(self.src[i])
        if not self.valid[s]:
            return out, [None] * m if self.paths else None, 0, None
        keep = self.valid[self.dst] if self.owns is None else self.valid[self.dst] & self.owns[i]
        wanted = self.dst[keep]
        if len(wanted) == 0:  # nothing to search for (a search with no target would settle the whole map)
            return out, [None] * m if self.paths else None, 0, None
        g = np.full(n, math.inf)
        parent = np.full(n, -1, dtype=np.int64)
        is_target = np.zeros(n, dtype=np.int64)
        is_target[wanted] = 1
        left = np.array([len(np.unique(wanted))], dtype=np.int64)
        hf, hh, hn, pos = np.empty(n), np.empty(n), np.empty(n, dtype=np.int64), np.full(n, -1, dtype=np.int64)
        state = np.zeros(2, dtype=np.int64)
        g[s] = 0.0
        state[0] = heap_push(hf, hh, hn, pos, 0, s, 0.0, 0.0)
        why = None
        while not _dijkstra(self.mask, self.w, gg.DX, gg.DY, gg.COST, g, parent, is_target, left, hf, hh, hn, pos,
                            state, gg.SLICE):
            why = self.stop() if self.stop is not None else None
            if why is not None:
                break
        reached = (is_target[self.dst] == 2) & keep
        out[reached] = g[self.dst[reached]]
        row_paths = None
        if self.paths:
            row_paths = [self._path(parent, int(self.dst[j])) if reached[j] else None for j in range(m)]
        return out, row_paths, int(state[1]), why

    def _path(self, parent: NDArray[np.int64], v: int) -> NDArray[np.float64]:
        nodes = [v]
        while parent[nodes[-1]] >= 0:
            nodes.append(int(parent[nodes[-1]]))
        arr = np.array(nodes[::-1], dtype=np.int64)
        pts = np.column_stack([arr % self.w, arr // self.w]).astype(float)
        if len(pts) == 1:
            pts = np.vstack([pts, pts])
        return gg.merge_collinear(pts)


@numba.njit(cache=True, nogil=True)
def _dijkstra(mask, w, dx, dy, cost, g, parent, is_target, left, hf, hh, hn, pos, state, budget):
    """Up to ``budget`` pops; True when every target is settled (``is_target`` 1 -> 2) or nothing is left."""
    for _ in range(budget):
        if state[0] == 0:
            return True
        v, state[0] = heap_pop(hf, hh, hn, pos, state[0])
        state[1] += 1
        if is_target[v] == 1:
            is_target[v] = 2
            left[0] -= 1
            if left[0] == 0:
                return True
        bits = mask[v]
        x, y = v % w, v // w
        for k in range(8):
            if bits & (1 << k):
                u = (y + dy[k]) * w + x + dx[k]
                nd = g[v] + cost[k]
                if nd < g[u]:
                    g[u] = nd
                    parent[u] = v
                    state[0] = heap_push(hf, hh, hn, pos, state[0], u, nd, 0.0)
    return False
