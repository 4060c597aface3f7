"""Anytime refinement of a solution by large neighbourhood search (MAPF-LNS, Li et al., IJCAI 2021).

LaCAM*'s own anytime search improves slowly on large instances: it revisits whole
configurations, and one better step for one agent is a new configuration among
millions. Re-planning a few agents at a time against all the others fixed is much
faster, and LaCAM3 (Okumura, AAMAS 2024) refines its solutions this way too.

One iteration: pick a *neighbourhood* of ``k`` agents, take their paths out of the
reservation table, re-plan them one by one in random order with space-time A*
(:mod:`planners.mapf.stastar`) against everyone else (prioritised planning), and keep
the new paths iff their sum of costs is smaller, else put the old ones back. Each
new path may cost at most what the old neighbourhood cost minus the others' lower
bounds, so a hopeless re-plan fails at once. Every accepted state is a valid
solution, so the sum of costs only ever goes down.

Neighbourhoods (chosen by adaptive weights, rewarded by the improvement they bring):

* *agent-based*: the most delayed agent not recently chosen, and the agents standing
  on its own shortest path at the times it would pass;
* *map-based*: the agents that visit the cells around a random junction (degree >= 3);
* *random*: ``k`` agents uniformly.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .instance import Instance
from .stastar import FOUND, INF_TIME, SpaceTime

__all__ = ["refine"]

_STRATEGIES = ("agent", "map", "random")
_REACTION = 0.1
NODES_PER_S = 1_000_000
"""A low estimate of space-time A*'s states per second (measured 1-2 M), for its budget near the deadline."""


