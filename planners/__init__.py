"""gridplan's planners: a pure library (numpy/scipy/numba; no web, no database).

>>> from planners import Problem, plan
>>> problem = Problem.create([[0, 0], [0, 0]], start=(0, 0), goal=(1, 1))
>>> plan(problem, "astar").length
1.4142135623730951
"""

# Before any module with numba kernels is imported: point numba's disk cache at a folder
# named by the hash of the kernels' sources, so that a kernel calling into another file
# never runs a stale cached copy (numba only checks the defining file's timestamp), and
# read-only installs still cache. A NUMBA_CACHE_DIR set by the user wins. See support/jitcache.py.
from .support import jitcache

jitcache.configure()

from .api import new_seed, plan
from .costs import CostLayer, Costs, inflation_layer
from .errors import (
    GoalBlocked,
    GoalOutOfBounds,
    InvalidMap,
    InvalidParameter,
    MapTooLarge,
    PlanningError,
    StartBlocked,
    StartOutOfBounds,
    UnknownAlgorithm,
)
from .geometry import TOL, Geometry, path_length
from .problem import Problem
from .registry import ALGORITHMS, get_algorithm
from .result import Result, Status
from .termination import Termination

__all__ = [
    "ALGORITHMS",
    "TOL",
    "CostLayer",
    "Costs",
    "Geometry",
    "GoalBlocked",
    "GoalOutOfBounds",
    "InvalidMap",
    "InvalidParameter",
    "MapTooLarge",
    "PlanningError",
    "Problem",
    "Result",
    "StartBlocked",
    "StartOutOfBounds",
    "Status",
    "Termination",
    "UnknownAlgorithm",
    "get_algorithm",
    "inflation_layer",
    "new_seed",
    "path_length",
    "plan",
]
