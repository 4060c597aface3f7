"""The benchmark's maps and queries: paper presets, MovingAI lines, seeded random maps.

Random maps are 20% blocked, seeded, and their start and goal are the free cells of the
largest free component nearest to opposite corners, so every query is solvable and long.
Free cells that share an edge are connected in the continuous free space of docs/design.md §1
(and cells that touch only diagonally are not unless an orthogonal neighbour is free), so
the 4-connected labelling of free cells is exactly free-space connectivity at clearance 0.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from planners import Problem
from planners.formats.presets import get_preset, preset_info

__all__ = [
    "MOVINGAI",
    "MOVINGAI_DIR",
    "Case",
    "closed_random_problem",
    "movingai_cases",
    "prepare",
    "preset_case",
    "random_case",
    "random_grid",
    "tiny_problems",
]

MOVINGAI_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "movingai"
MOVINGAI: tuple[tuple[str, str], ...] = (
    ("random-32-32-20", "random-32-32-20-random-1.scen"),
    ("maze-32-32-2", "maze-32-32-2-random-1.scen"),
    ("arena", "arena.map.scen"),
    ("8room_000", "8room_000.map.scen"),
)
"""(map name, scenario file) of the four MovingAI maps."""


@dataclass
class Case:
    """One query: a problem plus the reference lengths known before planning."""

    group: str
    """The map (or map family) the report aggregates over."""
    label: str
    problem: Problem
    known_exact: float | None = None
    """The exact optimum when shipped with the map (presets)."""
    scen_length: float | None = None
    """The MovingAI 8-connected optimum, for ``.scen`` lines."""
    meta: dict[str, float] = field(default_factory=dict)


def _timed_create(grid, start, goal, name: str) -> tuple[Problem, float]:
    t0 = time.perf_counter()
    prob = Problem.create(grid, start, goal, name=name)  # validation builds the geometry
    return prob, time.perf_counter() - t0


def preset_case(name: str) -> Case:
    info = preset_info(name)
    prob, dt = _timed_create(np.asarray(info.grid, dtype=bool), info.start, info.goal, name)
    return Case(name, name, prob, known_exact=info.exact_length, meta={"create_s": dt})


def _movingai_module():
    try:
        from planners.formats import movingai
    except Exception:  # noqa: BLE001
        return None
    return movingai


def movingai_cases(map_name: str, scen_file: str, n_lines: int | None = None, *, last: bool = False) -> list[Case]:
    """The first (or last) ``n_lines`` scenario lines of one MovingAI map, sharing one geometry."""
    mai = _movingai_module()
    if mai is None:
        raise RuntimeError("planners.formats.movingai is not available")
    grid = mai.load_map(MOVINGAI_DIR / f"{map_name}.map")
    lines = mai.load_scen(MOVINGAI_DIR / scen_file)
    if n_lines is not None:
        lines = lines[-n_lines:] if last else lines[:n_lines]
    base: Problem | None = None
    out = []
    for i, ln in enumerate(lines):
        meta = {}
        if base is None:
            base, meta["create_s"] = _timed_create(grid, ln.start, ln.goal, map_name)
            prob = base
        else:
            prob = base.with_endpoints(ln.start, ln.goal)
        out.append(Case(map_name, f"{map_name}#{i}", prob, scen_length=float(ln.optimal_length), meta=meta))
    return out


def random_grid(n: int, seed: int, density: float = 0.2) -> tuple[NDArray[np.bool_], tuple[int, int], tuple[int, int]]:
    """A seeded ``n × n`` map with ``density`` blocked cells, and a far-apart solvable query."""
    rng = np.random.default_rng([n, seed])
    grid = rng.random((n, n)) < density
    labels, _ = ndimage.label(~grid)  # 4-connected free cells = free-space components
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    ys, xs = np.nonzero(labels == int(sizes.argmax()))
    s, g = int(np.argmin(xs + ys)), int(np.argmax(xs + ys))
    return grid, (int(xs[s]), int(ys[s])), (int(xs[g]), int(ys[g]))


def random_case(n: int, seed: int) -> Case:
    grid, s, g = random_grid(n, seed)
    prob, dt = _timed_create(grid, s, g, f"random-{n}-s{seed}")
    return Case(f"random-{n}²", f"random-{n}-s{seed}", prob, meta={"create_s": dt})


def closed_random_problem(n: int, seed: int) -> tuple[NDArray[np.bool_], tuple[int, int], tuple[int, int]]:
    """The random map with its goal walled in by its eight neighbours: no path exists."""
    grid, s, g = random_grid(n, seed)
    grid = grid.copy()
    gx, gy = g
    grid[max(gy - 1, 0) : gy + 2, max(gx - 1, 0) : gx + 2] = True
    grid[gy, gx] = False
    return grid, s, g


def prepare(problem: Problem) -> dict[str, float]:
    """Fill the map's cached connectivity labels and corners before timing; return their cost.

    (The geometry itself is built by ``Problem.create``, timed as ``create_s``.)
    """
    geo = problem.geometry
    t0 = time.perf_counter()
    geo.connected(np.array(problem.start), np.array(problem.goal))
    t1 = time.perf_counter()
    corners = geo.convex_corners
    t2 = time.perf_counter()
    return {"labels_s": t1 - t0, "corners_s": t2 - t1, "n_corners": float(len(corners))}


def tiny_problems() -> list[Problem]:
    """Warm-up problems: a small map with a wall, then the first paper preset."""
    grid = np.zeros((10, 12), dtype=bool)
    grid[2:8, 5] = True
    out = [Problem.create(grid, (1, 5), (10, 5), name="warm-up")]
    with contextlib.suppress(Exception):  # presets are optional for warm-up
        out.append(get_preset("paper-env1"))
    return out
