"""The shared MovingAI files the planner tests read (``../shared/data/movingai``)."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import strategies as st

from planners.formats.movingai import load_map, load_scen

MOVINGAI = Path(__file__).resolve().parents[3] / "shared" / "data" / "movingai"


@cache
def maze_map() -> np.ndarray | None:
    """The 32×32 maze (random crops of it make maze-like test maps), or None without the data."""
    path = MOVINGAI / "maze-32-32-2.map"
    return load_map(path) if path.exists() else None


def draw_maze_crop(draw: st.DrawFn, lo: int, hi: int) -> np.ndarray | None:
    """Inside an ``@st.composite``: a random crop of :func:`maze_map`, ``lo`` to ``hi`` cells a
    side, half the time; None the other half, or without the data."""
    maze = maze_map()
    if maze is None or not draw(st.booleans()):
        return None
    w = draw(st.integers(lo, hi))
    h = draw(st.integers(lo, hi))
    x = draw(st.integers(0, maze.shape[1] - w))
    y = draw(st.integers(0, maze.shape[0] - h))
    return maze[y : y + h, x : x + w].copy()


def scen_lines(scen: str):  # type: ignore[no-untyped-def]
    """``(grid, lines)`` of a ``.scen`` file; skips the test without the shared data."""
    path = MOVINGAI / scen
    if not path.exists():
        pytest.skip(f"{path} not available")
    lines = load_scen(path)
    return load_map(path.parent / lines[0].map_basename), lines
