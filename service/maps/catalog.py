"""Maps and validated problems the API process keeps in memory.

Validating a request needs the map's geometry (is the start blocked?). Building it for
every request would dominate the hot path, so problems are cached per (map id,
clearance) and re-used through ``Problem.with_endpoints``; presets are packed once.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from planners import Problem
from planners.disc import DiscGeometry
from planners.formats.presets import PRESET_NAMES, Preset, UnknownPreset, preset_info
from planners.geometry import Geometry
from planners.problem import parse_grid
from planners.support.lru import LRU

from ..errors import NotFound
from .budget import GEOMETRY_BYTES_PER_CELL
from .jsonarrays import GridFault
from .packing import PackedMap, pack, unpack

__all__ = ["Catalog", "PresetEntry"]


@dataclass(frozen=True)
class PresetEntry:
    preset: Preset
    packed: PackedMap


class Catalog:
    """LRU caches of packed maps and problems, plus the presets (thread-safe)."""

    def __init__(
        self,
        load_map: Callable[[str], PackedMap | None],
        *,
        max_cells: int,
        capacity: int = 64,
        budget_mb: float | None = None,
    ) -> None:
        self._load_map = load_map
        self.max_cells = max_cells
        self._maps: LRU[str, PackedMap] = LRU(capacity)
        # problems are bounded by their geometry's bytes too; the newest stays (its request needs it)
        budget = None if budget_mb is None else budget_mb * 2**20
        self._problems: LRU[tuple[str, float], Problem] = LRU(capacity, budget, keep_newest=True)
        self._persisted: LRU[str, None] = LRU(16 * capacity)
        self._geometries: LRU[tuple[str, float], Any] = LRU(4)  # built for tolerance searches
        self._derived: LRU[tuple[str, ...], PackedMap] = LRU(capacity)
        self._lock = threading.Lock()
        self.presets: dict[str, PresetEntry] = {}

    # -- presets -----------------------------------------------------------------------

    def load_presets(self) -> list[PackedMap]:
        """Pack every preset whose data ships with the planners (missing files are skipped)."""
        for name in PRESET_NAMES:
            try:
                info = preset_info(name)
            except (FileNotFoundError, OSError, KeyError, ValueError):
                continue
            problem = info.problem(0.0)
            packed = pack(problem.grid)
            self.presets[name] = PresetEntry(info, packed)
            self._remember_map(packed)
            with self._lock:
                self._problems.put((packed.id, 0.0), problem, _problem_bytes(problem))
        return [e.packed for e in self.presets.values()]

    def preset(self, name: str) -> PresetEntry:
        entry = self.presets.get(name)
        if entry is None:
            raise UnknownPreset(f"unknown preset {name!r}; available: {', '.join(self.presets) or 'none'}")
        return entry

    # -- maps --------------------------------------------------------------------------

    def inline(self, grid: Sequence[Sequence[Any]]) -> tuple[PackedMap, Any]:
        """Validate and pack a grid from a request (typed errors: invalid_map, map_too_large)."""
        if isinstance(grid, GridFault) and grid.deferred is not None:  # read by the body parser: not rectangular
            raise grid.deferred
        arr = parse_grid(grid, max_cells=self.max_cells)
        packed = pack(arr)
        self._remember_map(packed)
        return packed, arr

    def remember(self, packed: PackedMap) -> None:
        """Keep a map packed elsewhere (a format map with its frame) for later requests."""
        self._remember_map(packed)

    def derived(self, key: tuple[str, ...], build: Callable[[], PackedMap]) -> PackedMap:
        """A map derived from another (a stored map with layers applied), built once per ``key``
        and remembered like any map."""
        with self._lock:
            found = self._derived.get(key)
        if found is None:
            found = build()
            self._remember_map(found)
            with self._lock:
                self._derived.put(key, found)
        return found

    def geometry(self, packed: PackedMap, clearance: float, grid: Any = None, robot_radius: float | None = None) -> Any:
        """The map's geometry at ``clearance``, or a round robot's :class:`DiscGeometry` for
        ``robot_radius`` (shared with its cached problem, if any)."""
        key = _key(packed, clearance, robot_radius)
        with self._lock:
            base = self._problems.peek(key)
            geo = self._geometries.peek(key) if base is None else base.geometry
        if geo is None:
            cells = unpack(packed.width, packed.height, packed.cells) if grid is None else grid
            geo = Geometry(cells, clearance) if robot_radius is None else DiscGeometry(cells, robot_radius)
            with self._lock:
                self._geometries.put(key, geo)
        return geo

    def stored(self, map_id: str) -> PackedMap:
        """A stored map by id, from memory or the database; ``not_found`` otherwise."""
        packed = self.find(map_id)
        if packed is None:
            raise NotFound(f"no map with id {map_id!r}")
        return packed

    def find(self, map_id: str) -> PackedMap | None:
        with self._lock:
            packed = self._maps.get(map_id)
            if packed is not None:
                return packed
        packed = self._load_map(map_id)
        if packed is not None:
            self._remember_map(packed)
            self.mark_persisted(map_id)
        return packed

    def _remember_map(self, packed: PackedMap) -> None:
        with self._lock:
            self._maps.put(packed.id, packed)

    def is_persisted(self, map_id: str) -> bool:
        with self._lock:
            return map_id in self._persisted

    def mark_persisted(self, map_id: str) -> None:
        with self._lock:
            self._persisted.put(map_id, None)

    # -- problems ----------------------------------------------------------------------

    def has_problem(self, map_id: str, clearance: float) -> bool:
        with self._lock:
            return (map_id, float(clearance)) in self._problems

    def prepared(self, map_id: str, clearance: float) -> Geometry | None:
        """The geometry of a stored map at ``clearance`` when it and the map are in memory (a
        request on them then reads no database and builds no model), else None. A cached
        problem's, or one built ahead (a new version's, while it was being stored)."""
        key = (map_id, float(clearance))
        with self._lock:
            if map_id not in self._maps:
                return None
            base = self._problems.peek(key)
            return base.geometry if base is not None else self._geometries.peek(key)

    def problem(
        self,
        packed: PackedMap,
        clearance: float,
        start: Sequence[float],
        goal: Sequence[float],
        grid: Any = None,
        robot_radius: float | None = None,
    ) -> Problem:
        """A validated problem (typed errors for bad points, clearance or radius), per map and
        clearance or per map and ``robot_radius`` (a round robot): built once, then re-used with
        other endpoints, so a request's cost does not grow with the map."""
        key = _key(packed, clearance, robot_radius)
        with self._lock:
            base = self._problems.get(key)
        if base is not None:
            if tuple(start) == base.start and tuple(goal) == base.goal:
                return base  # the same endpoints: already validated
            return base.with_endpoints(start, goal)
        with self._lock:
            geo = self._geometries.peek(key)
        if geo is not None:  # built for a tolerance search or a new map version: share it
            problem = Problem.on(geo, start, goal)
            with self._lock:
                self._geometries.pop(key, None)  # the problem holds it now
        else:
            if grid is None:
                grid = unpack(packed.width, packed.height, packed.cells)
            problem = Problem.create(grid, start, goal, clearance, max_cells=None, robot_radius=robot_radius)
        with self._lock:
            self._problems.put(key, problem, _problem_bytes(problem))
        return problem


def _key(packed: PackedMap, clearance: float, robot_radius: float | None) -> tuple[str, float]:
    """A problem's cache key: a round robot's radius is kept negative, never a clearance."""
    return (packed.id, float(clearance) if robot_radius is None else -float(robot_radius))


def _problem_bytes(problem: Problem) -> int:
    return int(problem.grid.size) * GEOMETRY_BYTES_PER_CELL
