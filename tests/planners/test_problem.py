"""Every validation error of the library carries its docs/design.md §4 code."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners import Problem, plan
from planners.errors import PlanningError

OPEN = [[0, 0, 0], [0, 1, 0], [0, 0, 0]]


@pytest.mark.parametrize(
    ("grid", "start", "goal", "clearance", "code"),
    [
        ([], (0, 0), (1, 1), 0.0, "invalid_map"),
        ([[]], (0, 0), (1, 1), 0.0, "invalid_map"),
        ([[0, 0], [0]], (0, 0), (1, 1), 0.0, "invalid_map"),
        ([[0, 2], [0, 0]], (0, 0), (1, 1), 0.0, "invalid_map"),
        ([[0, "1"], [0, 0]], (0, 0), (1, 1), 0.0, "invalid_map"),
        ([[0, None], [0, 0]], (0, 0), (1, 1), 0.0, "invalid_map"),
        ([[0, 0.5], [0, 0]], (0, 0), (1, 1), 0.0, "invalid_map"),
        ("not a grid", (0, 0), (1, 1), 0.0, "invalid_map"),
        ([0, 0, 0], (0, 0), (1, 1), 0.0, "invalid_map"),
        (OPEN, (-1, 0), (2, 2), 0.0, "start_out_of_bounds"),
        (OPEN, (0, 3), (2, 2), 0.0, "start_out_of_bounds"),
        (OPEN, (0, 0), (2.6, 2), 0.0, "goal_out_of_bounds"),
        (OPEN, (1, 1), (2, 2), 0.0, "start_blocked"),
        (OPEN, (0, 0), (1, 1.2), 0.0, "goal_blocked"),
        (OPEN, (0, 0), (1.6, 0.6), 0.25, "goal_blocked"),
        (OPEN, (math.nan, 0), (2, 2), 0.0, "invalid_parameter"),
        (OPEN, (0, 0), (math.inf, 2), 0.0, "invalid_parameter"),
        (OPEN, ("0", 0), (2, 2), 0.0, "invalid_parameter"),
        (OPEN, (0, 0, 0), (2, 2), 0.0, "invalid_parameter"),
        (OPEN, (0, 0), (2, 2), -0.1, "invalid_parameter"),
        (OPEN, (0, 0), (2, 2), math.nan, "invalid_parameter"),
        (OPEN, (0, 0), (2, 2), 1.5, "invalid_parameter"),
    ],
)
def test_validation_errors(grid, start, goal, clearance, code):
    with pytest.raises(PlanningError) as info:
        Problem.create(grid, start, goal, clearance)
    assert info.value.code == code
    assert info.value.to_dict()["code"] == code and info.value.message


def test_map_too_large():
    with pytest.raises(PlanningError) as info:
        Problem.create(np.zeros((10, 10), dtype=int), (0, 0), (1, 1), max_cells=99)
    assert info.value.code == "map_too_large"
    with pytest.raises(PlanningError) as info:
        Problem.create([[0] * 10] * 10, (0, 0), (1, 1), max_cells=99)
    assert info.value.code == "map_too_large"


def test_valid_problem_is_read_only_and_keeps_values():
    p = Problem.create([[False, True], [0, 0]], [0, 0], [1.0, 1], 0.0)
    assert p.start == (0.0, 0.0) and p.goal == (1.0, 1.0)
    assert p.width == 2 and p.height == 2
    assert p.grid.dtype == bool and p.grid[0, 1]
    with pytest.raises(ValueError):
        p.grid[0, 0] = True


def test_endpoints_on_the_boundary_of_an_obstacle_are_allowed():
    p = Problem.create(OPEN, (0.5, 1.0), (2, 2))  # on the left face of the blocked cell
    assert p.start == (0.5, 1.0)


@pytest.mark.parametrize(
    ("kwargs", "code"),
    [
        ({"algorithm": "dijkstra"}, "invalid_parameter"),
        ({"algorithm": "mpso", "variant": "turbo"}, "invalid_parameter"),
        ({"algorithm": "astar", "variant": "paper"}, "invalid_parameter"),
        ({"algorithm": "astar", "params": {"no_such_param": 1}}, "invalid_parameter"),
        ({"algorithm": "astar", "seed": -1}, "invalid_parameter"),
        ({"algorithm": "astar", "seed": 2**40}, "invalid_parameter"),
        ({"algorithm": "astar", "seed": "7"}, "invalid_parameter"),
    ],
)
def test_plan_argument_errors(kwargs, code):
    p = Problem.create(OPEN, (0, 0), (2, 2))
    with pytest.raises(PlanningError) as info:
        plan(p, **kwargs)
    assert info.value.code == code


def test_a_problem_on_a_built_geometry_shares_it_and_checks_its_ends() -> None:
    """``Problem.on``: the geometry is the one given (not built again), the clearance or a disc's
    radius comes from it, and the endpoints are refused with the codes ``Problem.create`` gives."""
    from planners.disc import DiscGeometry
    from planners.geometry import Geometry

    grid = np.zeros((8, 8), dtype=bool)
    grid[3:5, 3:5] = True
    geo = Geometry(grid, 0.3)
    p = Problem.on(geo, (0.5, 0.5), (6, 6))
    assert p.geometry is geo and p.clearance == 0.3 and not p.is_disc
    assert plan(p, "exact").length == pytest.approx(plan(Problem.create(grid, (0.5, 0.5), (6, 6), 0.3), "exact").length)
    for start, code in (((3.5, 3.5), "start_blocked"), ((-2, 0), "start_out_of_bounds"), ((2.9, 3.5), "start_blocked")):
        with pytest.raises(PlanningError) as err:
            Problem.on(geo, start, (6, 6))
        assert err.value.code == code
    disc = DiscGeometry(grid, 1.0)
    d = Problem.on(disc, (1, 1), (6, 6))
    assert d.geometry is disc and d.is_disc and d.robot_radius == 1.0 and d.clearance == 0.0
    with pytest.raises(PlanningError) as err:
        Problem.on(disc, (2.5, 2.5), (6, 6))
    assert err.value.code == "start_blocked"
