"""Searches on the 8-connected grid graph of cell centres (the MovingAI baselines).

* :mod:`.gridgraph` — the graph (move masks at any clearance), endpoints, search state;
* :mod:`.searchpool` — node arrays reused across queries;
* :mod:`.astar` — the ``astar`` planner, with jump point search (:mod:`.jps`) where the
  graph allows it;
* :mod:`.thetastar` — the ``thetastar`` planner: Lazy Theta* on the same graph.
"""
