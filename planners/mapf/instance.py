"""A MAPF instance (§5 of DESIGN.md): one grid, ``n`` agents, a start and a goal each.

Everything is checked once, in :meth:`Instance.create`, so the solvers can trust their
input: points in bounds and on free cells, no two agents on one start or one goal, no
more agents than free cells, and each goal in its start's 4-connected component (an
agent whose goal lies in another component makes the instance infeasible, and the
labelling proves it, so it is refused as ``goal_unreachable`` instead of being searched).

Grids follow gridplan: ``grid[y, x]`` True where blocked; points are ``[x, y]``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ..formats.movingai import load_map, load_scen, parse_map, parse_scen, scenario_map_path
from ..problem import parse_grid
from .errors import MapfInputError
from .graph import Graph, bfs_tables, build_graph

__all__ = ["Instance", "load_instance", "parse_instance"]


def _points(value: Any, what: str) -> NDArray[np.int64]:
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise MapfInputError("invalid_instance", f"{what} must be an (n, 2) array of integers: {exc}") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        raise MapfInputError("invalid_instance", f"{what} must be a non-empty (n, 2) array of [x, y], got shape {arr.shape}")
    integral = arr.dtype.kind in "iu" or (arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)))
    if not integral:
        raise MapfInputError("invalid_instance", f"{what} must hold integer cells [x, y]")
    out = arr.astype(np.int64)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class Instance:
    """A checked MAPF instance; build it with :meth:`create` or the loaders, not directly.

    Attributes
    ----------
    grid : (H, W) read-only bool array, True where blocked.
    starts, goals : (n, 2) int64 arrays of ``[x, y]`` cells, agent ``i`` on row ``i``.
    name : free text for reports (the loaders put the scen file and agent count here).
    """

    grid: NDArray[np.bool_]
    starts: NDArray[np.int64]
    goals: NDArray[np.int64]
    name: str = ""

    @classmethod
    def create(cls, grid: Any, starts: Any, goals: Any, *, name: str = "") -> Instance:
        """Check and build an instance; raises :class:`MapfInputError` (or ``InvalidMap`` for the grid)."""
        g = parse_grid(grid)
        s = _points(starts, "starts")
        t = _points(goals, "goals")
        if s.shape != t.shape:
            raise MapfInputError(
                "invalid_instance", f"{s.shape[0]} starts but {t.shape[0]} goals", {"starts": s.shape[0], "goals": t.shape[0]}
            )
        inst = cls(g, s, t, name)
        inst._check()
        return inst

    # ------------------------------------------------------------------ checks

    def _check(self) -> None:
        h, w = self.grid.shape
        for what, pts in (("start", self.starts), ("goal", self.goals)):
            for i, (x, y) in enumerate(pts.tolist()):
                if not (0 <= x < w and 0 <= y < h):
                    raise MapfInputError(
                        f"{what}_out_of_bounds",
                        f"agent {i}: {what} [{x}, {y}] lies outside the {w} x {h} map",
                        {"agent": i, "cell": [x, y]},
                    )
                if self.grid[y, x]:
                    raise MapfInputError(
                        f"{what}_blocked", f"agent {i}: {what} [{x}, {y}] is a blocked cell", {"agent": i, "cell": [x, y]}
                    )
        free = int(self.grid.size - np.count_nonzero(self.grid))
        if self.n_agents > free:
            raise MapfInputError(
                "too_many_agents",
                f"{self.n_agents} agents but only {free} free cells",
                {"agents": self.n_agents, "free_cells": free},
            )
        for what, pts in (("start", self.starts), ("goal", self.goals)):
            key = pts[:, 1] * w + pts[:, 0]
            order = np.argsort(key, kind="stable")
            same = np.flatnonzero(key[order][1:] == key[order][:-1])
            if same.size:
                i, j = sorted((int(order[same[0]]), int(order[same[0] + 1])))
                cell = pts[i].tolist()
                raise MapfInputError(
                    f"duplicate_{what}",
                    f"agents {i} and {j} share the {what} {cell}",
                    {"agent": j, "other": i, "cell": cell},
                )
        labels, _ = ndimage.label(~self.grid)  # 4-connected (the default cross structure)
        ls = labels[self.starts[:, 1], self.starts[:, 0]]
        lg = labels[self.goals[:, 1], self.goals[:, 0]]
        bad = np.flatnonzero(ls != lg)
        if bad.size:
            i = int(bad[0])
            raise MapfInputError(
                "goal_unreachable",
                f"agent {i}: goal {self.goals[i].tolist()} is not 4-connected to its start {self.starts[i].tolist()}",
                {"agent": i, "cell": self.goals[i].tolist(), "start": self.starts[i].tolist()},
            )

    # ------------------------------------------------------------ derived data

    @property
    def n_agents(self) -> int:
        return int(self.starts.shape[0])

    @property
    def width(self) -> int:
        return int(self.grid.shape[1])

    @property
    def height(self) -> int:
        return int(self.grid.shape[0])

    @cached_property
    def graph(self) -> Graph:
        """The free cells as vertex ids (:mod:`planners.mapf.graph`)."""
        return build_graph(self.grid)

    @cached_property
    def start_v(self) -> NDArray[np.int32]:
        return self.graph.vertex(self.starts)

    @cached_property
    def goal_v(self) -> NDArray[np.int32]:
        return self.graph.vertex(self.goals)

    @cached_property
    def dist(self) -> NDArray[np.int32]:
        """``(n, V)``: ``dist[i, v]`` = 4-connected distance from ``v`` to agent ``i``'s goal."""
        return bfs_tables(self.graph, self.goal_v)

    @cached_property
    def shortest(self) -> NDArray[np.int64]:
        """Each agent's own shortest path length, ignoring the others (the §5 lower bounds' terms)."""
        return self.dist[np.arange(self.n_agents), self.start_v].astype(np.int64)

    @property
    def sum_of_costs_lower_bound(self) -> int:
        return int(self.shortest.sum())

    @property
    def makespan_lower_bound(self) -> int:
        return int(self.shortest.max())

    def head(self, n: int) -> Instance:
        """The same map with the first ``n`` agents only (MovingAI instances are scen prefixes)."""
        if not 1 <= n <= self.n_agents:
            raise MapfInputError("invalid_instance", f"agents must be 1 .. {self.n_agents}, got {n}")
        return Instance(self.grid, self.starts[:n], self.goals[:n], self.name)


