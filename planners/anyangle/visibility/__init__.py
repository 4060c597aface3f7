"""The exact planner's numba kernels, one module per algorithm.

* :mod:`.arrays` — :class:`GridArrays`, the plain arrays the kernels read (the
  elementary-rectangle grid of :mod:`planners.geometry`), and the segment test on them;
* :mod:`.angles` — pseudo-angles and the taut-bend tests at a convex corner;
* :mod:`.sweep` — the ring sweep listing the corners that may be visible from a corner;
* :mod:`.search` — the lazy A* over start, goal and the corners (:mod:`planners.anyangle.exact`);
* :mod:`.bound` — the feasible upper-bound path that prunes that search.

Line of sight is the shared exact test of :mod:`planners.geometry.kernels` (re-exported here as
:func:`segment_free` and :func:`point_free`), the open lists are :mod:`planners.support.heap`;
``planners/support/jitcache.py`` keeps numba's disk cache consistent across all these files.
This package re-exports the names its callers use.
"""

from __future__ import annotations

from ...geometry.kernels import point_free, segment_free
from .angles import ANG_EPS, FULL, corner_allowed_arc, corner_tangent, pseudo_angle, wrap_arc
from .arrays import CornerSearch, GridArrays, segments_free
from .bound import pull_string, upper_bound_path
from .search import CONTINUE, EXHAUSTED, FOUND, UB_OPTIMAL, search
from .sweep import sweep

__all__ = [
    "ANG_EPS",
    "CONTINUE",
    "EXHAUSTED",
    "FOUND",
    "FULL",
    "UB_OPTIMAL",
    "CornerSearch",
    "GridArrays",
    "corner_allowed_arc",
    "corner_tangent",
    "point_free",
    "pseudo_angle",
    "pull_string",
    "search",
    "segment_free",
    "segments_free",
    "sweep",
    "upper_bound_path",
    "wrap_arc",
]
