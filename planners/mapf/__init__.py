"""Multi-agent path finding on grids (DESIGN.md §5): a pure library (numpy + numba).

>>> import numpy as np
>>> from planners.mapf import Instance, solve
>>> inst = Instance.create(np.zeros((1, 3), bool), starts=[[0, 0], [2, 0]], goals=[[1, 0], [2, 0]])
>>> r = solve(inst, "cbs", deadline_s=5)
>>> r.sum_of_costs, r.proven_optimal
(1, True)

* :class:`Instance` (``Instance.create``, :func:`load_instance`, :func:`parse_instance`) checks
  its input and raises :class:`MapfInputError` with a stable ``code``;
* :func:`solve` runs ``"lacam"`` (LaCAM* + PIBT, anytime with LNS refinement) or ``"cbs"``
  (optimal sum of costs) and returns a :class:`MapfResult`; it never returns paths that
  :func:`validate` rejects.
"""

from .api import SOLVERS, MapfResult, solve, warmup
from .errors import CODES, MapfInputError
from .instance import Instance, load_instance, parse_instance
from .validate import costs, validate

__all__ = [
    "CODES",
    "SOLVERS",
    "Instance",
    "MapfInputError",
    "MapfResult",
    "costs",
    "load_instance",
    "parse_instance",
    "solve",
    "validate",
    "warmup",
]
