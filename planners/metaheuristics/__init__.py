"""The paper's planners and what their enhanced variants lean on.

* :mod:`.mga` — the ``mga`` planner (MGA*, paper §3);
* :mod:`.mpso` — the ``mpso`` planner (MPSO*, paper §4);
* :mod:`.fields` — geodesic distance fields on the grid graph, and the swarm's view of
  the geometry;
* :mod:`.roadmap` — geodesic guidance from the prepared structures of
  :mod:`planners.anyangle` on large maps;
* :mod:`.smoothing` — the final shortcut-and-taut pass (compiled in
  :mod:`.refine_kernels`), which Theta* borrows too.
"""
