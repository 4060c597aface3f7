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


_TOUR_AFTER_WARMUP = """
import json, numpy as np
from planners.tour import order_tour
from planners.warmup import compile_stats
pts = np.random.default_rng(5).random((51, 2)) * 100
d = np.hypot(*(pts[:, None] - pts[None]).T)
for end in (None, 0):
    order_tour(d, 50, end, optimize=True, deadline_s=1.0)
print(json.dumps(compile_stats()))
"""


def test_warmup_covers_every_algorithm_and_a_second_run_compiles_nothing():
    first = _warmup()
    assert first["available"] == list(ALGORITHMS)
    second = _warmup()
    assert second["available"] == list(ALGORITHMS)
    assert second["compiled"] == 0, second
    assert second["loaded"] > 0, second
    # what the warm-up's small cases may miss: a 50-waypoint tour (VROOM, then local search with kicks)
    out = subprocess.run([sys.executable, "-c", _TOUR_AFTER_WARMUP], cwd=ROOT, capture_output=True, text=True,
                         timeout=600, check=True)  # fmt: skip
    tour = json.loads(out.stdout.strip().splitlines()[-1])
    assert tour["compiled"] == 0 and tour["loaded"] > 0, tour
