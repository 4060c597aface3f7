"""Polyanya: optimal any-angle search over a navigation mesh of the free space.

Cui, Harabor, Grastien, *Compromise-free Pathfinding on a Navigation Mesh*, IJCAI 2017.
The mesh (:mod:`.mesh`) is built once per map and clearance in linear time, which is
what makes it fit for large maps where a visibility graph is too slow to build; a
query (:mod:`.query`, kernel in :mod:`.search`) returns the same optimum as
:mod:`planners.anyangle.exact` (../shared/DESIGN.md §1).

>>> import numpy as np
>>> from planners.geometry import Geometry
>>> mesh = prepare(Geometry(np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0]], dtype=bool)))
>>> route = shortest_path(mesh, (0.0, 0.0), (2.0, 2.0))
>>> route.path.tolist(), round(route.length ** 2, 9)  # round one corner: sqrt(10)
([[0.0, 0.0], [1.5, 0.5], [2.0, 2.0]], 10.0)
"""

from __future__ import annotations

from .cache import cache_info, cached, clear_cache, prepare, prepare_from, set_cache_limit_mb
from .many import Distances, TargetSet, distances
from .mesh import Mesh, build_mesh
from .query import Route, corner_distances, shortest_path
from .repair import repair_mesh

__all__ = ["Distances", "Mesh", "Route", "TargetSet", "build_mesh", "cache_info", "cached", "clear_cache", "corner_distances", "distances", "prepare", "prepare_from", "repair_mesh", "set_cache_limit_mb", "shortest_path"]
