"""Moving a path's vertices off the cell centres where that lowers its cost (../shared/DESIGN.md §1c).

The shortcut pass of :mod:`planners.grid.costpull` only chooses among the grid path's
vertices, all at cell centres. Under §1c a cheaper path often bends at cell edges, or
runs along an edge, where it pays the cheaper of the two cells: on turtlebot3_world the
cheapest path through cell centres in 80 directions is 0.9825× the 8-connected optimum
(median of the bench's 30 pairs), through points half a cell apart 0.9704×, a quarter
0.9693×. So ``thetastar`` under costs follows the shortcut pass with a relaxation:

* each stretch is cut into pieces at most :data:`SPACING` cells long;
* for each step of :data:`STEPS` (1 cell down to ⅛), every vertex, then every pair of
  consecutive vertices together, tries the 8 moves of that step and takes the cheapest
  move that lowers the cost of its segments and keeps them feasible (the exact test);
  only vertices next to one that moved are tried again, until none moves;
* then, if the budget is not spent, the shortcut pass once more over the result, and the
  relaxation once more.

Every step keeps the path feasible, never raises its cost and never takes it nearer to a
blocked cell than the path's smallest clearance before the relaxation: the cost is
constant over a cell, so a move within a cell toward a wall costs nothing, and without
that floor a path would slide to the edge of its cells next to the walls (half a cell
less clearance at a shelf corner in ``tests/service/test_costs_api.py``). A work budget (cells
walked by the cost integrals, :data:`BUDGET`) bounds the time on long paths; it counts
work, not seconds, so the answer is the same on every machine. Measured on the bench's
pairs: turtlebot3_world 0.9836 → 0.9698 of the 8-connected optimum (2–4 ms a path).
"""

from __future__ import annotations

import itertools
import math

import numba
import numpy as np
from numpy.typing import NDArray

from ..costs import _path_clearance, _segment_cost, _segment_cost_below, segment_keeps
from ..geometry import TOL, Geometry
from ..geometry.kernels import segment_free

__all__ = ["BUDGET", "SPACING", "STEPS", "clearance_floor", "relax"]

STEPS = np.array([1.0, 0.5, 0.25, 0.125])
"""The move lengths tried, coarse to fine (cells, in each axis)."""
SPACING = 3.0
"""Longest piece a stretch is cut into before the relaxation (cells)."""
CLEARANCE_CAP = 64.0
"""Past this many cells from every blocked cell, a path's clearance sets no floor."""
BUDGET = 60_000
"""Cells the relaxation's cost integrals may walk for one path, both rounds together (about
2 ms). On turtlebot3_world's bench pairs 40 k gives a median cost ratio of 0.96992, 60 k to
120 k 0.96976; the warehouse's 90 m paths would use up to 1.7 M."""


def _subdivided(path: NDArray[np.float64], spacing: float) -> NDArray[np.float64]:
    """The polyline with every segment cut into equal pieces at most ``spacing`` long (max-norm)."""
    pts = [path[:1]]
    for a, b in itertools.pairwise(path):
        k = max(1, math.ceil(float(np.abs(b - a).max()) / spacing - 1e-9))
        pts.append(a + (np.arange(1, k + 1)[:, None] / k) * (b - a))
    return np.ascontiguousarray(np.vstack(pts))


@numba.njit(cache=True, nogil=True, inline="always")
def _walk(ax, ay, bx, by):
    """The cells a cost integral from a to b walks, about (its work)."""
    return int(max(abs(bx - ax), abs(by - ay))) + 1


