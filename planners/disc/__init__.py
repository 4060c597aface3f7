"""Round robots (../shared/DESIGN.md §1b): the disc's exact feasibility and the planners that honour it.

:class:`DiscGeometry` is the judge (``plan()``'s re-check and the endpoint checks use it
for a problem with ``robot_radius > 0``); :func:`solver` names the planner of each
algorithm for a disc: ``exact`` (:mod:`planners.disc.exact`, the optimum of segments and
arcs and a polyline near it), ``astar`` and ``thetastar`` (:mod:`planners.disc.grid`).
``mga`` and ``mpso`` read the square model's arrays and refuse a disc (``invalid_parameter``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..errors import InvalidParameter
from .geometry import DiscGeometry

__all__ = ["DISC_ALGORITHMS", "DiscGeometry", "solver"]

DISC_ALGORITHMS = ("astar", "thetastar", "exact")
"""The algorithms that plan for a round robot."""


def solver(algorithm: str) -> Callable[..., Any]:
    """The ``solve(problem, params, ctx)`` of ``algorithm`` for a disc, or ``invalid_parameter``."""
    if algorithm == "exact":
        from . import exact

        return exact.solve
    if algorithm in ("astar", "thetastar"):
        from . import grid

        return grid.astar_solve if algorithm == "astar" else grid.thetastar_solve
    raise InvalidParameter(
        f"algorithm {algorithm} does not plan for a round robot yet (robot_radius); use one of "
        f"{', '.join(DISC_ALGORITHMS)}, or clearance for a square robot",
        details={"parameter": "robot_radius", "algorithm": algorithm},
    )
