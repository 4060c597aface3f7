"""Distances between point sets for a round robot (DESIGN §1b): what a matrix and a tour stand on.

A row's pairs are searched on the map's prepared corner circles (built once per map and
radius, shared by every row) in one of two ways, whichever its first pairs say is cheaper:
one :func:`~planners.disc.exact.shortest_disc_path` A* per pair, or one
:func:`~planners.disc.exact.shortest_disc_paths` Dijkstra that settles all the row's targets.
Both give the same optimum. Where an A* expands a handful of states (nav2_depot at
r = 0.22 m: 150 for 18 pairs) a Dijkstra over the whole map costs more than the row's A*s
(a 20 x 20 matrix 3.48 s against 1.20 s); where each A* expands much of the map
(nav2_warehouse) one Dijkstra is cheaper (2.46 s against 4.29 s). So a row runs
:data:`PROBE` A*s first and settles the rest by one Dijkstra when their expansions, times
the targets left, exceed :data:`DIJKSTRA_STATES` states a circle.

A pair's distance is the length of the feasible polyline of its optimum (the path a robot is
sent, the ``length`` of a plan), which exceeds the optimum of segments and arcs by at most a
few parts in 10⁵ on the shared ROS maps.

Points the disc cannot occupy have component 0. Otherwise a point's component is that of the
square model that contains the disc's free space (:attr:`DiscGeometry.outer`): two points in
different ones cannot be joined, and a pair in the same one that the search still cannot join
is ``not_connected`` as well.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..geometry import path_length
from .exact import DiscRoute, prepared, shortest_disc_path, shortest_disc_paths
from .geometry import DiscGeometry

__all__ = ["DIJKSTRA_STATES", "PROBE", "DiscRows", "disc_component", "disc_leg"]

PROBE = 4
"""A*s a row runs before it decides how to search the rest (0: every row by one Dijkstra)."""
DIJKSTRA_STATES = 6.0
"""States per corner circle a row's Dijkstra is taken to expand: about twice the 1.4-3.2 measured on the
shared ROS maps, so that a row switches only when its A*s clearly cost more."""


def disc_component(geo: DiscGeometry, point: ArrayLike) -> int:
    """0 when the disc cannot stand at ``point``, else a label shared by every point it may reach."""
    pt = np.asarray(point, dtype=float).reshape(1, 2)
    if not (geo.in_bounds(pt)[0] and geo.points_free(pt)[0]):
        return 0
    return max(1, int(geo.outer.component(pt[0])))


def disc_leg(geo: DiscGeometry, a: ArrayLike, b: ArrayLike) -> NDArray[np.float64] | None:
    """The feasible polyline of the disc's shortest path from ``a`` to ``b`` (None: none)."""
    return _feasible(geo, shortest_disc_path(geo, np.asarray(a, dtype=float), np.asarray(b, dtype=float)))


def _feasible(geo: DiscGeometry, route: DiscRoute) -> NDArray[np.float64] | None:
    if route.path is None or not geo.path_free(route.path):
        return None
    return np.asarray(route.path, dtype=float)


class DiscRows:
    """One matrix row at a time: A* per pair, or one Dijkstra for the row (module docstring; rows run on threads)."""

    def __init__(
        self,
        geo: DiscGeometry,
        sources: NDArray[np.float64],
        targets: NDArray[np.float64],
        components: tuple[NDArray[np.int64], NDArray[np.int64]],
        paths: bool,
        stop: Callable[[], str | None] | None,
        owns: NDArray[np.bool_] | None,
    ) -> None:
        """``owns``: the pairs each row computes of an all-to-all matrix (the other end mirrors
        them, :func:`planners.matrix.pair_owners`); None: every pair of the row."""
        self.geo, self.src, self.dst = geo, sources, targets
        self.comp_s, self.comp_t = components
        self.paths, self.stop, self.owns = paths, stop, owns

    def row(self, i: int) -> tuple[NDArray[np.float64], list[NDArray[np.float64] | None] | None, int, str | None]:
        m = len(self.dst)
        lengths = np.full(m, math.inf)
        row_paths: list[NDArray[np.float64] | None] | None = [None] * m if self.paths else None
        mine = range(m) if self.owns is None else np.flatnonzero(self.owns[i]).tolist()
        wanted = [j for j in mine if self.comp_s[i] and self.comp_s[i] == self.comp_t[j]]
        searches = expanded = 0
        budget = DIJKSTRA_STATES * len(prepared(self.geo).centres)
        for n, j in enumerate(wanted):
            why = None if self.stop is None else self.stop()
            if why is not None:
                return lengths, row_paths, searches, why
            if n >= PROBE and (n == 0 or expanded / n * (len(wanted) - n) > budget):  # the rest by one Dijkstra
                rest = wanted[n:]
                searches += 1
                for jj, route in zip(rest, shortest_disc_paths(self.geo, self.src[i], self.dst[rest], self.stop), strict=True):
                    if route.stopped is not None:
                        return lengths, row_paths, searches, route.stopped
                    self._take(i, jj, _feasible(self.geo, route), lengths, row_paths)
                break
            route = shortest_disc_path(self.geo, self.src[i], self.dst[j])
            searches += 1
            expanded += route.expansions
            self._take(i, j, _feasible(self.geo, route), lengths, row_paths)
        return lengths, row_paths, searches, None

    def _take(
        self,
        i: int,
        j: int,
        path: NDArray[np.float64] | None,
        lengths: NDArray[np.float64],
        row_paths: list[NDArray[np.float64] | None] | None,
    ) -> None:
        if path is None:
            return
        path[0], path[-1] = self.src[i], self.dst[j]
        lengths[j] = path_length(path)
        if row_paths is not None:
            row_paths[j] = path
