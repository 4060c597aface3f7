"""LaCAM* (Okumura, AAAI 2023 / IJCAI 2023): lazy search over configurations, PIBT as generator.

A high-level node is a *configuration* (every agent's vertex at one time). Search is a
depth-first walk over configurations: the top node asks PIBT for a successor, under
the next constraint set of the node's *low-level* tree, which is grown lazily, one
level per request: the level ``d`` children of a constraint set fix the vertex of the
``d``-th agent in the node's priority order to each of its 5 options. A node whose
tree is used up is dropped. Since every successor configuration is eventually
reachable through the constraint sets, the search is complete: it finds a solution
when one exists and, when its OPEN list empties without one, the instance has none.

After the first solution the search goes on (the "*" of LaCAM*): a configuration met
again gets a new edge, and costs are propagated Dijkstra-style along the known edges
(:meth:`_Search.rewire`), so a better way to an explored configuration lowers every
g behind it, the goal's included; nodes whose ``f = g + h`` cannot beat the goal's
``g`` are pruned. With an empty OPEN list the goal's g is optimal.

**Objective** (be precise about what "optimal" means): LaCAM*'s edge cost here is the
*sum of loss*, the number of agents not resting at their goal across the transition
(``h`` = sum of distances is admissible for it). It lower-bounds the §5 sum of costs,
which counts the waits of an agent that leaves its goal again; so an exhausted search
proves the sum-of-costs optimum only when the returned sum of costs equals the
proven loss optimum (``stats["loss_optimum"]``); :func:`solve` reports it that way.

The per-step work (PIBT) is compiled (:mod:`planners.mapf.pibt`); configurations are
hashed as their bytes (CPython's hash of a bytes object is one C loop). The high level
stays in Python, measured fast enough: on random-32-32-20 with 200 agents an iteration
costs ~140 µs, 40 % of it in PIBT (3 tries), and the first solution of 400 agents takes
~100 iterations (50-70 ms).
"""

from __future__ import annotations

import heapq
import random
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .instance import Instance
from .pibt import pibt_best

__all__ = ["LacamOutcome", "lacam"]

RESTART_RATE = 0.001
"""After a revisit, the chance that the start node (not the revisited one) is pushed back on
OPEN: an occasional restart of the depth-first walk from the top, as in LaCAM*."""


class _Low:
    """A low-level node: the constraint ``agent -> vertex`` added to its parent's set."""

    __slots__ = ("agent", "depth", "parent", "vertex")

    def __init__(self, parent: _Low | None, agent: int, vertex: int, depth: int) -> None:
        self.parent = parent
        self.agent = agent
        self.vertex = vertex
        self.depth = depth


class _Node:
    __slots__ = ("f", "g", "h", "order", "parent", "pri", "q", "succ", "tree")

    def __init__(self, q: NDArray[np.int32], parent: _Node | None, g: int, h: int, pri: NDArray[np.float64]) -> None:
        self.q = q
        self.parent = parent
        self.g = g
        self.h = h
        self.f = g + h
        self.pri = pri
        self.order = np.argsort(-pri, kind="stable").astype(np.int32)
        self.tree: deque[_Low] = deque([_Low(None, -1, -1, 0)])
        self.succ: dict[int, _Node] = {}  # id(node) -> node: known successors (for rewiring)


@dataclass
class LacamOutcome:
    """What the search produced: the configurations from start to goal (None: none found) and stats."""

    configs: NDArray[np.int32] | None
    exhausted: bool
    stats: dict[str, Any] = field(default_factory=dict)


