"""The planning problem (grid, start, goal, clearance or robot radius), validated before any search.

Validation raises the typed errors of :mod:`planners.errors` so that a bad request is
refused with a stable code instead of becoming a fruitless search (Nav2 style).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import (
    GoalBlocked,
    GoalOutOfBounds,
    InvalidMap,
    InvalidParameter,
    MapTooLarge,
    RobotDoesNotFit,
    StartBlocked,
    StartOutOfBounds,
)
from .geometry import Geometry

__all__ = ["MAX_CELLS_DEFAULT", "Problem", "parse_grid", "parse_point"]

MAX_CELLS_DEFAULT = 4096 * 4096
"""Library-wide ceiling on ``W × H``; the service sets its own, lower limit."""

Point = tuple[float, float]


def parse_grid(grid: Any, *, max_cells: int | None = MAX_CELLS_DEFAULT) -> NDArray[np.bool_]:
    """Turn nested lists (0/1 or booleans) or an array into a read-only bool grid.

    Raises ``InvalidMap`` for empty, ragged, non-2-D or non-0/1 input and
    ``MapTooLarge`` past ``max_cells``.
    """
    if isinstance(grid, np.ndarray):
        arr = grid
    else:
        if not isinstance(grid, (list, tuple)) or len(grid) == 0:
            raise InvalidMap("grid must be a non-empty list of rows")
        width = None
        for r, row in enumerate(grid):
            if not isinstance(row, (list, tuple)):
                raise InvalidMap(f"grid row {r} is not a list")
            if width is None:
                width = len(row)
            elif len(row) != width:
                raise InvalidMap(f"grid is not rectangular: row {r} has {len(row)} cells, row 0 has {width}")
        if not width:
            raise InvalidMap("grid rows must not be empty")
        if max_cells is not None and len(grid) * width > max_cells:
            raise MapTooLarge(f"map has {len(grid) * width} cells, the limit is {max_cells}", details={"limit": max_cells})
        for r, row in enumerate(grid):
            for c, v in enumerate(row):
                if v is True or v is False:
                    continue
                if type(v) is int and v in (0, 1):
                    continue
                if type(v) is float and v in (0.0, 1.0):
                    continue
                raise InvalidMap(f"grid value at row {r}, column {c} is {v!r}; only 0/1 or true/false are allowed")
        arr = np.array(grid)
    if arr.ndim != 2 or arr.size == 0:
        raise InvalidMap("grid must be a non-empty 2-D array")
    if max_cells is not None and arr.size > max_cells:
        raise MapTooLarge(f"map has {arr.size} cells, the limit is {max_cells}", details={"limit": max_cells})
    if arr.dtype != bool:
        if not np.isin(arr, (0, 1)).all():
            raise InvalidMap("grid values must be 0 or 1")
        arr = arr.astype(bool)
    arr = np.ascontiguousarray(arr)
    arr.flags.writeable = False
    return arr


def parse_point(value: Any, name: str) -> Point:
    """A finite ``[x, y]`` pair, or ``InvalidParameter``."""
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != 2:
        raise InvalidParameter(f"{name} must be an [x, y] pair of numbers")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise InvalidParameter(f"{name} must contain numbers, got {v!r}")
        if not math.isfinite(float(v)):
            raise InvalidParameter(f"{name} must contain finite numbers, got {v!r}")
        out.append(float(v))
    return (out[0], out[1])


def _check_radius(robot_radius: Any, clearance: float) -> float:
    """The robot radius as a float ``>= 0`` (0: a point robot), or ``invalid_parameter``."""
    if robot_radius is None:
        return 0.0
    if isinstance(robot_radius, bool) or not isinstance(robot_radius, (int, float, np.integer, np.floating)):
        raise InvalidParameter(f"robot_radius must be a number, got {robot_radius!r}", details={"parameter": "robot_radius"})
    r = float(robot_radius)
    if not math.isfinite(r) or r < 0:
        raise InvalidParameter(
            f"robot_radius must be a finite number >= 0, got {robot_radius!r}", details={"parameter": "robot_radius"}
        )
    if r > 0 and clearance > 0:
        raise InvalidParameter(
            "give robot_radius (a round robot) or clearance (a square one), not both", details={"parameter": "robot_radius"}
        )
    return r


@dataclass(frozen=True, eq=False)
class Problem:
    """A validated planning problem. Build it with :meth:`Problem.create`.

    Attributes
    ----------
    grid : (H, W) read-only bool array, ``grid[y, x]`` True where blocked.
    start, goal : ``(x, y)`` points in cell units (cell centres are integers).
    clearance : safety distance ``d >= 0`` in cell units (../shared/DESIGN.md §1).
    robot_radius : ``r >= 0`` in cell units; ``r > 0`` makes the robot a disc (§1b) and
        :attr:`geometry` a :class:`~planners.disc.geometry.DiscGeometry`. At most one of
        ``clearance`` and ``robot_radius`` is non-zero.
    """

    grid: NDArray[np.bool_]
    start: Point
    goal: Point
    clearance: float = 0.0
    name: str | None = field(default=None, compare=False)
    robot_radius: float = 0.0

    @property
    def is_disc(self) -> bool:
        """The robot is a disc of radius ``robot_radius`` (../shared/DESIGN.md §1b)."""
        return self.robot_radius > 0.0

    @classmethod
    def create(
        cls,
        grid: Any,
        start: Sequence[float],
        goal: Sequence[float],
        clearance: float = 0.0,
        *,
        name: str | None = None,
        max_cells: int | None = MAX_CELLS_DEFAULT,
        robot_radius: float | None = None,
    ) -> Problem:
        """Validate every input and return the problem, or raise a typed error.

        ``robot_radius`` (cells; None or 0: a point robot) and a ``clearance > 0`` are
        mutually exclusive (``invalid_parameter``); a negative or non-finite radius is
        ``invalid_parameter``, one for which no point of the map is free ``robot_does_not_fit``
        (both endpoints blocked and no sampled point free: see
        :meth:`~planners.disc.geometry.DiscGeometry.fits_somewhere`)."""
        arr = parse_grid(grid, max_cells=max_cells)
        s = parse_point(start, "start")
        g = parse_point(goal, "goal")
        if isinstance(clearance, bool) or not isinstance(clearance, (int, float, np.integer, np.floating)):
            raise InvalidParameter(f"clearance must be a number, got {clearance!r}")
        d = float(clearance)
        if not math.isfinite(d) or d < 0:
            raise InvalidParameter(f"clearance must be a finite number >= 0, got {clearance!r}")
        h, w = arr.shape
        if 2 * d >= min(w, h):
            raise InvalidParameter(f"clearance {d} leaves no room inside a {w} x {h} map")
        r = _check_radius(robot_radius, d)
        if r > 0 and 2 * r > min(w, h):
            raise RobotDoesNotFit(
                f"robot_radius {r} does not fit inside a {w} x {h} map", details={"parameter": "robot_radius"}
            )
        problem = cls(arr, s, g, d, name, r)
        try:
            problem._check_endpoints()
        except (StartBlocked, GoalBlocked, StartOutOfBounds, GoalOutOfBounds):
            from .disc.geometry import DiscGeometry  # here: planners.vehicles imports this module

            geo = problem.geometry
            if isinstance(geo, DiscGeometry) and not geo.fits_somewhere([s, g]):
                raise RobotDoesNotFit(
                    f"robot_radius {r} fits nowhere on this map: no point is {r} cells from every blocked cell",
                    details={"parameter": "robot_radius"},
                ) from None
            raise
        return problem

    @classmethod
    def on(cls, geometry: Any, start: Sequence[float], goal: Sequence[float], *, name: str | None = None) -> Problem:
        """A problem on a geometry already built (its map, and its clearance or a disc's radius),
        the endpoints validated: what a cache of prepared maps hands out without building the
        map's model a second time (a 1024² map's costs 0.3-0.4 ms)."""
        radius = float(getattr(geometry, "radius", 0.0))
        clearance = 0.0 if radius > 0 else float(geometry.clearance)
        p = cls(geometry.grid, parse_point(start, "start"), parse_point(goal, "goal"), clearance, name, radius)
        object.__setattr__(p, "geometry", geometry)
        p._check_endpoints()
        return p

    def _check_endpoints(self) -> None:
        geo = self.geometry
        ends = np.array([self.start, self.goal])
        inb = geo.in_bounds(ends)
        if not inb[0]:
            raise StartOutOfBounds(f"start {list(self.start)} is outside the map bounds {list(geo.bounds)}")
        if not inb[1]:
            raise GoalOutOfBounds(f"goal {list(self.goal)} is outside the map bounds {list(geo.bounds)}")
        free = geo.points_free(ends)
        if not free[0]:
            raise StartBlocked(f"start {list(self.start)} lies in an obstacle ({self._size()})")
        if not free[1]:
            raise GoalBlocked(f"goal {list(self.goal)} lies in an obstacle ({self._size()})")

    def _size(self) -> str:
        return f"robot_radius {self.robot_radius}" if self.is_disc else f"clearance {self.clearance}"

    @property
    def width(self) -> int:
        return int(self.grid.shape[1])

    @property
    def height(self) -> int:
        return int(self.grid.shape[0])

    @cached_property
    def geometry(self) -> Geometry:
        """The exact feasibility model, built once per problem.

        For a disc (``robot_radius > 0``) a :class:`~planners.disc.geometry.DiscGeometry`:
        it has the methods the re-check, the endpoint checks and the grid graph use, not the
        square model's arrays, so planners that read those refuse a disc (:func:`planners.api.plan`).
        """
        if self.is_disc:
            from .disc.geometry import DiscGeometry  # here: planners.vehicles imports this module

            return DiscGeometry(self.grid, self.robot_radius)  # type: ignore[return-value]
        return Geometry(self.grid, self.clearance)

    def with_endpoints(self, start: Sequence[float], goal: Sequence[float]) -> Problem:
        """Same map and clearance (or radius), other endpoints (re-validated, geometry shared)."""
        p = Problem(
            self.grid, parse_point(start, "start"), parse_point(goal, "goal"), self.clearance, self.name, self.robot_radius
        )
        object.__setattr__(p, "geometry", self.geometry)  # share the cached model
        p._check_endpoints()
        return p
