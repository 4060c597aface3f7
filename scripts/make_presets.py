"""Rebuild the paper presets in ``planners/formats/data/`` (docs/design.md §3). Run: ``python scripts/make_presets.py``.

The paper's figures are lost; only sizes, obstacle counts, start and goal survive. A
reconstruction is accepted when its exact optimum (all-pairs visibility graph, fine at
this size) lies where the paper's best lengths put the original's:

* ``paper-env1``: 23 × 31, 76 single random cells, none within 2 cells of start or goal;
  optimum in [35.81, 36.68] (straight line 35.81, paper's best 36.68).
* ``paper-env2``: 20 × 20, 94 cells: an L-shaped wall hooked around the goal and open away
  from the start, plus random 2-cell clusters; optimum in [16, 19] (straight line 7.81,
  paper's best 19).
* ``*-closed``: the same map with every cell around the goal blocked (goal walled in).

Seeds are tried in order from 0; the first accepted one is kept and written down.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from planners.geometry import Geometry

OUT = Path(__file__).resolve().parents[1] / "planners" / "formats" / "data"


def visibility_optimum(grid: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Shortest feasible length by brute force: all pairs of start, goal and convex corners."""
    geo = Geometry(grid)
    verts = np.vstack([[start, goal], geo.convex_corners])
    n = len(verts)
    i, j = np.triu_indices(n, 1)
    ok = geo.segments_free(verts[i], verts[j])
    i, j = i[ok], j[ok]
    w = np.hypot(*(verts[i] - verts[j]).T)
    mat = csr_matrix((np.r_[w, w], (np.r_[i, j], np.r_[j, i])), shape=(n, n))
    return float(dijkstra(mat, indices=0)[1])


def env1(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    h, w = 31, 23
    yy, xx = np.mgrid[0:h, 0:w]
    far = (np.maximum(abs(xx - 1), abs(yy - 1)) > 2) & (np.maximum(abs(xx - 22), abs(yy - 30)) > 2)
    cells = np.flatnonzero(far.ravel())
    grid = np.zeros(h * w, dtype=bool)
    grid[rng.choice(cells, 76, replace=False)] = True
    return grid.reshape(h, w)


def env2(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    grid = np.zeros((20, 20), dtype=bool)
    # Wall hooked around the goal (7, 6): along y = 3 and x = 4 ... open to the far side.
    grid[3, 3:12] = True   # below the goal
    grid[3:10, 3] = True   # left of the goal
    grid[3:10, 11] = True  # right of the goal
    grid[9, 3:7] = True    # part of the top, leaving a gap toward large y
    n_wall = int(grid.sum())
    free = lambda x, y: max(abs(x - 1), abs(y - 1)) > 1 and max(abs(x - 7), abs(y - 6)) > 1
    while grid.sum() < 94:
        x, y = int(rng.integers(0, 20)), int(rng.integers(0, 20))
        dx, dy = [(1, 0), (0, 1)][int(rng.integers(0, 2))]
        for cx, cy in ((x, y), (x + dx, y + dy)):
            if cx < 20 and cy < 20 and free(cx, cy) and grid.sum() < 94:
                grid[cy, cx] = True
    assert n_wall < 94
    return grid


def close_goal(grid: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    closed = grid.copy()
    gx, gy = goal
    for y in range(max(gy - 1, 0), min(gy + 2, grid.shape[0])):
        for x in range(max(gx - 1, 0), min(gx + 2, grid.shape[1])):
            if (x, y) != goal:
                closed[y, x] = True
    return closed


def pick(builder, start, goal, lo: float, hi: float) -> tuple[int, np.ndarray, float]:
    for seed in range(10_000):
        grid = builder(seed)
        if grid[start[1], start[0]] or grid[goal[1], goal[0]]:
            continue
        opt = visibility_optimum(grid, start, goal)
        if lo <= opt <= hi:
            return seed, grid, opt
    raise SystemExit(f"no seed gave an optimum in [{lo}, {hi}]")


def write(name: str, description: str, grid: np.ndarray, start, goal, seed: int, opt: float | None, meta: dict) -> None:
    data = {
        "name": name,
        "description": description,
        "width": int(grid.shape[1]),
        "height": int(grid.shape[0]),
        "blocked_cells": int(grid.sum()),
        "start": list(start),
        "goal": list(goal),
        "exact_length": None if opt is None else round(opt, 9),
        "seed": seed,
        "meta": meta,
        "grid": grid.astype(int).tolist(),
    }
    text = json.dumps(data, indent=None, separators=(",", ":"))
    # one row per line keeps diffs readable
    text = text.replace("],[", "],\n[")
    (OUT / f"{name}.json").write_text(text + "\n")
    print(f"{name}: seed {seed}, {int(grid.sum())} blocked, exact {opt}")


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    s1, g1 = (1, 1), (22, 30)
    seed, grid, opt = pick(env1, s1, g1, 35.95, 36.6)
    meta1 = {"paper": "Table 1, 1st environment (31 x 23 in the paper: 23 columns x 31 rows)", "paper_best_length": 36.6815,
             "straight_line": float(np.hypot(21, 29)), "builder": "env1: 76 random cells, 2-cell margin around start and goal"}
    write("paper-env1", "Paper environment 1: 23 x 31, 76 random obstacles, start (1,1), goal (22,30)", grid, s1, g1, seed, opt, meta1)
    write("paper-env1-closed", "Paper environment 1 with the goal walled in (no feasible path)", close_goal(grid, g1), s1, g1, seed, None,
          {**meta1, "closed": True})
    s2, g2 = (1, 1), (7, 6)
    seed, grid, opt = pick(env2, s2, g2, 16.5, 18.5)
    meta2 = {"paper": "Table 1, 2nd environment", "paper_best_length": 19.0, "straight_line": float(np.hypot(6, 5)),
             "builder": "env2: wall hooked around the goal, open away from the start, plus random 2-cell clusters"}
    write("paper-env2", "Paper environment 2: 20 x 20, 94 obstacles forcing a long detour, start (1,1), goal (7,6)", grid, s2, g2, seed, opt, meta2)
    write("paper-env2-closed", "Paper environment 2 with the goal walled in (no feasible path)", close_goal(grid, g2), s2, g2, seed, None,
          {**meta2, "closed": True})


if __name__ == "__main__":
    main()
