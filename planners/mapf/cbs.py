"""Conflict-Based Search (Sharon et al., AIJ 2015) for the optimal sum of costs, with ICBS's improvements.

The high level is a best-first search over constraint trees: a node holds one path per
agent, each optimal under that agent's constraints, ordered by the sum of costs. The
first conflict-free node popped is optimal (costs only grow down the tree), so CBS
reports ``proven_optimal`` when it gets there before the deadline.

Improvements kept (Boyarski et al., IJCAI 2015, "ICBS"):

* **conflict-avoidance table**: the low level breaks ties between paths of equal length
  by the number of conflicts with the other agents' current paths;
* **cardinal conflicts first**: a conflict is cardinal for an agent when its MDD (all its
  shortest paths under its constraints) has a single cell at that time, so any
  resolution raises its cost; splitting a cardinal (then semi-cardinal) conflict first
  raises the lower bound fastest. MDD widths are computed by a compiled forward /
  backward sweep over the time-expanded graph and cached per node and agent;
* **bypass**: a child with the same cost and fewer conflicts hands its path back to the
  parent, which is expanded again instead of branching;
* **CG heuristic** (Felner et al., ICAPS 2018, "CBSH"): each cardinal conflict raises the
  cost of one of its two agents by at least 1, so a minimum vertex cover of the graph of
  cardinal conflicts is an admissible estimate ``h``; nodes are ordered by ``soc + h``
  (then fewer conflicts), and the first conflict-free node popped is still optimal.

Vertex conflict ``(i, j, v, t)``: children forbid ``v`` at ``t`` to ``i`` resp. ``j``. Edge
conflict (``i`` moves ``u -> v`` while ``j`` moves ``v -> u``): children forbid those moves.
"""

from __future__ import annotations

import heapq
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .instance import Instance
from .stastar import FOUND, INF_TIME, SpaceTime

__all__ = ["CbsOutcome", "cbs"]

_VERTEX, _EDGE = 0, 1


@njit(cache=True, nogil=True)
def _mdd_widths(nbr, h, start, goal, cost, occ, ec_u, ec_v, ec_t):
    """Width of each layer ``t = 0 .. cost`` of the agent's MDD (its shortest paths under the constraints)."""
    nv = nbr.shape[0]
    rows = occ.shape[0]
    fw = np.zeros((cost + 1, nv), dtype=np.uint8)
    fw[0, start] = 1
    for t in range(cost):
        for v in range(nv):
            if not fw[t, v]:
                continue
            for k in range(5):
                u = v if k == 4 else nbr[v, k]
                if u < 0 or h[u] > cost - t - 1:
                    continue
                if t + 1 < rows and occ[t + 1, u] != -1:
                    continue
                bad = False
                for e in range(ec_t.shape[0]):
                    if ec_t[e] == t and ec_u[e] == v and ec_v[e] == u:
                        bad = True
                if not bad:
                    fw[t + 1, u] = 1
    widths = np.zeros(cost + 1, dtype=np.int32)
    keep = np.zeros((cost + 1, nv), dtype=np.uint8)
    if fw[cost, goal]:
        keep[cost, goal] = 1
        widths[cost] = 1
    for t in range(cost - 1, -1, -1):
        for v in range(nv):
            if not fw[t, v]:
                continue
            for k in range(5):
                u = v if k == 4 else nbr[v, k]
                if u < 0 or not keep[t + 1, u]:
                    continue
                bad = False
                for e in range(ec_t.shape[0]):
                    if ec_t[e] == t and ec_u[e] == v and ec_v[e] == u:
                        bad = True
                if not bad:
                    keep[t, v] = 1
                    widths[t] += 1
                    break
    return widths


