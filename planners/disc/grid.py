"""``astar`` and ``thetastar`` for a round robot (../shared/DESIGN.md §1b).

``astar``: the grid graph of :mod:`planners.grid.gridgraph` is built from the problem's
geometry through its exact tests alone (``points_free``, ``segments_free``), so on a
:class:`~planners.disc.geometry.DiscGeometry` its nodes are the cell centres free for the
disc and its moves the segments the disc can sweep (a diagonal also needs the four
straight moves around its square, as at a clearance): :func:`planners.grid.astar.search`
runs on it unchanged, jump points included where the graph is the MovingAI rule on its nodes.

``thetastar``: Theta*'s compiled kernel reads the square model's arrays, so for a disc
the any-angle path is built from A*'s instead: greedy farthest-visible shortcuts with the
exact disc test, then each interior vertex is slid toward the straight line through its
neighbours as far as both its segments stay free (bisection), repeated while it shortens
the path by more than 1e-9. Every step keeps the path feasible and never makes it longer
than A*'s, which is the promise of :mod:`planners.grid.thetastar` too. Under a cost
layer (§1c) it returns A*'s cost-optimal path unshortened: the cost-aware shortcut pass
(:mod:`planners.grid.costpull`) reads the square model's arrays too.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..context import SearchContext, SolverOutput
from ..geometry import path_length
from ..grid import astar
from ..problem import Problem
from .geometry import DiscGeometry

__all__ = ["RELAX_ROUNDS", "astar_solve", "shortcut", "taut", "thetastar_solve"]

RELAX_ROUNDS = 8
"""Passes of the vertex slide at most (each pass tries every interior vertex once)."""


def astar_solve(problem: Problem, params: object, ctx: SearchContext) -> SolverOutput:
    """A* on the disc's grid graph (module docstring)."""
    return astar.search(problem, ctx)


def shortcut(geo: DiscGeometry, path: NDArray[np.float64]) -> NDArray[np.float64]:
    """Greedy shortcuts: from each kept vertex, jump to the farthest later one it sees."""
    pts = np.asarray(path, dtype=float)
    if len(pts) <= 2:
        return pts
    keep = [0]
    i = 0
    n = len(pts)
    while i < n - 1:
        later = np.arange(i + 1, n)
        ok = geo.segments_free(pts[i][None], pts[later])
        ok[0] = True  # the path's own segment
        i = int(later[np.nonzero(ok)[0].max()])
        keep.append(i)
    return pts[keep]


def taut(geo: DiscGeometry, path: NDArray[np.float64], rounds: int = RELAX_ROUNDS) -> NDArray[np.float64]:
    """Slide interior vertices toward their neighbours' line while both segments stay free."""
    pts = np.array(path, dtype=float)
    for _ in range(rounds):
        before = path_length(pts)
        for i in range(1, len(pts) - 1):
            a, v, b = pts[i - 1], pts[i], pts[i + 1]
            ab = b - a
            ll = float(ab @ ab)
            if ll == 0.0:
                continue
            t = min(1.0, max(0.0, float((v - a) @ ab) / ll))
            target = a + t * ab
            lo, hi = 0.0, 1.0
            cand = v + hi * (target - v)
            if geo.segments_free(np.array([a, cand]), np.array([cand, b])).all():
                pts[i] = cand
                continue
            for _ in range(20):
                mid = 0.5 * (lo + hi)
                cand = v + mid * (target - v)
                if geo.segments_free(np.array([a, cand]), np.array([cand, b])).all():
                    lo = mid
                else:
                    hi = mid
            if lo > 0.0:
                pts[i] = v + lo * (target - v)
        pts = shortcut(geo, pts)
        if before - path_length(pts) <= 1e-9:
            break
    return pts


def thetastar_solve(problem: Problem, params: object, ctx: SearchContext) -> SolverOutput:
    """An any-angle path for the disc from A*'s (module docstring)."""
    out = astar.search(problem, ctx)
    if out.path is None:
        return out
    if ctx.factors is not None:  # length shortcuts could raise a §1c cost: A*'s cost-optimal path as it is
        return SolverOutput(out.path, message="A*'s cost-optimal path (a disc: no cost-aware shortcuts yet)")
    geo = problem.geometry
    assert isinstance(geo, DiscGeometry)
    path = taut(geo, shortcut(geo, np.asarray(out.path, dtype=float)))
    ctx.end_iteration(path_length(path), None)
    return SolverOutput(path, message=out.message)
