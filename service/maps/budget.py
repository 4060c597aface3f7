"""A least-recently-used set of keys bounded in bytes (and in entries), for worker map caches.

A worker keeps grids (and problems with their geometry) warm by map id. Counting
entries says nothing about memory: 64 paper maps are kilobytes, two 4096 x 4096 maps
with their geometry are most of a gigabyte. So each key has a cost in bytes and the
oldest keys are dropped until the total fits ``budget_bytes``; the newest key always
stays, even alone over budget (a job needs its own map).

The cost is computed from the map's size alone (:func:`grid_bytes`,
:func:`problem_bytes`), so the pool's parent process and the worker reach the same
evictions without talking: the parent knows, without asking, when to send a map again.
"""

from __future__ import annotations

from collections.abc import Hashable

from planners.support.lru import LRU

__all__ = ["GEOMETRY_BYTES_PER_CELL", "GRID_SHARE", "BudgetLRU", "grid_bytes", "problem_bytes"]

GEOMETRY_BYTES_PER_CELL = 24
"""A problem's geometry per grid cell, upper estimate: with a clearance the elementary-rectangle
grid has about 4 rectangles per cell (1 byte covered + 4 bytes component label each)."""

GRID_SHARE = 0.125
"""The share of a worker's budget spent on grids (1 byte a cell); the rest holds problems."""


def grid_bytes(width: int, height: int) -> int:
    """Memory of a cached bool grid (plus its packed copy in flight)."""
    return width * height + (width * height + 7) // 8


def problem_bytes(width: int, height: int) -> int:
    """Memory of a cached problem with its geometry (see :data:`GEOMETRY_BYTES_PER_CELL`)."""
    return width * height * GEOMETRY_BYTES_PER_CELL


class BudgetLRU(LRU[Hashable, None]):
    """Which keys a cache holds, oldest first out, within ``capacity`` entries and ``budget_bytes``;
    the newest key always stays."""

    def __init__(self, capacity: int, budget_bytes: float | None = None) -> None:
        super().__init__(capacity, budget_bytes, keep_newest=True)

    def touch(self, key: Hashable, nbytes: int = 0) -> tuple[bool, list[Hashable]]:
        """Use ``key`` (costing ``nbytes`` when new): (was it missing, the keys evicted to make room)."""
        if key in self:
            self.get(key)
            return False, []
        return True, [old for old, _ in self.put(key, None, nbytes)]

    def discard(self, key: Hashable) -> None:
        self.pop(key)
