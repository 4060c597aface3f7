"""The free-space model of ../shared/DESIGN.md §1 and its one feasibility test.

* :mod:`.model` — :class:`Geometry`: the elementary-rectangle grid of one map at one
  clearance, points, segments, connectivity, convex corners;
* :mod:`.kernels` — the compiled (numba) test itself, which every planner calls.
"""

from .model import TOL, Geometry, path_length

__all__ = ["TOL", "Geometry", "path_length"]
