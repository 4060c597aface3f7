"""Properties every planner keeps, over random maps, clearances and seeds (hypothesis).

Feasibility and the optimum come from ``tests/planners/reference.py``, a deliberately
simple implementation that shares no code with ``planners.geometry``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planners import ALGORITHMS, PlanningError, Problem, Status, Termination, plan
from planners.formats.presets import get_preset
from tests.planners.reference import reference_path_feasible, reference_shortest_length

RUNS = [(a, v) for a in ALGORITHMS for v in (("enhanced", "paper") if a in ("mga", "mpso") else (None,))]


@st.composite
def problems(draw):
    w, h = draw(st.integers(3, 9)), draw(st.integers(3, 9))
    density = draw(st.sampled_from([0.0, 0.1, 0.25, 0.4]))
    seed = draw(st.integers(0, 2**16))
    rng = np.random.default_rng(seed)
    grid = rng.random((h, w)) < density
    clearance = draw(st.sampled_from([0.0, 0.0, 0.2, 0.35]))
    free = np.argwhere(~grid)
    assume(len(free) >= 2)
    i, j = draw(st.integers(0, len(free) - 1)), draw(st.integers(0, len(free) - 1))
    assume(i != j)
    start, goal = free[i][::-1].tolist(), free[j][::-1].tolist()
    try:
        return Problem.create(grid, start, goal, clearance)
    except PlanningError:
        assume(False)


@pytest.mark.parametrize(("algorithm", "variant"), RUNS)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(problem=problems(), seed=st.integers(0, 2**32 - 1))
def test_every_returned_path_is_feasible_and_never_beats_the_optimum(algorithm, variant, problem, seed):
    result = plan(problem, algorithm, variant=variant, seed=seed, termination=Termination(timeout_s=20))
    optimum = reference_shortest_length(problem.grid, problem.start, problem.goal, problem.clearance)
    if not np.isfinite(optimum):
        assert result.status == Status.CLOSED_ENVIRONMENT and result.path is None
        return
    assert result.status != Status.INFEASIBLE_PATH
    if result.path is None:
        # only the paper variants may give up on a solvable map
        assert variant == "paper", result.status
        return
    path = result.path
    assert result.feasible
    assert tuple(path[0]) == problem.start and tuple(path[-1]) == problem.goal
    assert reference_path_feasible(problem.grid, path.tolist(), problem.clearance)
    assert result.length == pytest.approx(float(np.hypot(*np.diff(path, axis=0).T).sum()), abs=1e-9)
    assert result.length >= optimum - 1e-6


@pytest.mark.parametrize(("algorithm", "variant"), RUNS)
@pytest.mark.parametrize("preset", ["paper-env1-closed", "paper-env2-closed"])
def test_closed_presets_are_reported_as_closed(algorithm, variant, preset):
    result = plan(get_preset(preset), algorithm, variant=variant, seed=1)
    assert result.status == Status.CLOSED_ENVIRONMENT
    assert result.error["code"] == "closed_environment"
    assert result.path is None and not result.feasible


@pytest.mark.parametrize(("algorithm", "variant"), RUNS)
def test_same_seed_same_result(algorithm, variant):
    p = get_preset("paper-env2")
    a = plan(p, algorithm, variant=variant, seed=12345, termination=Termination(timeout_s=30))
    b = plan(p, algorithm, variant=variant, seed=12345, termination=Termination(timeout_s=30))
    assert a.status == b.status
    assert (a.path is None and b.path is None) or np.array_equal(a.path, b.path)
    assert a.best_length_history == b.best_length_history