class _Search:
    def __init__(self, inst: Instance, seed: int, tries: int, swap: bool) -> None:
        self.tries = tries
        self.swap = swap
        self.inst = inst
        self.nbr = inst.graph.nbr
        self.dist = inst.dist
        self.goal = np.ascontiguousarray(inst.goal_v, dtype=np.int32)
        n, nv = inst.n_agents, inst.graph.n_vertices
        self.n = n
        self.rows = np.arange(n)
        self.rand = random.Random(seed)
        self.rng = np.array([(seed * 2654435761 + 1) & 0x7FFF_FFFF_FFFF_FFFF], dtype=np.int64)
        self.occ_now = np.full(nv, -1, dtype=np.int32)
        self.occ_next = np.full(nv, -1, dtype=np.int32)
        self.cand = np.empty((n, 5), dtype=np.int32)
        self.keys = np.empty((n, 5), dtype=np.float64)
        self.empty = np.empty(0, dtype=np.int32)
        self.explored: dict[bytes, _Node] = {}
        self.open: list[_Node] = []
        self.goal_node: _Node | None = None
        self.iterations = 0
        self.pibt_calls = 0
        self.pibt_fails = 0
        self.rewires = 0

    def h(self, q: NDArray[np.int32]) -> int:
        return int(self.dist[self.rows, q].sum())

    def loss(self, q1: NDArray[np.int32], q2: NDArray[np.int32]) -> int:
        """Edge cost: agents not at their goal on both sides of the transition."""
        return int(np.count_nonzero((q1 != self.goal) | (q2 != self.goal)))

    def new_node(self, q: NDArray[np.int32], parent: _Node | None, loss: int = 0, h: int = 0) -> _Node:
        if parent is None:
            pri = self.dist[self.rows, q] / 10_000.0  # farther agents first
            node = _Node(q, None, 0, self.h(q), pri)
        else:
            at_goal = q == self.goal
            pri = np.where(at_goal, parent.pri - np.floor(parent.pri), parent.pri + 1.0)
            node = _Node(q, parent, parent.g + loss, h, pri)
            parent.succ[id(node)] = node  # moves are reversible: the edge is known both ways
            node.succ[id(parent)] = parent
        self.explored[q.tobytes()] = node
        if node.h == 0 and self.goal_node is None:
            self.goal_node = node
        return node

    def rewire(self, start: _Node) -> None:
        """Dijkstra from ``start`` over the known successor edges: lower every g that can be lowered."""
        heap = [(start.g, id(start), start)]
        goal = self.goal_node
        while heap:
            g0, _, u = heapq.heappop(heap)
            if g0 != u.g:
                continue
            for v in u.succ.values():
                g = u.g + self.loss(u.q, v.q)
                if g < v.g:
                    v.g = g
                    v.f = g + v.h
                    v.parent = u
                    heapq.heappush(heap, (g, id(v), v))
                    if goal is not None and v.f < goal.g:
                        self.open.append(v)

    def constraints(self, low: _Low) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        if low.depth == 0:
            return self.empty, self.empty
        who = np.empty(low.depth, dtype=np.int32)
        where = np.empty(low.depth, dtype=np.int32)
        k = low.depth - 1
        c: _Low | None = low
        while c is not None and c.depth > 0:
            who[k] = c.agent
            where[k] = c.vertex
            k -= 1
            c = c.parent
        return who, where

    def run(self, first_deadline: float, improve_until: float, share: float, max_node_entries: int) -> LacamOutcome:
        t0 = time.perf_counter()
        root = self.new_node(np.ascontiguousarray(self.inst.start_v, dtype=np.int32), None)
        self.open.append(root)
        first_at: float | None = None if self.goal_node is None else 0.0
        final_deadline = improve_until
        if first_at is not None:
            final_deadline = t0 + share * (improve_until - t0)
        exhausted = False
        stop = "anytime_budget"
        q_to = np.empty(self.n, dtype=np.int32)
        scratch = np.empty(self.n, dtype=np.int32)
        while True:
            if not self.open:
                exhausted = True
                stop = "exhausted"
                break
            now = time.perf_counter()
            if self.goal_node is None:
                if now >= first_deadline:
                    stop = "deadline"
                    break
            elif now >= final_deadline:
                break
            if self.goal_node is not None and len(self.explored) * self.n > max_node_entries:
                stop = "memory"  # only the anytime phase is capped: a first solution is worth the memory
                break
            self.iterations += 1
            node = self.open[-1]
            goal = self.goal_node
            if goal is not None:
                if first_at is None:
                    first_at = now - t0
                    final_deadline = now + share * (improve_until - now)
                    if now >= final_deadline:
                        break
                if node.f >= goal.g:
                    self.open.pop()
                    continue
            if not node.tree:
                self.open.pop()
                continue
            low = node.tree.popleft()
            if low.depth < self.n:
                i = int(node.order[low.depth])
                v = int(node.q[i])
                opts = [int(u) for u in self.nbr[v] if u >= 0]
                opts.append(v)
                self.rand.shuffle(opts)
                for u in opts:
                    node.tree.append(_Low(low, i, u, low.depth + 1))
            who, where = self.constraints(low)
            self.pibt_calls += 1
            ok, loss, h = pibt_best(
                self.nbr, self.dist, self.goal, node.q, node.order, who, where, q_to, scratch,
                self.occ_now, self.occ_next, self.rng, self.cand, self.keys, self.swap, self.tries,
            )
            if not ok:
                self.pibt_fails += 1
                continue
            key = q_to.tobytes()
            known = self.explored.get(key)
            if known is None:
                self.open.append(self.new_node(q_to.copy(), node, loss, h))
                continue
            node.succ[id(known)] = known
            known.succ[id(node)] = node
            self.rewires += 1
            if node.g + loss < known.g:
                known.g = node.g + loss
                known.f = known.g + known.h
                known.parent = node
                self.rewire(known)
            target = root if self.rand.random() < RESTART_RATE else known
            goal = self.goal_node
            if goal is None or target.f < goal.g:
                self.open.append(target)
        if first_at is None and self.goal_node is not None:
            first_at = time.perf_counter() - t0
        stats: dict[str, Any] = {
            "iterations": self.iterations,
            "nodes": len(self.explored),
            "pibt_calls": self.pibt_calls,
            "pibt_failures": self.pibt_fails,
            "revisits": self.rewires,
            "first_solution_s": first_at,
            "lacam_s": time.perf_counter() - t0,
            "lacam_stop": stop,
            "objective": "sum_of_loss",
        }
        configs = None
        if self.goal_node is not None:
            chain = []
            c: _Node | None = self.goal_node
            while c is not None:
                chain.append(c.q)
                c = c.parent
            configs = np.stack(chain[::-1])
            stats["loss"] = self.goal_node.g
            if exhausted:
                stats["loss_optimum"] = self.goal_node.g
        return LacamOutcome(configs, exhausted, stats)


def lacam(
    inst: Instance,
    *,
    first_deadline: float,
    improve_until: float,
    share: float = 1.0,
    seed: int = 0,
    pibt_tries: int = 3,
    swap: bool = True,
    max_node_entries: int = 20_000_000,
) -> LacamOutcome:
    """Run LaCAM* until a solution by ``first_deadline`` (``time.perf_counter()`` values), then
    improve it for ``share`` of the time left until ``improve_until``; stops early when the
    search space is exhausted.

    ``max_node_entries`` caps ``nodes x agents`` (each node keeps its configuration, order
    and priorities, 16 bytes an agent): the anytime phase stops there, to bound memory.
    """
    return _Search(inst, seed, pibt_tries, swap).run(first_deadline, improve_until, share, max_node_entries)
