"""Landmark lower bounds for A* under a cost layer (ALT: A. Goldberg, C. Harrelson 2005).

Under a cost layer the octile distance is a weak bound: a path through Nav2's inflation
costs up to twice its length, so A* settles nearly every cell of a warehouse before
reaching a goal 90 m away (nav2_warehouse: 1.2 M expansions, 0.18 s). A landmark ``L``
gives a much tighter one: with ``d(L, ·)`` the cost of the cheapest path from ``L`` on
the same graph and factors, the triangle inequality bounds the cost from ``v`` to the
goal ``t`` by ``|d(L, t) − d(L, v)|``, and the largest bound over several landmarks is
still consistent, so A* stays optimal (same costs, 4-6× fewer expansions at p95).

The table is one full Dijkstra per landmark, chosen farthest first (each landmark is the
node farthest from those before it), stored as float32 ``(nodes, K)`` so that one node's
bounds share a cache line. It is built once per geometry and factor array, on the first
cost search of a graph with at least :data:`MIN_NODES` nodes (nav2_warehouse: 16 landmarks,
108 MB, 4-5 s), and kept for the next searches (:data:`TABLES_KEPT` tables). Smaller
graphs are fast without it. A search builds it before it starts, one landmark at a time
with its deadline and cancel asked in between: a search stopped there answers stopped
and the next one goes on with the build. It is not built in the background, nor a search
run without it while it is built: the bound decides which of several equally cheap paths
A* returns, so every answer is the one the finished table gives, whenever it is asked.

float32 rounds each distance by at most half a unit in the last place of the largest,
so the bound is shrunk by that margin (:attr:`Landmarks.shrink`): every move costs at
least 1 (factors are at least 1), so the shrunk bound is consistent.
"""

from __future__ import annotations

import threading
import weakref
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from ..geometry import Geometry
from ..support.heap import heap_pop, heap_push
from .gridgraph import COST, DX, DY

__all__ = ["LANDMARKS", "MIN_NODES", "TABLES_KEPT", "TABLE_BYTES", "Landmarks", "landmarks_for"]

LANDMARKS = 16
"""Landmarks per table at most (fewer where :data:`TABLE_BYTES` would be exceeded)."""
MIN_LANDMARKS = 4
"""Below this many (a huge graph), no table is built: the bound would not pay for it."""
TABLE_BYTES = 128 << 20
"""The largest table built (4 bytes a node and landmark)."""
MIN_NODES = 500_000
"""Graphs with fewer valid nodes get no table (their cost searches take milliseconds)."""
TABLES_KEPT = 2
"""Tables kept, the last used (a fleet plans on one or two maps and layers)."""


