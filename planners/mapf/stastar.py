"""Space-time A* for one agent among others fixed in time: the low level of CBS and of LNS.

A state is ``(vertex, t)``; every action (a move to a 4-neighbour or a wait) costs 1, so
``g = t`` and ``f = t + dist(vertex, goal)`` with the exact BFS distance as heuristic
(admissible and consistent). What the agent must avoid comes as tables:

* ``occ[t, v]``: -1 free, -2 a vertex constraint (CBS), ``j >= 0`` agent ``j`` is there
  (LNS's reservation table). Agent entries also forbid swaps: ``v -> u`` between ``t``
  and ``t + 1`` is refused when ``occ[t, u] == occ[t + 1, v] >= 0``. Past the table's
  last row every cell is free, except
* ``rest[v]``: ``v`` is taken for good from that time on (an agent resting at its goal);
* edge constraints ``(ec_u[k] -> ec_v[k])`` between ``ec_t[k]`` and ``ec_t[k] + 1`` (CBS; few).

The goal counts only from ``goal_from`` on (every constraint and visitor of the goal
cell comes earlier), since the agent stays there for good. Among paths of one length,
ties go to fewer conflicts with the conflict-avoidance table ``cat`` / ``cat_rest``
(counts of other agents' presence, CBS), then to deeper states.

Duplicate states are found through an open-addressing table (keys ``t * V + v``) whose
slots are invalidated by a stamp instead of being cleared, so a call costs only what it
touches, whatever the horizon; :class:`SpaceTime` owns those buffers.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ..support.heap import lazy_pop, lazy_push
from .graph import UNREACHABLE

__all__ = ["BUDGET", "FOUND", "INF_TIME", "NONE", "SpaceTime"]

FOUND, NONE, BUDGET = 1, 0, 2
"""Outcomes: a path; no path within ``max_t`` (proof for that horizon); the node budget ran out."""

INF_TIME = np.int32(2**30)
"""``rest[v]`` of a cell nobody rests on."""


@njit(cache=True, nogil=True)
def _slot(tab_key, tab_stamp, stamp, key):
    """The slot of ``key`` (found or first free) in the open-addressing table."""
    mask = tab_key.shape[0] - 1
    s = (key * 2654435761) & mask
    while tab_stamp[s] == stamp and tab_key[s] != key:
        s = (s + 1) & mask
    return s


@njit(cache=True, nogil=True)
def _search(
    nbr, h, start, goal, occ, rest, ec_u, ec_v, ec_t, cat, cat_rest, goal_from, max_t, max_nodes,
    tab_key, tab_val, tab_stamp, stamp, nv, nt, npar, ncf, nclosed, hf, hh, hn,
):  # fmt: skip
    nvert = nbr.shape[0]
    max_nodes = min(max_nodes, nv.shape[0])
    rows = occ.shape[0]
    crows = cat.shape[0]
    if h[start] >= UNREACHABLE or h[start] > max_t:
        return NONE, np.empty(0, dtype=np.int32)
    nv[0] = start
    nt[0] = 0
    npar[0] = -1
    ncf[0] = 0
    nclosed[0] = 0
    count = 1
    s = _slot(tab_key, tab_stamp, stamp, np.int64(start))
    tab_stamp[s] = stamp
    tab_key[s] = start
    tab_val[s] = 0
    size = lazy_push(hf, hh, hn, 0, 0, float(h[start]), 0.0)
    final = -1
    while size > 0:
        node, _, size = lazy_pop(hf, hh, hn, size)
        if nclosed[node]:
            continue
        nclosed[node] = 1
        v = nv[node]
        t = nt[node]
        if v == goal and t >= goal_from:
            final = node
            break
        t1 = t + 1
        for k in range(5):
            u = v if k == 4 else nbr[v, k]
            if u < 0:
                continue
            hu = h[u]
            if hu >= UNREACHABLE or t1 + hu > max_t:
                continue
            if t1 >= rest[u]:
                continue
            if t1 < rows:
                o = occ[t1, u]
                if o != -1:
                    continue
                if u != v:
                    j = occ[t, u] if t < rows else -1
                    if j >= 0 and occ[t1, v] == j:
                        continue  # j moves u -> v while we move v -> u
            if u != v:
                bad = False
                for e in range(ec_t.shape[0]):
                    if ec_t[e] == t and ec_u[e] == v and ec_v[e] == u:
                        bad = True
                        break
                if bad:
                    continue
            cf = ncf[node]
            if t1 < crows:
                cf += cat[t1, u]
            if t1 >= cat_rest[u]:
                cf += 1
            key = np.int64(t1) * nvert + u
            sl = _slot(tab_key, tab_stamp, stamp, key)
            if tab_stamp[sl] == stamp:
                other = tab_val[sl]
                if nclosed[other] or ncf[other] <= cf:
                    continue
                if size >= hf.shape[0]:
                    return BUDGET, np.empty(0, dtype=np.int32)
                ncf[other] = cf
                npar[other] = node
                size = lazy_push(hf, hh, hn, size, other, float(t1 + hu), cf * 1e6 - t1)
                continue
            if count >= max_nodes or size >= hf.shape[0]:
                return BUDGET, np.empty(0, dtype=np.int32)
            tab_stamp[sl] = stamp
            tab_key[sl] = key
            tab_val[sl] = count
            nv[count] = u
            nt[count] = t1
            npar[count] = node
            ncf[count] = cf
            nclosed[count] = 0
            size = lazy_push(hf, hh, hn, size, count, float(t1 + hu), cf * 1e6 - t1)
            count += 1
    if final < 0:
        return NONE, np.empty(0, dtype=np.int32)
    path = np.empty(nt[final] + 1, dtype=np.int32)
    node = final
    while node >= 0:
        path[nt[node]] = nv[node]
        node = npar[node]
    return FOUND, path


_NO_EDGES = np.empty(0, dtype=np.int32)


class SpaceTime:
    """A reusable space-time A* (its buffers) on one graph's neighbour table.

    ``max_nodes`` bounds the states one call may generate (then it reports ``BUDGET``).
    """

    def __init__(self, nbr: NDArray[np.int32], max_nodes: int = 1 << 20) -> None:
        self.nbr = nbr
        cap = 1 << int(np.ceil(np.log2(2 * max_nodes)))
        self.tab_key = np.zeros(cap, dtype=np.int64)
        self.tab_val = np.zeros(cap, dtype=np.int32)
        self.tab_stamp = np.zeros(cap, dtype=np.int32)
        self.stamp = 0
        self.nv = np.empty(max_nodes, dtype=np.int32)
        self.nt = np.empty(max_nodes, dtype=np.int32)
        self.npar = np.empty(max_nodes, dtype=np.int32)
        self.ncf = np.empty(max_nodes, dtype=np.int32)
        self.nclosed = np.empty(max_nodes, dtype=np.uint8)
        heap = 5 * max_nodes
        self.hf = np.empty(heap)
        self.hh = np.empty(heap)
        self.hn = np.empty(heap, dtype=np.int64)
        nvert = nbr.shape[0]
        self.no_rest = np.full(nvert, INF_TIME, dtype=np.int32)
        self.no_cat = np.zeros((0, nvert), dtype=np.int16)

    def plan(
        self,
        h: NDArray[np.int32],
        start: int,
        goal: int,
        occ: NDArray[np.int32],
        *,
        rest: NDArray[np.int32] | None = None,
        goal_from: int = 0,
        max_t: int,
        edges: tuple[NDArray[np.int32], NDArray[np.int32], NDArray[np.int32]] | None = None,
        cat: NDArray[np.int16] | None = None,
        cat_rest: NDArray[np.int32] | None = None,
        max_nodes: int | None = None,
    ) -> tuple[int, NDArray[np.int32]]:
        """``(FOUND, path)`` (vertex per time, ``path[-1] == goal``), or ``(NONE | BUDGET, empty)``;
        ``max_nodes`` lowers the state budget of this call below the buffers' capacity."""
        self.stamp += 1
        if self.stamp >= 2**31 - 1:
            self.tab_stamp[:] = 0
            self.stamp = 1
        eu, ev, et = edges if edges is not None else (_NO_EDGES, _NO_EDGES, _NO_EDGES)
        status, path = _search(
            self.nbr, h, start, goal, occ,
            self.no_rest if rest is None else rest,
            eu, ev, et,
            self.no_cat if cat is None else cat,
            self.no_rest if cat_rest is None else cat_rest,
            goal_from, max_t, self.nv.shape[0] if max_nodes is None else max_nodes,
            self.tab_key, self.tab_val, self.tab_stamp, self.stamp,
            self.nv, self.nt, self.npar, self.ncf, self.nclosed, self.hf, self.hh, self.hn,
        )  # fmt: skip
        return int(status), path