def parse_instance(map_text: str, scen_text: str, agents: int | None = None, *, name: str = "") -> Instance:
    """An instance from MovingAI ``.map`` and ``.scen`` texts: the first ``agents`` scen lines (all if None)."""
    grid = parse_map(map_text)
    return _from_lines(grid, parse_scen(scen_text), agents, name)


def load_instance(map_path: str | os.PathLike[str] | None, scen_path: str | os.PathLike[str], agents: int | None = None) -> Instance:
    """:func:`parse_instance` from files; ``map_path`` None takes the map the scen names, next to it."""
    lines = load_scen(scen_path)
    if not lines:
        raise MapfInputError("invalid_instance", f"{scen_path}: no agents")
    grid = load_map(map_path if map_path is not None else scenario_map_path(scen_path, lines[0]))
    n = len(lines) if agents is None else agents
    return _from_lines(grid, lines, agents, f"{Path(scen_path).name}:{n}")


def _from_lines(grid: NDArray[np.bool_], lines: list[Any], agents: int | None, name: str) -> Instance:
    n = len(lines) if agents is None else agents
    if not 1 <= n <= len(lines):
        raise MapfInputError("invalid_instance", f"agents must be 1 .. {len(lines)} (the scen's lines), got {n}")
    for k, ln in enumerate(lines[:n]):
        if (ln.width, ln.height) != (grid.shape[1], grid.shape[0]):
            raise MapfInputError(
                "invalid_instance",
                f"scen line {k} is for a {ln.width} x {ln.height} map, the map is {grid.shape[1]} x {grid.shape[0]}",
                {"agent": k},
            )
    starts = [ln.start for ln in lines[:n]]
    goals = [ln.goal for ln in lines[:n]]
    return Instance.create(grid, starts, goals, name=name)
