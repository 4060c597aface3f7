"""The shared MovingAI files the planner tests read (``../shared/data/movingai``)."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest

from planners.formats.movingai import load_map, load_scen

MOVINGAI = Path(__file__).resolve().parents[3] / "shared" / "data" / "movingai"


@cache
def maze_map() -> np.ndarray | None:
    """The 32×32 maze (random crops of it make maze-like test maps), or None without the data."""
    path = MOVINGAI / "maze-32-32-2.map"
    return load_map(path) if path.exists() else None


def scen_lines(scen: str):  # type: ignore[no-untyped-def]
    """``(grid, lines)`` of a ``.scen`` file; skips the test without the shared data."""
    path = MOVINGAI / scen
    if not path.exists():
        pytest.skip(f"{path} not available")
    lines = load_scen(path)
    return load_map(path.parent / lines[0].map_basename), lines