class _Node:
    __slots__ = ("agent", "con", "conflicts", "cost", "depth", "h", "mdd", "parent", "paths", "ranks", "soc", "tables")

    def __init__(self, parent: _Node | None, agent: int, con: tuple[int, int, int, int] | None, paths: list[NDArray[np.int32]]) -> None:
        self.parent = parent
        self.agent = agent  # the agent constrained here (-1 at the root)
        self.con = con  # (kind, a, b, t): vertex a at t, or the move a -> b between t and t + 1
        self.paths = paths
        self.cost = np.array([len(p) - 1 for p in paths], dtype=np.int64)
        self.soc = int(self.cost.sum())
        self.depth: int = 0 if parent is None else parent.depth + 1
        self.mdd: dict[int, NDArray[np.int32]] = {} if parent is None else {k: v for k, v in parent.mdd.items() if k != agent}
        self.conflicts: list[tuple[int, int, int, int, int, int]] = []
        self.ranks: list[int] = []
        self.h = 0
        self.tables: tuple[NDArray[np.int32], tuple[NDArray[np.int32], NDArray[np.int32], NDArray[np.int32]], int] | None = None


@njit(cache=True, nogil=True)
def _conflict_kernel(table, nv):
    """All pairwise conflicts of a padded ``(T, n)`` vertex table, as rows ``(kind, i, j, a, b, t)``."""
    horizon, n = table.shape
    out = np.empty((2 * horizon * n + 1, 6), dtype=np.int64)
    count = 0
    here = np.full(nv, -1, dtype=np.int64)  # agent at a vertex at time t
    for t in range(horizon):
        for i in range(n):
            v = table[t, i]
            j = here[v]
            if j >= 0:
                out[count, 0] = 0
                out[count, 1] = min(i, j)
                out[count, 2] = max(i, j)
                out[count, 3] = v
                out[count, 4] = -1
                out[count, 5] = t
                count += 1
            here[v] = i
        if t + 1 < horizon:
            for i in range(n):
                a = table[t, i]
                b = table[t + 1, i]
                if a == b:
                    continue
                j = here[b]  # the agent that was at b at time t
                if j > i and table[t + 1, j] == a:
                    out[count, 0] = 1
                    out[count, 1] = i
                    out[count, 2] = j
                    out[count, 3] = a
                    out[count, 4] = b
                    out[count, 5] = t
                    count += 1
        for i in range(n):
            here[table[t, i]] = -1
    return out[:count]


def _conflicts(paths: list[NDArray[np.int32]], nv: int) -> list[tuple[int, int, int, int, int, int]]:
    """Every pairwise conflict: ``(kind, i, j, a, b, t)`` (vertex: a at t; edge: i moves a -> b, j b -> a)."""
    horizon = max(len(p) for p in paths)
    table = np.empty((horizon, len(paths)), dtype=np.int64)
    for i, p in enumerate(paths):
        table[: len(p), i] = p
        table[len(p) :, i] = p[-1]
    return [tuple(row) for row in _conflict_kernel(table, nv).tolist()]


def _vertex_cover(edges: list[tuple[int, int]]) -> int:
    """Size of a minimum vertex cover (exact branch and bound; a maximal matching's size, a lower
    bound too, when the graph is large). An admissible bound on the cost the cardinal conflicts add."""
    if not edges:
        return 0
    if len(edges) > 40:
        used: set[int] = set()
        size = 0
        for a, b in edges:
            if a not in used and b not in used:
                used.update((a, b))
                size += 1
        return size

    best = len({v for e in edges for v in e})

    def branch(es: list[tuple[int, int]], k: int) -> None:
        nonlocal best
        if k >= best:
            return
        if not es:
            best = k
            return
        a, b = es[0]
        branch([e for e in es if a not in e], k + 1)
        branch([e for e in es if b not in e], k + 1)

    branch(edges, 0)
    return best


@dataclass
class CbsOutcome:
    paths: list[NDArray[np.int32]] | None
    proven_optimal: bool
    stats: dict[str, Any] = field(default_factory=dict)


