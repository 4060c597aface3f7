"""What a worker keeps warm between jobs: grids by map id, and problems (with their geometry) by map and clearance.

A pool worker takes one job at a time over its pipe; the parent sends a map's cells only
the first time this worker needs it (both sides keep the same LRU, :class:`MapLRU`), so a
busy map is never pickled twice to the same worker. A Celery worker fills the same cache
from the database.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping
from typing import Any

from planners import CostLayer, Costs, Geometry, Problem
from planners.disc import DiscGeometry

from ..maps.budget import GRID_SHARE, BudgetLRU, grid_bytes, problem_bytes
from ..maps.packing import unpack
from ..maps.zones import cost_values, decode_costmap

__all__ = ["LayerGone", "MapLRU", "ProblemCache", "costmap_ids"]


class LayerGone(LookupError):
    """A layer a job names was deleted before it ran (the job fails ``not_found``)."""


def costmap_ids(inputs: Mapping[str, Any]) -> list[str]:
    """The costmap layers a job's inputs name (their values reach a worker by id, as maps do)."""
    cost = inputs.get("cost") if isinstance(inputs, Mapping) else None
    return list((cost or {}).get("costmaps") or ())


class MapLRU(BudgetLRU):
    """Which map ids a worker holds. The parent and the worker apply the same calls in
    the same order, so the parent knows, without asking, when to send a map's cells.
    Bounded in entries and in megabytes (the grids' share of ``GRIDPLAN_MAP_CACHE_MB``)."""

    def __init__(self, capacity: int, budget_mb: float | None = None) -> None:
        super().__init__(capacity, None if budget_mb is None else budget_mb * 2**20 * GRID_SHARE)

    def touch(self, map_id: Hashable, cells: int = 0) -> tuple[bool, list[Hashable]]:
        """Use ``map_id`` (a map of ``cells`` cells): (was it missing, the ids evicted to make room)."""
        return super().touch(map_id, grid_bytes(cells, 1))


