"""MGA* (planners/metaheuristics/mga.py) in both variants, and the smoothing passes it relies on.

Yardsticks are independent of the code under test: the preset's stored exact optimum,
the ``exact`` planner or ``tests/planners/reference.py`` on small maps, the ``.scen``
optimal lengths, the ``astar`` planner, two independent feasibility checkers (the
dense-sampling one of ``conftest.py`` and ``reference.py``), and hand-computed lengths.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners import InvalidParameter, Problem, Status, Termination, plan
from planners.context import SearchContext
from planners.formats.presets import get_preset, preset_info
from planners.metaheuristics import mga
from planners.metaheuristics.smoothing import refine, shortcut, simplify_many, taut_many
from tests.planners.reference import reference_path_feasible, reference_shortest_length

SEEDS = range(20)


def _check_path(problem: Problem, result, checker) -> None:  # type: ignore[no-untyped-def]
    """A returned path starts and ends where asked, is feasible, and its length is its polyline length."""
    path = result.path
    assert result.feasible
    assert tuple(path[0]) == problem.start and tuple(path[-1]) == problem.goal
    assert checker(problem.grid, path, problem.clearance)  # dense sampling (conftest)
    assert reference_path_feasible(problem.grid, path, problem.clearance)  # brute-force quadrant rule
    assert result.length == pytest.approx(float(np.hypot(*np.diff(path, axis=0).T).sum()), abs=1e-9)


def _maze() -> np.ndarray:
    """A 21 x 21 serpentine maze: horizontal walls every 4 rows, gaps alternating left/right."""
    grid = np.zeros((21, 21), dtype=bool)
    for k, row in enumerate(range(3, 21, 4)):
        grid[row, :] = True
        if k % 2 == 0:
            grid[row, 18:] = False  # gap on the right
        else:
            grid[row, :3] = False  # gap on the left
    return grid


# ------------------------------------------------------------------ enhanced variant


def test_enhanced_on_paper_env1_is_feasible_and_near_the_exact_optimum(path_checker):
    problem = get_preset("paper-env1")
    exact = preset_info("paper-env1").exact_length
    lengths = []
    for seed in SEEDS:
        r = plan(problem, "mga", seed=seed)
        assert r.status == Status.SOLVED
        _check_path(problem, r, path_checker)
        assert r.length >= exact - 1e-6
        lengths.append(r.length)
    # the quality target: median within 1 % of the exact optimum
    assert np.median(lengths) <= 1.01 * exact


def test_enhanced_on_paper_env2_finds_the_long_detour(path_checker):
    problem = get_preset("paper-env2")
    exact = preset_info("paper-env2").exact_length
    for seed in range(5):
        r = plan(problem, "mga", seed=seed)
        assert r.status == Status.SOLVED
        _check_path(problem, r, path_checker)
        assert exact - 1e-6 <= r.length <= 1.01 * exact


def test_enhanced_solves_a_maze_every_time_and_beats_the_grid_optimum(path_checker):
    problem = Problem.create(_maze(), (0, 0), (20, 20))
    grid_optimum = plan(problem, "astar").length
    exact = plan(problem, "exact").length
    assert grid_optimum > 3 * math.hypot(20, 20)  # the serpentine really forces the long way round
    for seed in SEEDS:
        r = plan(problem, "mga", seed=seed)
        assert r.status == Status.SOLVED
        _check_path(problem, r, path_checker)
        assert exact - 1e-6 <= r.length <= grid_optimum + 1e-9


def test_enhanced_never_longer_than_the_scen_optimum_on_the_maze_benchmark(movingai, path_checker):
    _, base, lines = movingai("maze-32-32-2-random-1.scen")
    for k, line in enumerate(lines[::23]):
        problem = base.with_endpoints(line.start, line.goal)
        r = plan(problem, "mga", seed=k)
        assert r.status == Status.SOLVED
        _check_path(problem, r, path_checker)
        assert r.length <= line.optimal_length + 1e-3


def test_enhanced_with_clearance_off_the_cell_centres(path_checker):
    """An L-shaped corridor two cells wide at clearance 0.6 holds no usable cell centre:
    the elementary-rectangle fallback still finds the exact optimum."""
    grid = np.ones((12, 12), dtype=bool)
    grid[1:3, 1:11] = False
    grid[1:11, 9:11] = False
    problem = Problem.create(grid, (1.5, 1.5), (9.5, 9.5), clearance=0.6)
    r = plan(problem, "mga", seed=3)
    assert r.status == Status.SOLVED
    _check_path(problem, r, path_checker)
    # hand-computed: the band is y in [1.1, 1.9] then x in [9.1, 9.9]; the taut path bends at (9.1, 1.9)
    assert r.length == pytest.approx(math.hypot(7.6, 0.4) + math.hypot(0.4, 7.6), abs=1e-6)


def test_enhanced_best_length_never_gets_worse_and_history_is_recorded():
    problem = get_preset("paper-env1")
    r = plan(problem, "mga", seed=7, params={"iterations": 8})
    assert r.iterations == 8
    assert len(r.population_sizes) == 8
    hist = np.array(r.best_length_history, dtype=float)
    assert np.all(np.diff(hist) <= 1e-12)  # elitism, and the final pass never lengthens
    # the final pass is its own step exactly when it shortened the path (tests/planners/test_history.py)
    assert len(hist) == 8 + (r.length < hist[7]) and hist[-1] == r.length
    assert r.evaluations >= r.population_sizes[0]


# --------------------------------------------------------------------- paper variant


def test_paper_variant_on_paper_env1_is_feasible_and_never_beats_the_optimum(path_checker):
    problem = get_preset("paper-env1")
    exact = preset_info("paper-env1").exact_length
    for seed in range(4):
        r = plan(problem, "mga", variant="paper", seed=seed)
        assert r.status == Status.SOLVED, r.message
        _check_path(problem, r, path_checker)
        assert r.length >= exact - 1e-6
        assert r.iterations == 5
        hist = np.array(r.best_length_history, dtype=float)
        assert np.all(np.diff(hist) <= 1e-12)  # elitism keeps the best
        # the chromosome layout: start, `waypoints` genes, goal (repeats dropped)
        assert len(r.path) <= mga.Params().waypoints + 2


def test_paper_variant_gives_up_on_a_closed_map_without_the_precheck():
    problem = get_preset("paper-env1-closed")
    r = plan(problem, "mga", variant="paper", seed=1, params={"max_population": 500}, precheck=False)
    assert r.status == Status.NO_PATH_FOUND and r.path is None
    assert r.evaluations == 500  # it drew the whole maximum population size
    assert "maximum population" in (r.message or "")
    assert plan(problem, "mga", variant="paper", seed=1).status == Status.CLOSED_ENVIRONMENT


def test_enhanced_on_a_closed_map():
    problem = get_preset("paper-env2-closed")
    assert plan(problem, "mga", seed=1).status == Status.CLOSED_ENVIRONMENT
    r = plan(problem, "mga", seed=1, precheck=False)
    assert r.status == Status.NO_PATH_FOUND and r.path is None


@pytest.mark.parametrize("variant", ["enhanced", "paper"])
def test_same_seed_same_result(variant):
    problem = get_preset("paper-env1")
    a = plan(problem, "mga", variant=variant, seed=12345, params={"iterations": 3})
    b = plan(problem, "mga", variant=variant, seed=12345, params={"iterations": 3})
    assert np.array_equal(a.path, b.path)
    assert a.best_length_history == b.best_length_history and a.evaluations == b.evaluations
    c = plan(problem, "mga", variant=variant, seed=54321, params={"iterations": 3})
    assert c.status == Status.SOLVED


# ------------------------------------------------------------------------ anytime


class _StopAfter(SearchContext):
    """A context whose deadline arrives at the n-th check (deterministic anytime test)."""

    def __init__(self, n: int, variant: str) -> None:
        super().__init__(seed=np.random.default_rng(5), variant=variant)
        self.left = n

    def stop_reason(self):  # type: ignore[no-untyped-def]
        self.left -= 1
        return "deadline" if self.left < 0 else None


@pytest.mark.parametrize("variant", ["enhanced", "paper"])
@pytest.mark.parametrize("checks", [0, 1, 2, 4])
def test_solver_returns_its_best_feasible_path_at_the_deadline(variant, checks, path_checker):
    problem = get_preset("paper-env1")
    out = mga.solve(problem, mga.Params(), _StopAfter(checks, variant))
    assert out.stopped == "deadline"
    if checks == 0:
        assert out.path is None  # nothing computed yet
    if out.path is not None:
        assert np.array_equal(out.path[0], problem.start) and np.array_equal(out.path[-1], problem.goal)
        assert path_checker(problem.grid, out.path, 0.0)


def test_tiny_timeout_gives_a_deadline_status():
    problem = get_preset("paper-env1")
    r = plan(problem, "mga", seed=1, termination=Termination(timeout_s=1e-9))
    assert r.status == Status.DEADLINE_EXCEEDED and r.path is None
    for timeout in (0.002, 0.01):
        r = plan(problem, "mga", seed=1, params={"iterations": 1000}, termination=Termination(timeout_s=timeout))
        assert r.status in (Status.DEADLINE_REACHED, Status.DEADLINE_EXCEEDED)
        assert (r.path is not None) == (r.status == Status.DEADLINE_REACHED)


def test_cancel_and_iteration_cap():
    problem = get_preset("paper-env1")
    r = plan(problem, "mga", seed=1, termination=Termination(cancel=lambda: True))
    assert r.status == Status.CANCELLED and r.path is None
    r = plan(problem, "mga", seed=1, params={"iterations": 50}, termination=Termination(max_iterations=2))
    assert r.status == Status.SOLVED and r.iterations == 2


# --------------------------------------------------------------------- parameters


@pytest.mark.parametrize(
    "params",
    [
        {"population": 1},
        {"population": 2.5},
        {"crossover_probability": 1.5},
        {"crossover_probability": -0.1},
        {"iterations": 0},
        {"waypoints": 1},
        {"max_population": 10**7},
        {"max_population": 1},
        {"population": 200, "max_population": 100},
        {"spread": -1},
        {"refine": 1},
        {"finalists": 0},
        {"mutation": 0.1},
    ],
)
def test_bad_parameters_are_refused(params):
    with pytest.raises(InvalidParameter) as err:
        plan(get_preset("paper-env1"), "mga", seed=1, params=params)
    assert err.value.code == "invalid_parameter"


# ---------------------------------------------------------------------- smoothing


def _one_block() -> Problem:
    grid = np.zeros((3, 3), dtype=bool)
    grid[1, 1] = True
    return Problem.create(grid, (0, 1), (2, 1))


def test_refine_wraps_a_single_block_exactly():
    problem = _one_block()
    detour = np.array([[0, 1], [0, 0], [2, 0], [2, 1]], dtype=float)
    out = refine(problem.geometry, detour)
    # hand-computed: (0,1) -> (0.5,0.5) -> (1.5,0.5) -> (2,1)
    assert out.tolist() == [[0, 1], [0.5, 0.5], [1.5, 0.5], [2, 1]]
    assert float(np.hypot(*np.diff(out, axis=0).T).sum()) == pytest.approx(1 + math.sqrt(2))


def test_taut_keeps_the_side_of_the_obstacle():
    """Tightening stays in the homotopy class: a path round the top is not pulled to the bottom."""
    problem = _one_block()
    top = np.array([[0, 1], [0, 2], [2, 2], [2, 1]], dtype=float)
    (out,) = taut_many(problem.geometry, [top])
    assert out.tolist() == [[0, 1], [0.5, 1.5], [1.5, 1.5], [2, 1]]


def test_smoothing_never_lengthens_and_stays_feasible_on_random_maps(path_checker):
    rng = np.random.default_rng(11)
    for _ in range(20):
        grid = rng.random((7, 8)) < 0.3
        free = np.argwhere(~grid)
        i, j = rng.choice(len(free), 2, replace=False)
        problem = Problem.create(grid, free[i][::-1].tolist(), free[j][::-1].tolist())
        base = plan(problem, "astar")
        if base.path is None:
            continue
        geo = problem.geometry
        before = base.length
        exact = reference_shortest_length(grid, problem.start, problem.goal)
        for out in (shortcut(geo, base.path), simplify_many(geo, [base.path])[0], taut_many(geo, [base.path])[0], refine(geo, base.path)):
            assert path_checker(grid, out, 0.0) and reference_path_feasible(grid, out)
            assert np.array_equal(out[0], base.path[0]) and np.array_equal(out[-1], base.path[-1])
            length = float(np.hypot(*np.diff(out, axis=0).T).sum())
            assert exact - 1e-6 <= length <= before + 1e-9


def test_crossings_are_exactly_the_meeting_points_of_the_two_polylines():
    """The crossover's meeting points against an orientation test, exact on integer vertices:
    every pair of non-parallel segments that meet (touching included) except at the common
    start and goal, at the meeting point."""
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(3000):
        a = rng.integers(0, 8, (int(rng.integers(2, 9)), 2)).astype(float)
        b = rng.integers(0, 8, (int(rng.integers(2, 9)), 2)).astype(float)
        b[0], b[-1] = a[0], a[-1]  # parents share their ends, as in MGA*
        want = {}
        for i in range(len(a) - 1):
            for j in range(len(b) - 1):
                p, r = a[i], a[i + 1] - a[i]
                q, s = b[j], b[j + 1] - b[j]
                den = r[0] * s[1] - r[1] * s[0]
                if den == 0:
                    continue  # parallel (or a zero-length segment): never a crossover point
                o1 = r[0] * (q[1] - p[1]) - r[1] * (q[0] - p[0])
                o2 = r[0] * (q[1] + s[1] - p[1]) - r[1] * (q[0] + s[0] - p[0])
                o3 = s[0] * (p[1] - q[1]) - s[1] * (p[0] - q[0])
                o4 = s[0] * (p[1] + r[1] - q[1]) - s[1] * (p[0] + r[0] - q[0])
                if o1 * o2 > 0 or o3 * o4 > 0:
                    continue
                t = ((q[0] - p[0]) * s[1] - (q[1] - p[1]) * s[0]) / den
                x = p + t * r
                if np.abs(x - a[0]).max() <= 1e-7 or np.abs(x - a[-1]).max() <= 1e-7:
                    continue
                want[(i, j)] = x
        ii, jj, xs = mga._crossings(a, b)
        got = {(int(i), int(j)): x for i, j, x in zip(ii, jj, xs)}
        assert got.keys() == want.keys()
        assert all(np.abs(got[k] - want[k]).max() <= 1e-9 for k in want)
        assert list(got) == sorted(got)  # row-major order: the crossover's random pick depends on it
        checked += len(want)
    assert checked > 1000
