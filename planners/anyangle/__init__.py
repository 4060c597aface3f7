"""The exact any-angle optimum of ../shared/DESIGN.md §1 and the engines that find it.

* :mod:`.exact` — the ``exact`` planner;
* :mod:`.polyanya` — Polyanya over a navigation mesh prepared per map (what ``exact``
  answers with by default);
* :mod:`.visibility` — the lazy visibility-graph search (``exact`` with
  ``prepare=False``: the independent check);
* :mod:`.visgraph` — the sparse visibility graph prepared per map (the metaheuristics'
  corner roadmap).
"""