class ProblemCache:
    """Grids by map id, and validated problems (with their geometry) by (map id, clearance)."""

    def __init__(self, capacity: int, budget_mb: float | None = None) -> None:
        self.lru = MapLRU(capacity, budget_mb)
        self._grids: dict[str, Any] = {}
        self._problems: dict[tuple[str, float], Problem] = {}
        self._geometries: dict[tuple[str, float], Geometry | DiscGeometry] = {}
        self._problem_lru = BudgetLRU(capacity, None if budget_mb is None else budget_mb * 2**20 * (1 - GRID_SHARE))
        self._costs: OrderedDict[tuple[Any, ...], Costs] = OrderedDict()
        self._costmaps: dict[str, Any] = {}

    def add_or_touch(self, map_id: str, packed: tuple[int, int, bytes] | None) -> None:
        grid = self._grids.get(map_id)
        cells = packed[0] * packed[1] if packed is not None else (0 if grid is None else grid.size)
        missing, evicted = self.lru.touch(map_id, cells)
        self._evict(evicted)
        if missing:
            if packed is None:
                raise RuntimeError(f"map {map_id} was not sent to this worker")  # a bug: the LRUs diverged
            width, height, cells_bytes = packed
            self._grids[map_id] = unpack(width, height, cells_bytes)

    def _evict(self, ids: list[Any]) -> None:
        for old in ids:
            self._grids.pop(str(old), None)
            self._costmaps.pop(str(old), None)

    def add_or_touch_costmap(self, layer_id: str, blob: bytes | None, width: int, height: int) -> None:
        """Use a costmap layer's values (``blob``: its stored bytes, sent the first time only), in the
        same LRU as the maps so the parent knows, as for maps, when to send them."""
        missing, evicted = self.lru.touch(layer_id, width * height * 4)  # float32 values: as 4 bool grids
        self._evict(evicted)
        if missing:
            if blob is None:
                raise RuntimeError(f"costmap {layer_id} was not sent to this worker")  # a bug: the LRUs diverged
            if not blob:  # the parent found it deleted (and forgot it, as here)
                self.lru.discard(layer_id)
                raise LayerGone(f"costmap layer {layer_id} was deleted before this job ran")
            self._costmaps[layer_id] = decode_costmap(blob, width, height)

    def holds_costmap(self, layer_id: str) -> bool:
        return layer_id in self._costmaps

    def holds(self, map_id: str) -> bool:
        """True if this worker holds the map's grid (it was sent here and not evicted)."""
        return map_id in self._grids

    def grid(self, map_id: str) -> Any:
        """The cached grid of a map this worker holds."""
        return self._grids[map_id]

    def geometry(self, map_id: str, clearance: float) -> Geometry:
        """The geometry of a cached map at a clearance (a matrix's or a tour's: no start or goal yet).

        Shared with the problems of that map and clearance, built once."""
        geo = self._shared((map_id, float(clearance)), lambda grid: Geometry(grid, clearance))
        assert isinstance(geo, Geometry)
        return geo

    def geometry_for(self, map_id: str, clearance: float, robot_radius: float | None) -> Geometry | DiscGeometry:
        """:meth:`geometry`, or a round robot's (DESIGN §1b) when ``robot_radius`` is given (shared
        with that map's disc problems, as :meth:`problem` keys them)."""
        if robot_radius is None:
            return self.geometry(map_id, clearance)
        return self._shared((map_id, -float(robot_radius)), lambda grid: DiscGeometry(grid, robot_radius))

    def _shared(self, key: tuple[str, float], build: Callable[[Any], Geometry | DiscGeometry]) -> Geometry | DiscGeometry:
        base = self._problems.get(key)
        if base is not None:
            self._problem_lru.touch(key)
            return base.geometry
        geo = self._geometries.get(key)
        if geo is None:
            grid = self._grids[key[0]]
            geo = build(grid)
            self._geometries[key] = geo
            for old in self._problem_lru.touch(key, problem_bytes(grid.shape[1], grid.shape[0]))[1]:
                self._geometries.pop(old, None)  # type: ignore[call-overload]
                self._problems.pop(old, None)  # type: ignore[call-overload]
            return geo
        self._problem_lru.touch(key)
        return geo

    def problem(self, map_id: str, clearance: float, start: Any, goal: Any, robot_radius: float | None = None) -> Problem:
        """A validated problem on a cached map (its geometry built once per map and clearance,
        or per map and ``robot_radius`` for a round robot, DESIGN §1b)."""
        key = (map_id, float(clearance) if robot_radius is None else -float(robot_radius))  # a disc's: never a clearance's
        base = self._problems.get(key)
        if base is None:
            grid = self._grids[map_id]
            geo = self._geometries.get(key)
            if geo is not None:  # built first for a matrix or a map version's preparation: share it
                base = Problem.on(geo, start, goal)
                del self._geometries[key]  # the problem holds it now (kept if the ends were refused)
            else:
                base = Problem.create(grid, start, goal, clearance, max_cells=None, robot_radius=robot_radius)
            self._problems[key] = base
            for old in self._problem_lru.touch(key, problem_bytes(grid.shape[1], grid.shape[0]))[1]:
                self._problems.pop(old, None)  # type: ignore[call-overload]
                self._geometries.pop(old, None)  # type: ignore[call-overload]
            return base
        self._problem_lru.touch(key)
        return base.with_endpoints(start, goal)

    COST_LAYERS = 4
    """Cost layers kept (the last used): one is 4 bytes a cell, and a fleet uses one or two."""

    def costs(self, map_id: str, robot_radius: float, params: Mapping[str, Any]) -> Costs:
        """The cost layer (DESIGN §1c) of a cached map for a robot radius and Nav2's parameters (cells),
        with the speed zones of the map's layers (each cell: the larger cost); zones alone when the
        request sent no inflation parameters."""
        zones = params.get("zones")
        inflation = params.get("inflation_radius"), params.get("cost_scaling_factor")
        costmaps = tuple(params.get("costmaps") or ())
        key = (map_id, float(robot_radius), *inflation, params["weight"], None if zones is None else zones["key"], costmaps)
        found = self._costs.get(key)
        if found is not None:
            self._costs.move_to_end(key)
            return found
        values = cost_values(self._grids[map_id], robot_radius, params, self._costmaps.__getitem__)
        costs = Costs(CostLayer(values), params["weight"])
        self._costs[key] = costs
        while len(self._costs) > self.COST_LAYERS:
            self._costs.popitem(last=False)
        return costs
