"""Distances between point sets for a round robot (DESIGN §1b): what a matrix and a tour stand on.

A disc has no navigation mesh to search once for many targets, so each pair is one
:func:`~planners.disc.exact.shortest_disc_path` search on the map's prepared corner circles
(built once per map and radius, shared by every pair). A pair's distance is the length of
the feasible polyline it returns (the path a robot is sent, the ``length`` of a plan), which
exceeds the optimum of segments and arcs by at most a few parts in 10⁵ on the shared ROS maps.

One search per row settling all its targets (Dijkstra over the same states) was tried on
2026-12-25 and is not kept: at r = 0.22 m an A* per pair expands a handful of states (150 for
18 pairs on nav2_depot), so a 20 x 20 matrix took 3.48 s instead of 1.20 s on nav2_depot and
0.41 s instead of 0.24 s on turtlebot3_world; only nav2_warehouse gained (2.46 s instead of 4.29 s).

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
from .exact import shortest_disc_path
from .geometry import DiscGeometry

__all__ = ["DiscRows", "disc_component", "disc_leg"]


def disc_component(geo: DiscGeometry, point: ArrayLike) -> int:
    """0 when the disc cannot stand at ``point``, else a label shared by every point it may reach."""
    pt = np.asarray(point, dtype=float).reshape(1, 2)
    if not (geo.in_bounds(pt)[0] and geo.points_free(pt)[0]):
        return 0
    return max(1, int(geo.outer.component(pt[0])))


def disc_leg(geo: DiscGeometry, a: ArrayLike, b: ArrayLike) -> NDArray[np.float64] | None:
    """The feasible polyline of the disc's shortest path from ``a`` to ``b`` (None: none)."""
    route = shortest_disc_path(geo, np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    if route.path is None or not geo.path_free(route.path):
        return None
    return np.asarray(route.path, dtype=float)


class DiscRows:
    """One matrix row at a time: a search per pair of the row (rows run on threads)."""

    def __init__(
        self,
        geo: DiscGeometry,
        sources: NDArray[np.float64],
        targets: NDArray[np.float64],
        components: tuple[NDArray[np.int64], NDArray[np.int64]],
        paths: bool,
        stop: Callable[[], str | None] | None,
        symmetric: bool,
    ) -> None:
        self.geo, self.src, self.dst = geo, sources, targets
        self.comp_s, self.comp_t = components
        self.paths, self.stop, self.symmetric = paths, stop, symmetric

    def row(self, i: int) -> tuple[NDArray[np.float64], list[NDArray[np.float64] | None] | None, int, str | None]:
        m = len(self.dst)
        lengths = np.full(m, math.inf)
        row_paths: list[NDArray[np.float64] | None] | None = [None] * m if self.paths else None
        searches = 0
        for j in range(m):
            if self.symmetric and j <= i:
                continue
            if not self.comp_s[i] or self.comp_s[i] != self.comp_t[j]:
                continue
            why = None if self.stop is None else self.stop()
            if why is not None:
                return lengths, row_paths, searches, why
            path = disc_leg(self.geo, self.src[i], self.dst[j])
            searches += 1
            if path is None:
                continue
            path[0], path[-1] = self.src[i], self.dst[j]
            lengths[j] = path_length(path)
            if row_paths is not None:
                row_paths[j] = path
        return lengths, row_paths, searches, None