class _Refiner:
    def __init__(self, inst: Instance, paths: list[NDArray[np.int32]], seed: int, k: int) -> None:
        self.inst = inst
        self.nbr = inst.graph.nbr
        self.dist = inst.dist
        self.goal = inst.goal_v.astype(np.int64)
        self.lb = inst.shortest
        self.n = inst.n_agents
        self.nv = inst.graph.n_vertices
        self.k = max(1, min(k, self.n))
        self.rng = np.random.default_rng(seed)
        self.st = SpaceTime(self.nbr, max_nodes=1 << 17)
        self.paths = [np.asarray(p, dtype=np.int32) for p in paths]
        self.cost = np.array([len(p) - 1 for p in self.paths], dtype=np.int64)
        self.rest = np.full(self.nv, INF_TIME, dtype=np.int32)
        horizon = int(self.cost.max()) + 1
        self.occ = np.full((horizon + 32, self.nv), -1, dtype=np.int32)
        for i, p in enumerate(self.paths):
            self._insert(i, p)
        self.junctions = np.flatnonzero((self.nbr >= 0).sum(axis=1) >= 3)
        self.tabu: set[int] = set()
        self.weights = np.ones(len(_STRATEGIES))

    # ---------------------------------------------------------------- table

    def _insert(self, i: int, p: NDArray[np.int32]) -> None:
        if len(p) > self.occ.shape[0]:
            grown = np.full((len(p) + len(p) // 2, self.nv), -1, dtype=np.int32)
            grown[: self.occ.shape[0]] = self.occ
            self.occ = grown
        self.occ[np.arange(len(p)), p] = i
        self.rest[self.goal[i]] = len(p) - 1

    def _remove(self, i: int) -> None:
        p = self.paths[i]
        self.occ[np.arange(len(p)), p] = -1
        self.rest[self.goal[i]] = INF_TIME

    # -------------------------------------------------------- neighbourhoods

    def _fill(self, chosen: list[int]) -> list[int]:
        """Top ``chosen`` up to ``k`` distinct agents at random."""
        seen = set(chosen)
        while len(chosen) < self.k:
            a = int(self.rng.integers(self.n))
            if a not in seen:
                seen.add(a)
                chosen.append(a)
        return chosen

    def _agent_based(self) -> list[int]:
        delay = self.cost - self.lb
        if len(self.tabu) >= self.n or not (delay > 0).any():
            self.tabu.clear()
        cand = np.argsort(-delay, kind="stable")
        a = next((int(c) for c in cand if int(c) not in self.tabu), int(cand[0]))
        self.tabu.add(a)
        chosen = [a]
        seen = {a}
        # walk a's own shortest path; collect whoever stands on it when a would pass
        v = int(self.inst.start_v[a])
        d = self.dist[a]
        horizon = self.occ.shape[0]
        t = 0
        while len(chosen) < self.k:
            for dt in (0, 1):
                tt = t + dt
                j = int(self.occ[tt, v]) if tt < horizon else -1
                if j >= 0 and j not in seen:
                    seen.add(j)
                    chosen.append(j)
            if d[v] == 0:
                break
            nxt = [int(u) for u in self.nbr[v] if u >= 0 and d[u] == d[v] - 1]
            v = nxt[int(self.rng.integers(len(nxt)))]
            t += 1
        return self._fill(chosen[: self.k])

    def _map_based(self) -> list[int]:
        if self.junctions.size == 0:
            return self._fill([])
        root = int(self.junctions[self.rng.integers(self.junctions.size)])
        horizon = int(self.cost.max()) + 1
        chosen: list[int] = []
        seen: set[int] = set()
        frontier = [root]
        visited = {root}
        while frontier and len(chosen) < self.k:
            nxt: list[int] = []
            for v in frontier:
                for j in np.unique(self.occ[:horizon, v]).tolist():
                    if j >= 0 and j not in seen:
                        seen.add(j)
                        chosen.append(j)
                for u in self.nbr[v].tolist():
                    if u >= 0 and u not in visited:
                        visited.add(u)
                        nxt.append(u)
            frontier = nxt
        return self._fill(chosen[: self.k])

    # ------------------------------------------------------------- one step

    def _replan(self, group: list[int], deadline: float) -> int:
        """Try new paths for ``group``; returns the improvement kept (0: old paths restored).

        Gives up (and restores) at ``deadline``; each search's state budget shrinks with the
        time left (``NODES_PER_S``), so the overshoot stays a few milliseconds."""
        old = {i: self.paths[i] for i in group}
        old_sum = int(self.cost[group].sum())
        for i in group:
            self._remove(i)
        order = [group[j] for j in self.rng.permutation(len(group))]
        lbs = [int(self.lb[i]) for i in order]
        left = sum(lbs)
        spent = 0
        new: dict[int, NDArray[np.int32]] = {}
        ok = True
        for idx, i in enumerate(order):
            time_left = deadline - time.perf_counter()
            if time_left <= 0:
                ok = False
                break
            left -= lbs[idx]
            bound = old_sum - 1 - spent - left
            used = int(self.cost.max()) + 1
            col = np.flatnonzero(self.occ[:used, self.goal[i]] != -1)
            goal_from = int(col[-1]) + 1 if col.size else 0
            max_t = min(bound, used + self.nv)
            if max_t < max(goal_from, lbs[idx]):
                ok = False
                break
            status, p = self.st.plan(
                self.dist[i], int(self.inst.start_v[i]), int(self.goal[i]), self.occ,
                rest=self.rest, goal_from=goal_from, max_t=max_t, max_nodes=max(256, int(time_left * NODES_PER_S)),
            )  # fmt: skip
            if status != FOUND:
                ok = False
                break
            new[i] = p
            spent += len(p) - 1
            self.paths[i] = p
            self.cost[i] = len(p) - 1
            self._insert(i, p)
        if ok and spent < old_sum:
            return old_sum - spent
        for i in new:
            self._remove(i)
        for i in group:
            self.paths[i] = old[i]
            self.cost[i] = len(old[i]) - 1
            self._insert(i, old[i])
        return 0

    def run(self, deadline: float) -> dict[str, Any]:
        iters = accepted = 0
        start_soc = int(self.cost.sum())
        lb = int(self.lb.sum())
        while time.perf_counter() < deadline and int(self.cost.sum()) > lb:
            s = int(self.rng.choice(len(_STRATEGIES), p=self.weights / self.weights.sum()))
            name = _STRATEGIES[s]
            group = self._agent_based() if name == "agent" else self._map_based() if name == "map" else self._fill([])
            gain = self._replan(group, deadline)
            iters += 1
            accepted += gain > 0
            self.weights[s] = (1 - _REACTION) * self.weights[s] + _REACTION * max(gain / len(group), 0.05)
        return {
            "lns_iterations": iters,
            "lns_accepted": accepted,
            "lns_start_sum_of_costs": start_soc,
            "lns_sum_of_costs": int(self.cost.sum()),
        }


def refine(
    inst: Instance, paths: list[NDArray[np.int32]], *, deadline: float, seed: int = 0, neighbourhood: int = 8
) -> tuple[list[NDArray[np.int32]], dict[str, Any]]:
    """Improve a valid solution (vertex-id paths, each ending at its last arrival) until
    ``deadline`` (a ``time.perf_counter()`` value) or the lower bound; returns the paths and stats."""
    r = _Refiner(inst, paths, seed, neighbourhood)
    stats = r.run(deadline)
    return r.paths, stats
