"""The relaxation of a costed path's vertices (:mod:`planners.grid.costrelax`), checked with
references written apart: the path stays feasible (the independent segment test), its
§1c cost (cut into pieces the plain way) never rises, and it keeps the clearance floor
(brute force over every blocked square)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners import Costs, PlanningError, Problem, inflation_layer, plan
from planners.grid import costrelax
from planners.grid.costpull import cheapest_shortcuts
from tests.planners.cost_reference import segment_square
from tests.planners.reference import reference_path_feasible
from tests.planners.test_costs import _pieces_cost


def _cost(path: np.ndarray, factors: np.ndarray) -> float:
    return sum(_pieces_cost(factors, a, b) for a, b in itertools.pairwise(np.asarray(path, dtype=float)))


def _clearance(path: np.ndarray, grid: np.ndarray) -> float:
    blocked = [(int(x), int(y)) for y, x in np.argwhere(grid)]
    return min(segment_square(tuple(a), tuple(b), cx, cy) for a, b in itertools.pairwise(np.asarray(path, dtype=float)) for cx, cy in blocked)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0.0, 0.4, 1.0]))
def test_relaxing_keeps_the_path_feasible_never_dearer_and_off_the_walls(seed: int, clearance: float) -> None:
    rng = np.random.default_rng(seed)
    h, w = rng.integers(8, 20, 2)
    grid = rng.random((h, w)) < 0.15
    grid[0, :] = grid[-1, :] = True  # a blocked cell always exists
    free = np.argwhere(~grid)
    if len(free) < 2:
        return
    (sy, sx), (ty, tx) = free[rng.choice(len(free), 2, replace=False)]
    try:
        problem = Problem.create(grid, (float(sx), float(sy)), (float(tx), float(ty)), clearance)
    except PlanningError:
        return
    costs = Costs(inflation_layer(grid, robot_radius=0.0, inflation_radius=4.0, cost_scaling_factor=0.7), 2.5)
    grid_path = plan(problem, "astar", costs=costs)
    if not grid_path.ok:
        return
    geo = problem.geometry
    shortcut = cheapest_shortcuts(geo, np.asarray(grid_path.path, dtype=float), costs.factors)
    floor = costrelax.clearance_floor(geo, shortcut)
    relaxed, _ = costrelax.relax(geo, shortcut, costs.factors, floor=floor)
    assert reference_path_feasible(grid, relaxed, clearance)
    assert np.array_equal(relaxed[0], shortcut[0]) and np.array_equal(relaxed[-1], shortcut[-1])
    assert _cost(relaxed, costs.factors) <= _cost(shortcut, costs.factors) + 1e-9
    assert _clearance(relaxed, grid) >= min(floor, _clearance(shortcut, grid)) - 1e-9
    # the whole pipeline too: never dearer than A*, feasible, the floor kept
    theta = plan(problem, "thetastar", costs=costs)
    assert theta.ok and reference_path_feasible(grid, theta.path, clearance)
    assert theta.cost <= grid_path.cost + 1e-9
    assert _clearance(theta.path, grid) >= floor - 1e-9


def test_relaxing_finds_cheaper_paths_off_the_centres_and_stops_on_its_budget() -> None:
    # a room whose cheap way runs along a shelf: off the centres a path pays less (edges, bends)
    grid = np.zeros((24, 36), dtype=bool)
    grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = True
    for x0 in (7, 17, 27):
        grid[4:17, x0 : x0 + 3] = True
    costs = Costs(inflation_layer(grid, robot_radius=2.0, inflation_radius=8.0, cost_scaling_factor=0.2), 2.0)
    problem = Problem.create(grid, (3.0, 3.0), (32.0, 19.0), 2.0)
    geo = problem.geometry
    shortcut = cheapest_shortcuts(geo, np.asarray(plan(problem, "astar", costs=costs).path, dtype=float), costs.factors)
    relaxed, _ = costrelax.relax(geo, shortcut, costs.factors)
    assert _cost(relaxed, costs.factors) < _cost(shortcut, costs.factors) - 0.1
    assert any(not float(v).is_integer() for v in relaxed.ravel())  # vertices left the centres
    idle, left = costrelax.relax(geo, shortcut, costs.factors, budget=0)
    assert left == 0 and _cost(idle, costs.factors) == pytest.approx(_cost(shortcut, costs.factors), abs=1e-9)
