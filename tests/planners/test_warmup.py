"""The install-time warm-up: it covers every algorithm, and after it nothing compiles again.

``make install`` runs ``python -m planners.warmup``; a second run must load every
kernel from numba's disk cache (no timing asserted: the count of compiled signatures).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from planners import ALGORITHMS

ROOT = Path(__file__).resolve().parents[2]


def _warmup() -> dict:
    out = subprocess.run([sys.executable, "-m", "planners.warmup"], cwd=ROOT, capture_output=True, text=True, timeout=1800, check=True)
    lines = out.stdout.strip().splitlines()
    assert any("clearance 0.3" in ln for ln in lines), lines  # the log says what it warms, clearance > 0 too
    return json.loads(lines[-1])


_AFTER_WARMUP = """
import json, numpy as np
from planners import Problem, plan
from planners.costs import Costs, inflation_layer, path_clearance
from planners.mapf.api import solve
from planners.mapf.instance import Instance
from planners.tour import order_tour
from planners.warmup import compile_stats
pts = np.random.default_rng(5).random((51, 2)) * 100
d = np.hypot(*(pts[:, None] - pts[None]).T)
for end in (None, 0):
    order_tour(d, 50, end, optimize=True, deadline_s=1.0)
grid = np.zeros((20, 30), dtype=bool)
grid[5:15, 10:12] = True
grid.flags.writeable = False  # as the service holds a map
costs = Costs(inflation_layer(grid, robot_radius=0.4, inflation_radius=3.0, cost_scaling_factor=2.0), 1.0)
for name in ("astar", "thetastar"):
    path_clearance(plan(Problem.create(grid, (1, 10), (28, 10)), name, costs=costs).path, grid)
for name, roadmap in (("mpso", "corners"), ("mpso", "route"), ("mga", "mesh"), ("mga", "corners")):
    plan(Problem.create(grid, (1, 10), (28, 10)), name, seed=1, params={"roadmap": roadmap})
solve(Instance.create(np.zeros((4, 4), dtype=bool), [[0, 1], [3, 1]], [[3, 1], [0, 1]]), "cbs")
print(json.dumps(compile_stats()))
"""


def test_warmup_covers_every_algorithm_and_a_second_run_compiles_nothing():
    first = _warmup()
    assert first["available"] == list(ALGORITHMS)
    second = _warmup()
    assert second["available"] == list(ALGORITHMS)
    assert second["compiled"] == 0, second
    assert second["loaded"] > 0, second
    # what requests do beyond the warm-up's own cases: a 50-waypoint tour (VROOM, then local search with
    # kicks), costs on a read-only grid, MPSO* and MGA* on their other roadmaps, a CBS conflict
    out = subprocess.run([sys.executable, "-c", _AFTER_WARMUP], cwd=ROOT, capture_output=True, text=True,
                         timeout=600, check=True)  # fmt: skip
    after = json.loads(out.stdout.strip().splitlines()[-1])
    assert after["compiled"] == 0 and after["loaded"] > 0, after