@numba.njit(cache=True, nogil=True)
def _relax_kernel(p, f, xs, ys, bx, by, cov, tol, steps, budget, blocked, floor):  # pragma: no cover - compiled
    """Relax the vertices of ``p`` in place (see the module docstring); returns the work left."""
    n = p.shape[0]
    dirty = np.ones(n, np.bool_)
    nxt = np.zeros(n, np.bool_)
    for step in steps:
        dirty[:] = True
        while budget > 0:
            nxt[:] = False
            moved = False
            for i in range(1, n - 1):
                if not dirty[i] or budget <= 0:
                    continue
                ax, ay, cx, cy = p[i - 1, 0], p[i - 1, 1], p[i + 1, 0], p[i + 1, 1]
                ux, uy = p[i, 0], p[i, 1]
                best = _segment_cost(f, ax, ay, ux, uy) + _segment_cost(f, ux, uy, cx, cy)
                budget -= _walk(ax, ay, ux, uy) + _walk(ux, uy, cx, cy)
                mx, my = 0.0, 0.0
                for dx in (-step, 0.0, step):
                    for dy in (-step, 0.0, step):
                        if dx == 0.0 and dy == 0.0:
                            continue
                        qx, qy = ux + dx, uy + dy
                        lim = best - 1e-12
                        budget -= _walk(ax, ay, qx, qy) + _walk(qx, qy, cx, cy)
                        c = _segment_cost_below(f, ax, ay, qx, qy, 0.0, lim, 1.0)
                        if c >= lim:
                            continue
                        c += _segment_cost_below(f, qx, qy, cx, cy, c, lim, 1.0)
                        if (
                            c < lim
                            and segment_free(ax, ay, qx, qy, xs, ys, bx, by, cov, tol)
                            and segment_free(qx, qy, cx, cy, xs, ys, bx, by, cov, tol)
                            and segment_keeps(blocked, ax, ay, qx, qy, floor)
                            and segment_keeps(blocked, qx, qy, cx, cy, floor)
                        ):
                            best, mx, my = c, dx, dy
                if mx != 0.0 or my != 0.0:
                    p[i, 0], p[i, 1] = ux + mx, uy + my
                    nxt[i - 1] = nxt[i] = nxt[i + 1] = True
                    moved = True
            for i in range(1, n - 2):  # two vertices together: a segment shifted onto a cheaper line
                if not (dirty[i] or dirty[i + 1]) or budget <= 0:
                    continue
                ax, ay, dx_, dy_ = p[i - 1, 0], p[i - 1, 1], p[i + 2, 0], p[i + 2, 1]
                ux, uy, vx, vy = p[i, 0], p[i, 1], p[i + 1, 0], p[i + 1, 1]
                best = (
                    _segment_cost(f, ax, ay, ux, uy)
                    + _segment_cost(f, ux, uy, vx, vy)
                    + _segment_cost(f, vx, vy, dx_, dy_)
                )
                budget -= _walk(ax, ay, ux, uy) + _walk(ux, uy, vx, vy) + _walk(vx, vy, dx_, dy_)
                mx, my = 0.0, 0.0
                for dx in (-step, 0.0, step):
                    for dy in (-step, 0.0, step):
                        if dx == 0.0 and dy == 0.0:
                            continue
                        lim = best - 1e-12
                        budget -= (
                            _walk(ux, uy, vx, vy) + _walk(ax, ay, ux + dx, uy + dy) + _walk(vx + dx, vy + dy, dx_, dy_)
                        )
                        c = _segment_cost_below(f, ux + dx, uy + dy, vx + dx, vy + dy, 0.0, lim, 1.0)
                        if c >= lim:
                            continue
                        c += _segment_cost_below(f, ax, ay, ux + dx, uy + dy, c, lim, 1.0)
                        if c >= lim:
                            continue
                        c += _segment_cost_below(f, vx + dx, vy + dy, dx_, dy_, c, lim, 1.0)
                        if (
                            c < lim
                            and segment_free(ax, ay, ux + dx, uy + dy, xs, ys, bx, by, cov, tol)
                            and segment_free(ux + dx, uy + dy, vx + dx, vy + dy, xs, ys, bx, by, cov, tol)
                            and segment_free(vx + dx, vy + dy, dx_, dy_, xs, ys, bx, by, cov, tol)
                            and segment_keeps(blocked, ax, ay, ux + dx, uy + dy, floor)
                            and segment_keeps(blocked, ux + dx, uy + dy, vx + dx, vy + dy, floor)
                            and segment_keeps(blocked, vx + dx, vy + dy, dx_, dy_, floor)
                        ):
                            best, mx, my = c, dx, dy
                if mx != 0.0 or my != 0.0:
                    p[i, 0], p[i, 1], p[i + 1, 0], p[i + 1, 1] = ux + mx, uy + my, vx + mx, vy + my
                    nxt[i - 1] = nxt[i] = nxt[i + 1] = nxt[i + 2] = True
                    moved = True
            if not moved:
                break
            dirty[:] = nxt
    return budget


def clearance_floor(geo: Geometry, path: NDArray[np.float64]) -> float:
    """The path's smallest clearance, the floor its relaxation keeps (``inf`` past :data:`CLEARANCE_CAP`)."""
    blocked = np.ascontiguousarray(np.asarray(geo.grid, dtype=bool))
    return float(_path_clearance(blocked, np.ascontiguousarray(path, dtype=np.float64), CLEARANCE_CAP))


def relax(
    geo: Geometry,
    path: NDArray[np.float64],
    factors: NDArray[np.float64],
    budget: int = BUDGET,
    floor: float | None = None,
) -> tuple[NDArray[np.float64], int]:
    """``path`` (feasible) cut into pieces and relaxed, keeping ``floor`` (default: the path's own
    clearance); the work left of ``budget``. Never dearer, always feasible."""
    p = _subdivided(np.asarray(path, dtype=np.float64), SPACING)
    bx, by = geo.bands
    f = np.ascontiguousarray(factors, dtype=np.float64)
    blocked = np.ascontiguousarray(np.asarray(geo.grid, dtype=bool))
    floor = clearance_floor(geo, p) if floor is None else floor
    left = int(_relax_kernel(p, f, geo.xs, geo.ys, bx, by, geo.covered, TOL, STEPS, int(budget), blocked, floor))
    return p, left
