"""Honest convergence (issue 12): every iterative planner's history ends at the reported length.

The final refinement (MGA*'s finalists pulled taut, MPSO*'s refine pass) is its own,
last step of ``best_length_history`` when it shortens the path; nothing else is added.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planners import Problem, plan
from planners.formats.presets import get_preset
from planners.termination import Termination

ITERATIVE = [("mga", "enhanced"), ("mga", "paper"), ("mpso", "enhanced"), ("mpso", "paper")]


def _maze() -> Problem:
    """A serpentine: three walls with alternating gaps, so grid-bound paths are far from taut."""
    g = np.zeros((21, 21), dtype=int)
    for i, x in enumerate((5, 10, 15)):
        g[:, x] = 1
        if i % 2:
            g[0:2, x] = 0
        else:
            g[-2:, x] = 0
    return Problem.create(g.tolist(), (1, 1), (19, 19))


def _check(r, iterations_cap: int | None = None) -> None:
    hist = r.best_length_history
    assert r.ok, (r.status, r.message)
    assert hist[-1] == r.length  # exactly, not approximately
    assert len(hist) in (r.iterations, r.iterations + 1)
    if len(hist) == r.iterations + 1:  # a refinement step: it shortened the path
        assert hist[-2] is not None and hist[-2] > r.length
    finite = [v for v in hist if v is not None]
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(finite))  # the best so far never grows


CASES = [(a, v, "paper-env1") for a, v in ITERATIVE] + [
    ("mga", "enhanced", "maze"),
    ("mpso", "enhanced", "maze"),
    ("mga", "enhanced", "paper-env2"),
    ("mpso", "enhanced", "paper-env2"),
    ("mga", "paper", "paper-env2"),  # the paper variants give up on the maze
]


@pytest.mark.parametrize(("algorithm", "variant", "problem_name"), CASES)
def test_history_ends_at_the_reported_length(algorithm, variant, problem_name):
    problem = _maze() if problem_name == "maze" else get_preset(problem_name)
    solved = 0
    for seed in range(4):
        r = plan(problem, algorithm, variant=variant, seed=seed, termination=Termination(timeout_s=30))
        if r.ok:
            _check(r)
            solved += 1
    assert solved >= 1, f"{algorithm}/{variant} solved no seed on {problem_name}"


@pytest.mark.parametrize("algorithm", ["mga", "mpso"])
def test_a_refinement_that_shortens_is_its_own_step(algorithm):
    """On the maze the enhanced variants' final pass shortens the path: one extra entry."""
    steps = 0
    for seed in range(4):
        r = plan(_maze(), algorithm, seed=seed, termination=Termination(timeout_s=30))
        _check(r)
        steps += len(r.best_length_history) == r.iterations + 1
    assert steps >= 1


def test_without_refinement_there_is_no_extra_step():
    for algorithm in ("mga", "mpso"):
        r = plan(_maze(), algorithm, seed=1, params={"refine": False}, termination=Termination(timeout_s=30))
        _check(r)
        assert len(r.best_length_history) == r.iterations


@pytest.mark.parametrize("algorithm", ["astar", "exact"])
def test_baselines_record_one_step(algorithm):
    r = plan(get_preset("paper-env1"), algorithm)
    assert r.best_length_history == [r.length] and r.iterations == 1


def test_thetastar_records_its_search_then_the_taut_pass():
    """Theta*'s path bends at cell centres; on paper-env1 its final taut pass shortens it: one extra entry."""
    r = plan(get_preset("paper-env1"), "thetastar")
    assert r.iterations == 1 and len(r.best_length_history) == 2
    assert r.best_length_history[0] > r.best_length_history[1] == r.length
