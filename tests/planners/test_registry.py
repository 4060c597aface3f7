"""Declared capabilities and composed termination conditions, checked against behaviour."""

from __future__ import annotations

import numpy as np
import pytest

from planners import ALGORITHMS, Problem, Status, Termination, get_algorithm, plan
from planners.registry import CAPABILITIES
from tests.planners.reference import reference_shortest_length

GRID = np.array([[0, 0, 0, 0, 0], [0, 1, 1, 1, 0], [0, 0, 0, 1, 0], [1, 1, 0, 1, 0], [0, 0, 0, 0, 0]], dtype=bool)


def test_every_algorithm_declares_its_capabilities():
    assert set(CAPABILITIES) == set(ALGORITHMS)
    assert [a for a in ALGORITHMS if get_algorithm(a).capabilities.optimal] == ["exact"]


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("d", [0.0, 0.2])
def test_proven_optimal_only_where_declared_and_then_true(algorithm, d):
    p = Problem.create(GRID, (0, 0), (0, 4), d)
    res = plan(p, algorithm, seed=3)
    assert res.ok
    if get_algorithm(algorithm).capabilities.optimal:
        assert res.proven_optimal
        assert res.length == pytest.approx(reference_shortest_length(GRID, (0, 0), (0, 4), d), abs=1e-6)
    else:
        assert not res.proven_optimal


def test_optimal_and_infeasibility_proving_planner_reports_closed_without_the_precheck():
    closed = GRID.copy()
    closed[3, :] = True  # a wall across the map: the goal row is cut off
    p = Problem.create(closed, (0, 0), (0, 4))
    for a in ALGORITHMS:
        if get_algorithm(a).capabilities.proves_infeasibility:
            res = plan(p, a, precheck=False)
            assert res.path is None and res.status in (Status.NO_PATH_FOUND, Status.CLOSED_ENVIRONMENT)


def test_termination_conditions_compose():
    flag = [False]
    t = Termination(timeout_s=5.0) | Termination(max_iterations=3, cancel=lambda: flag[0]) | Termination(timeout_s=2.0)
    assert t.timeout_s == 2.0 and t.max_iterations == 3
    assert t.cancel is not None and not t.cancel()
    flag[0] = True
    assert t.cancel()
    res = plan(Problem.create(GRID, (0, 0), (0, 4)), "mpso", seed=1, termination=Termination(max_iterations=2) | Termination(timeout_s=30))
    assert res.iterations == 2  # the cap of the composed condition ended it