@dataclass(frozen=True, eq=False)
class Landmarks:
    """Cost distances ``table[v, k]`` from landmark ``k`` (0 where unreachable) and the bound's shrink."""

    table: NDArray[np.float32]
    nodes: NDArray[np.int64]
    shrink: float

    def goal_interval(self, goals: NDArray[np.int64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Per landmark, the least and the largest distance over the goal's nodes (one node, or a
        virtual goal's links): the bound from ``v`` is ``v``'s distance outside that interval."""
        rows = self.table[goals].astype(np.float64)
        return np.ascontiguousarray(rows.min(axis=0)), np.ascontiguousarray(rows.max(axis=0))


@numba.njit(cache=True, nogil=True)
def cost_distances(mask, w, f, source):  # pragma: no cover - compiled
    """Dijkstra from ``source`` over the whole graph: each move costs its length times the mean
    of its end cells' factors (the cost A* minimises); ``inf`` where unreachable."""
    n = mask.shape[0]
    g = np.full(n, np.inf)
    closed = np.zeros(n, np.uint8)
    hf, hh = np.empty(n), np.empty(n)
    hn, pos = np.empty(n, np.int64), np.full(n, -1, np.int64)
    g[source] = 0.0
    size = heap_push(hf, hh, hn, pos, 0, source, 0.0, 0.0)
    while size > 0:
        u, size = heap_pop(hf, hh, hn, pos, size)
        closed[u] = 1
        m = mask[u]
        gu, fu = g[u], f[u]
        for k in range(8):
            if (m >> k) & 1:
                v = u + DX[k] + DY[k] * w
                if closed[v]:
                    continue
                ng = gu + COST[k] * 0.5 * (fu + f[v])
                if ng < g[v]:
                    g[v] = ng
                    size = heap_push(hf, hh, hn, pos, size, v, ng, 0.0)
    return g


class _Build:
    """A table in the making: one landmark's Dijkstra a :meth:`step`, so a search can stop between them
    (its deadline or a cancel) and the next search goes on from there. The landmarks and
    their order depend only on the graph and the factors, so the finished table does too."""

    def __init__(
        self, valid: NDArray[np.bool_], mask: NDArray[np.uint8], w: int, factors: NDArray[np.float64], count: int
    ) -> None:
        self.valid, self.mask, self.w, self.count = valid, mask, w, count
        self.f = np.ascontiguousarray(factors, dtype=np.float64).ravel()
        self.done, self.top = 0, 0.0
        self.lock = threading.Lock()
        self.reach: NDArray[np.bool_]  # set by the first step, with the three below
        self.nearest: NDArray[np.float64]
        self.table: NDArray[np.float32]
        self.nodes: NDArray[np.int64]

    def step(self) -> None:
        """Add the node farthest from the landmarks so far, with its distances (the first step
        also searches from the lowest valid node, whose component the landmarks cover)."""
        k = self.done
        if k == 0:
            near = cost_distances(self.mask, self.w, self.f, int(np.flatnonzero(self.valid)[0]))
            self.reach = np.isfinite(near)
            self.nearest = np.where(self.reach, near, -1.0)  # to the nearest landmark so far (the seed before the first)
            self.table = np.zeros((len(self.valid), self.count), dtype=np.float32)
            self.nodes = np.empty(self.count, dtype=np.int64)
        self.nodes[k] = int(np.argmax(self.nearest))
        d = np.where(self.reach, cost_distances(self.mask, self.w, self.f, int(self.nodes[k])), -1.0)
        self.table[:, k] = np.maximum(d, 0.0)
        self.top = max(self.top, float(d.max()))
        self.nearest = d if k == 0 else np.minimum(self.nearest, d)
        self.done = k + 1

    def finished(self) -> Landmarks:
        # rounding to float32 moves each entry by at most half a unit in the last place of the largest;
        # every move costs at least 1, so shrinking by that (and some) keeps the bound consistent
        err = float(np.spacing(np.float32(self.top))) + 1e-9 * self.top
        return Landmarks(self.table, self.nodes, 1.0 / (1.0 + 2.0 * err))


def landmarks_for(
    geo: Geometry, valid: NDArray[np.bool_], mask: NDArray[np.uint8], w: int, factors: NDArray[np.float64],
    stop: Callable[[], str | None] = lambda: None,
) -> Landmarks | str | None:  # fmt: skip
    """The table of this geometry's graph under ``factors``, built on first use; None when the graph
    is too small to need one or too large to afford one; ``stop``'s reason when it fired
    between two landmarks (the next call goes on with the build)."""
    count = min(LANDMARKS, TABLE_BYTES // max(1, 4 * len(valid)))
    if len(valid) < MIN_NODES or count < MIN_LANDMARKS or np.count_nonzero(valid) < MIN_NODES:
        return None
    with _LOCK:  # find the table, or begin one (building it takes no lock but its own)
        hit = _TABLES.get(geo, {}).get(id(factors))
        if hit is not None and hit[0]() is factors:
            _ORDER.move_to_end((id(geo), id(factors)))
            build = hit[1]
        else:
            build = _Build(valid, mask, w, factors, count)
            _remember(geo, factors, build)
    if isinstance(build, Landmarks):
        return build
    with build.lock:  # one thread extends a build at a time
        while build.done < build.count:
            if (why := stop()) is not None:
                return why
            build.step()
        table = build.finished()
    with _LOCK:
        per_geo = _TABLES.get(geo)
        if per_geo is not None and id(factors) in per_geo:
            per_geo[id(factors)] = (per_geo[id(factors)][0], table)
    return table


def _remember(geo: Geometry, factors: NDArray[np.float64], entry: _Build) -> None:
    """Keep ``entry`` for this geometry and factors, dropping the least recently used beyond :data:`TABLES_KEPT` (under the lock)."""
    _TABLES.setdefault(geo, {})[id(factors)] = (weakref.ref(factors), entry)
    _ORDER[(id(geo), id(factors))] = (weakref.ref(geo), id(factors))
    while len(_ORDER) > TABLES_KEPT:
        _, (geo_ref, fid) = _ORDER.popitem(last=False)
        old = geo_ref()
        if old is not None:
            _TABLES.get(old, {}).pop(fid, None)


def clear() -> None:
    """Drop every table (tests)."""
    with _LOCK:
        _TABLES.clear()
        _ORDER.clear()


_TABLES: weakref.WeakKeyDictionary[Geometry, dict[int, tuple[weakref.ref[NDArray[np.float64]], Landmarks | _Build]]] = (
    weakref.WeakKeyDictionary()
)
_ORDER: OrderedDict[tuple[int, int], tuple[weakref.ref[Geometry], int]] = OrderedDict()
_LOCK = threading.Lock()