class _Cbs:
    def __init__(self, inst: Instance, deadline: float) -> None:
        self.inst = inst
        self.nbr = inst.graph.nbr
        self.nv = inst.graph.n_vertices
        self.dist = inst.dist
        self.start = inst.start_v.astype(np.int64)
        self.goal = inst.goal_v.astype(np.int64)
        self.n = inst.n_agents
        self.deadline = deadline
        self.st = SpaceTime(self.nbr, max_nodes=1 << 19)
        self.expanded = self.generated = self.low_level = self.bypasses = 0
        self.cardinal = self.semi = self.non = 0

    def constraints(
        self, node: _Node, agent: int
    ) -> tuple[NDArray[np.int32], tuple[NDArray[np.int32], NDArray[np.int32], NDArray[np.int32]], int]:
        """(vertex-constraint table, edge constraint arrays, earliest time the goal may be final)."""
        if agent == node.agent and node.tables is not None:
            return node.tables
        verts: list[tuple[int, int]] = []
        edges: list[tuple[int, int, int]] = []
        c: _Node | None = node
        while c is not None:
            if c.agent == agent and c.con is not None:
                kind, a, b, t = c.con
                if kind == _VERTEX:
                    verts.append((a, t))
                else:
                    edges.append((a, b, t))
            c = c.parent
        rows = 1 + max((t for _, t in verts), default=-1)
        occ = np.full((rows, self.nv), -1, dtype=np.int32)
        goal_from = 0
        g = int(self.goal[agent])
        for v, t in verts:
            occ[t, v] = -2
            if v == g:
                goal_from = max(goal_from, t + 1)
        eu, ev, et = (np.array([e[k] for e in edges], dtype=np.int32) for k in range(3))
        out = (occ, (eu, ev, et), goal_from)
        if agent == node.agent:
            node.tables = out
        return out

    def cat(self, paths: list[NDArray[np.int32]], agent: int) -> tuple[NDArray[np.int16], NDArray[np.int32]]:
        """Conflict-avoidance table of everyone but ``agent``: visits per ``(t, v)``, and where they rest."""
        others = [p for j, p in enumerate(paths) if j != agent and len(p)]
        rest = np.full(self.nv, INF_TIME, dtype=np.int32)
        if not others:
            return np.zeros((0, self.nv), dtype=np.int16), rest
        lens = np.array([len(p) for p in others])
        horizon = int(lens.max())
        flat = np.concatenate(others).astype(np.int64)
        t = np.arange(flat.size) - np.repeat(np.cumsum(lens) - lens, lens)  # each visit's time
        cat = np.bincount(t * self.nv + flat, minlength=horizon * self.nv).astype(np.int16).reshape(horizon, self.nv)
        ends = np.array([j for j, p in enumerate(paths) if j != agent and len(p)])
        rest[self.goal[ends]] = lens
        return cat, rest

    def plan(self, node: _Node, agent: int, paths: list[NDArray[np.int32]]) -> NDArray[np.int32] | None:
        occ, ec, goal_from = self.constraints(node, agent)
        cat, cat_rest = self.cat(paths, agent)
        self.low_level += 1
        max_t = max(occ.shape[0], goal_from) + self.nv
        status, p = self.st.plan(
            self.dist[agent], int(self.start[agent]), int(self.goal[agent]), occ,
            goal_from=goal_from, max_t=max_t, edges=ec, cat=cat, cat_rest=cat_rest,
        )  # fmt: skip
        return p if status == FOUND else None

    def widths(self, node: _Node, agent: int) -> NDArray[np.int32]:
        w = node.mdd.get(agent)
        if w is None:
            occ, (eu, ev, et), _ = self.constraints(node, agent)
            w = _mdd_widths(
                self.nbr, self.dist[agent], int(self.start[agent]), int(self.goal[agent]), int(node.cost[agent]), occ, eu, ev, et
            )
            node.mdd[agent] = w
        return w

    def _singleton(self, node: _Node, agent: int, t: int) -> bool:
        """Is the agent's MDD a single cell at ``t`` (or is it resting at its goal by then)?"""
        if t >= node.cost[agent]:
            return True
        return bool(self.widths(node, agent)[t] == 1)

    def classify(self, node: _Node) -> None:
        """Rank every conflict (0 cardinal, 1 semi-cardinal, 2 non-cardinal) and set the node's
        heuristic: a minimum vertex cover of the cardinal conflicts' agents (CBSH's CG heuristic)."""
        ranks = []
        edges = set()
        for kind, i, j, _, _, t in node.conflicts:
            single = 0
            for ag in (i, j):
                if kind == _VERTEX:
                    single += self._singleton(node, ag, t)
                else:
                    single += self._singleton(node, ag, t) and self._singleton(node, ag, t + 1)
            ranks.append(2 - single)
            if single == 2:
                edges.add((i, j))
        node.ranks = ranks
        node.h = _vertex_cover(sorted(edges))

    def choose(self, node: _Node) -> tuple[int, int, int, int, int, int]:
        # cardinal first; among equals vertex conflicts before edge conflicts, then the earliest
        # (on random-32-32-20, 30-40 agents, vertex-first expands 5-16x fewer nodes than earliest-first)
        k = min(range(len(node.ranks)), key=lambda c: (node.ranks[c], node.conflicts[c][0], node.conflicts[c][5]))
        rank = node.ranks[k]
        if rank == 0:
            self.cardinal += 1
        elif rank == 1:
            self.semi += 1
        else:
            self.non += 1
        return node.conflicts[k]

    def run(self) -> CbsOutcome:
        t0 = time.perf_counter()
        paths: list[NDArray[np.int32]] = [np.empty(0, dtype=np.int32)] * self.n
        root = _Node(None, -1, None, [np.array([s], dtype=np.int32) for s in self.start])
        for i in range(self.n):
            if time.perf_counter() >= self.deadline:
                return CbsOutcome(None, False, self._stats(t0, "deadline"))
            p = self.plan(root, i, paths)
            if p is None:
                return CbsOutcome(None, False, self._stats(t0, "no_path"))
            paths[i] = p
        root = _Node(None, -1, None, paths)
        root.conflicts = _conflicts(root.paths, self.nv)
        self.classify(root)
        seq = 0
        heap: list[tuple[int, int, int, _Node]] = [(root.soc + root.h, len(root.conflicts), seq, root)]
        while heap:
            if time.perf_counter() >= self.deadline:
                return CbsOutcome(None, False, self._stats(t0, "deadline"))
            _, _, _, node = heapq.heappop(heap)
            if not node.conflicts:
                stats = self._stats(t0, "solved")
                stats["sum_of_costs"] = node.soc
                return CbsOutcome(node.paths, True, stats)
            self.expanded += 1
            kind, i, j, a, b, t = self.choose(node)
            if kind == _VERTEX:
                splits = [(i, (_VERTEX, a, -1, t)), (j, (_VERTEX, a, -1, t))]
            else:
                splits = [(i, (_EDGE, a, b, t)), (j, (_EDGE, b, a, t))]
            children = []
            bypassed = False
            for agent, con in splits:
                child = _Node(node, agent, con, list(node.paths))
                p = self.plan(child, agent, node.paths)
                if p is None:
                    continue
                child.paths[agent] = p
                child.cost[agent] = len(p) - 1
                child.soc = int(child.cost.sum())
                child.conflicts = _conflicts(child.paths, self.nv)
                self.generated += 1
                if child.soc == node.soc and len(child.conflicts) < len(node.conflicts):
                    # bypass: the path also satisfies the parent's constraints (and its MDD is the
                    # parent's: same constraints, same cost); keep the parent
                    node.paths = child.paths
                    node.cost = child.cost
                    node.conflicts = child.conflicts
                    self.classify(node)
                    self.bypasses += 1
                    bypassed = True
                    break
                self.classify(child)
                children.append(child)
            if bypassed:
                seq += 1
                heapq.heappush(heap, (node.soc + node.h, len(node.conflicts), seq, node))
                continue
            for child in children:
                seq += 1
                heapq.heappush(heap, (child.soc + child.h, len(child.conflicts), seq, child))
        return CbsOutcome(None, False, self._stats(t0, "exhausted"))

    def _stats(self, t0: float, stop: str) -> dict[str, Any]:
        return {
            "cbs_stop": stop,
            "nodes_expanded": self.expanded,
            "nodes_generated": self.generated,
            "low_level_searches": self.low_level,
            "bypasses": self.bypasses,
            "conflicts_cardinal": self.cardinal,
            "conflicts_semi_cardinal": self.semi,
            "conflicts_non_cardinal": self.non,
            "cbs_s": time.perf_counter() - t0,
        }


def cbs(inst: Instance, *, deadline: float) -> CbsOutcome:
    """Optimal sum of costs by CBS, or ``paths=None`` when ``deadline`` (a ``time.perf_counter()`` value) comes first.

    ``cbs_stop`` in the stats: ``solved``; ``deadline``; ``exhausted`` (every branch died: the
    instance has no solution); ``no_path`` (an agent has no path at all).
    """
    return _Cbs(inst, deadline).run()
