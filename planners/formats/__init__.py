"""Maps and problems from files: robot map formats, MovingAI benchmarks, the paper's presets.

* :mod:`.maps` — ROS occupancy grids, map_server YAML + image, plain images;
* :mod:`.movingai` — MovingAI ``.map`` / ``.scen`` files;
* :mod:`.safeyaml` — ``yaml.safe_load`` with limits, for map YAML from outside;
* :mod:`.presets` — the paper's environments, shipped in ``data/``.
"""
