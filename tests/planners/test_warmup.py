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


def test_warmup_covers_every_algorithm_and_a_second_run_compiles_nothing():
    first = _warmup()
    assert first["available"] == list(ALGORITHMS)
    second = _warmup()
    assert second["available"] == list(ALGORITHMS)
    assert second["compiled"] == 0, second
    assert second["loaded"] > 0, second
