"""MPSO* (both variants), its compiled segment kernel and the distance field.

Answer keys: hand-computed moves and small maps, the presets' exact optima, the MovingAI
``.scen`` octile optima, ``Geometry`` itself for the kernel (it must agree bit for bit),
scipy's Dijkstra for the field, and the independent dense checker of ``conftest.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from planners import InvalidParameter, PlanningError, Problem, Status, Termination, plan
from planners.formats.presets import get_preset, preset_info
from planners.geometry import Geometry, path_length
from planners.metaheuristics.fields import FastGeometry, distance_field, grid_graph
from tests.planners.reference import (
    reference_path_feasible,
    reference_point_feasible,
    reference_segment_feasible,
    reference_shortest_length,
)

SEEDS = range(20)


def grid_of(rows: list[str]) -> np.ndarray:
    """Rows as strings, row 0 first ('#' blocked)."""
    return np.array([[c == "#" for c in r] for r in rows])


# A cup open toward the start with the goal behind it: the straight line walks into the cup.
CUP = grid_of(
    [
        "...............",
        "...............",
        "...#########...",
        "...........#...",
        "...........#...",
        "...........#...",
        "...........#...",
        "...........#...",
        "...#########...",
        "...............",
        "...............",
    ]
)


# ------------------------------------------------------------------ the kernel


@pytest.mark.parametrize("clearance", [0.0, 0.2, 0.35, 0.5, 0.7])
def test_fast_segments_agree_with_the_independent_reference(clearance):
    rng = np.random.default_rng(7)
    for _ in range(3):
        h, w = rng.integers(3, 8, 2)
        grid = rng.random((h, w)) < 0.35
        fast = FastGeometry(Geometry(grid, clearance))
        n = 120
        p = rng.uniform(-1, max(h, w), (n, 2))
        q = rng.uniform(-1, max(h, w), (n, 2))
        # the hard cases: grid lines, cell centres, corners, axis-parallel and zero-length segments
        p[: n // 3] = np.round(p[: n // 3] * 2) / 2
        q[: n // 4] = np.round(q[: n // 4])
        q[n // 3 : n // 3 + 15, 0] = p[n // 3 : n // 3 + 15, 0]
        q[n // 3 + 15 : n // 3 + 30, 1] = p[n // 3 + 15 : n // 3 + 30, 1]
        q[-5:] = p[-5:]
        assert fast.points_free(p).tolist() == reference_point_feasible(grid, p, clearance).tolist()
        want = [reference_segment_feasible(grid, a, b, clearance) for a, b in zip(p, q)]
        assert fast.segments_free(p, q).tolist() == want


def test_fast_geometry_passes_everything_else_through():
    geo = Geometry(grid_of(["..", ".#"]))
    fast = FastGeometry(geo)
    assert fast.bounds == geo.bounds and np.array_equal(fast.convex_corners, geo.convex_corners)
    assert fast.path_free([[0, 0], [0, 1]]) and not fast.path_free([[0, 0], [1, 1]])


def test_prefix_stops_at_the_first_contact():
    fast = FastGeometry(Geometry(grid_of(["...", ".#.", "..."])))
    # (0,1) -> (2,1) runs into the blocked centre cell, whose face is x = 0.5
    r = fast.feasible_prefix([[0.0, 1.0]], [[2.0, 1.0]])
    assert np.allclose(r, [[0.5, 1.0]], atol=1e-6)
    # a feasible move is kept whole; a blocked start point stays put
    assert np.array_equal(fast.feasible_prefix([[0.0, 0.0]], [[2.0, 0.0]]), [[2.0, 0.0]])
    assert np.array_equal(fast.feasible_prefix([[1.0, 1.0]], [[2.0, 2.0]]), [[1.0, 1.0]])


def test_slide_follows_the_face_it_met():
    fast = FastGeometry(Geometry(grid_of(["...", ".#.", "..."])))
    # (0,0.5) -> (2,1.5) meets the face x = 0.5 at y = 0.75; the rest of the move is (1.5, 0.75):
    # along x it is blocked at once, along y it slides up the face to y = 1.5
    r = fast.feasible_prefix([[0.0, 0.5]], [[2.0, 1.5]], slide=True)
    assert np.allclose(r, [[0.5, 1.5]], atol=1e-6)


@pytest.mark.parametrize("slide", [False, True])
@pytest.mark.parametrize("clearance", [0.0, 0.3])
def test_prefix_results_are_feasible(slide, clearance):
    rng = np.random.default_rng(3)
    geo = Geometry(rng.random((9, 9)) < 0.3, clearance)
    fast = FastGeometry(geo)
    p = rng.uniform(-0.5, 8.5, (4000, 2))
    p = p[geo.points_free(p)]
    q = rng.uniform(-2, 11, (len(p), 2))
    r = fast.feasible_prefix(p, q, slide=slide)
    assert geo.points_free(r).all()
    if not slide:
        assert geo.segments_free(p, r).all()
        whole = geo.segments_free(p, q)
        assert np.array_equal(r[whole], q[whole])
        # the stop lies on the move (up to the snap onto a grid line within TOL)
        t = ((r - p) * (q - p)).sum(axis=1) / np.maximum(((q - p) ** 2).sum(axis=1), 1e-300)
        assert np.allclose(p + t[:, None] * (q - p), r, rtol=0, atol=2e-7)
        assert (t >= -1e-9).all() and (t <= 1 + 1e-9).all()


# --------------------------------------------------------------- distance field


def test_distance_field_matches_scipy_and_the_scen_optima(movingai):
    _, base, lines = movingai("maze-32-32-2-random-1.scen")
    geo = base.geometry
    for line in lines[:: len(lines) // 12]:
        field = distance_field(geo, line.goal)
        sx, sy = line.start
        assert field.dist[sy, sx] == pytest.approx(line.optimal_length, abs=1e-6)
        chain = field.descent(line.start)
        assert chain[0] == line.start and chain[-1] == line.goal
        assert path_length(np.array(chain, float)) == pytest.approx(line.optimal_length, abs=1e-6)
    g = grid_graph(geo)
    h, w = g.shape
    gx, gy = lines[0].goal
    ref = dijkstra(g.matrix, directed=True, indices=gy * w + gx).reshape(h, w)
    assert np.allclose(distance_field(geo, lines[0].goal).dist, ref, equal_nan=True)


def test_distance_field_off_centre_goal_starts_from_the_cells_that_see_it():
    geo = Geometry(grid_of(["....", "....", "...."]))
    field = distance_field(geo, (1.25, 1.0))
    assert field.dist[1, 1] == pytest.approx(0.25) and field.dist[1, 2] == pytest.approx(0.75)
    assert field.dist[0, 0] == pytest.approx(min(math.hypot(1.25, 1.0), 1 + math.hypot(0.25, 1.0), math.sqrt(2) + 0.25))


def test_distance_field_with_clearance_is_cut_by_narrow_gaps():
    grid = grid_of([".......", ".......", ".......", "###.###", ".......", ".......", "......."])
    assert distance_field(Geometry(grid, 0.3), (3, 5)).dist[1, 3] == pytest.approx(4.0)
    assert np.isinf(distance_field(Geometry(grid, 0.6), (3, 5)).dist[1, 3])  # the gap closes


# ----------------------------------------------------------------- the planner


def _check(result, problem, path_checker):
    assert result.status == Status.SOLVED, (result.status, result.message)
    path = result.path
    assert result.feasible
    assert tuple(path[0]) == problem.start and tuple(path[-1]) == problem.goal
    assert path_checker(problem.grid, path, problem.clearance)  # dense sampling (conftest.py)
    assert reference_path_feasible(problem.grid, path, problem.clearance)  # quadrant rules (reference.py)
    assert result.length == pytest.approx(path_length(path), abs=1e-12)


@pytest.mark.parametrize("preset", ["paper-env1", "paper-env2"])
def test_enhanced_always_solves_the_presets_and_never_beats_the_optimum(preset, path_checker):
    problem = get_preset(preset)
    exact = preset_info(preset).exact_length
    lengths = []
    for seed in SEEDS:
        r = plan(problem, "mpso", seed=seed)
        _check(r, problem, path_checker)
        assert r.length >= exact - 1e-6
        lengths.append(r.length)
    assert np.median(lengths) <= 1.03 * exact  # the quality target (speed is for the benchmark)


def test_paper_variant_paths_are_feasible_and_it_often_solves_env1(path_checker):
    problem = get_preset("paper-env1")
    exact = preset_info("paper-env1").exact_length
    solved = 0
    for seed in SEEDS:
        r = plan(problem, "mpso", variant="paper", seed=seed, params={"particles": 50})
        if r.path is None:
            assert r.status == Status.NO_PATH_FOUND and r.message
            continue
        solved += 1
        _check(r, problem, path_checker)
        assert r.length >= exact - 1e-6
    assert solved >= 15


def test_paper_error_term_heads_for_the_target(path_checker):
    # Eq. 13 as printed (x_p - x_t) would push the swarm away; read per the text, it reaches.
    problem = Problem.create(grid_of(["............", ".....#......", "............"]), (0, 1), (11, 1))
    results = [plan(problem, "mpso", variant="paper", seed=s) for s in SEEDS]
    assert sum(r.status == Status.SOLVED for r in results) >= 18
    for r in results:
        if r.path is not None:
            _check(r, problem, path_checker)


def test_enhanced_escapes_the_dead_end(path_checker):
    problem = Problem.create(CUP, (1, 5), (13, 5))
    exact = 9 + 2 * math.hypot(1.5, 3.5)  # round the cup's rim: (1,5) -> (2.5,1.5) -> (11.5,1.5) -> (13,5)
    for seed in SEEDS:
        r = plan(problem, "mpso", seed=seed)
        _check(r, problem, path_checker)
        assert exact - 1e-6 <= r.length <= 1.05 * exact
    # the paper variant may or may not get round the cup; when it gives up, it says so
    for seed in range(5):
        r = plan(problem, "mpso", variant="paper", seed=seed)
        assert r.status in (Status.SOLVED, Status.NO_PATH_FOUND)


def test_enhanced_on_the_maze_reaches_every_goal_no_longer_than_the_grid_optimum(movingai, path_checker):
    _, base, lines = movingai("maze-32-32-2-random-1.scen")
    sample = lines[:: len(lines) // 20][:20]
    within = 0
    for k, line in enumerate(sample):
        problem = base.with_endpoints(line.start, line.goal)
        r = plan(problem, "mpso", seed=k)
        _check(r, problem, path_checker)
        within += r.length <= line.optimal_length + 1e-3
    assert within >= 18  # the benchmark target is >= 95 % of all lines


def test_clearance_paths_are_feasible(path_checker):
    problem = get_preset("paper-env1", clearance=0.3)
    for seed in range(5):
        for variant in ("enhanced", "paper"):
            r = plan(problem, "mpso", variant=variant, seed=seed, params={"particles": 20})
            if variant == "enhanced" or r.path is not None:
                _check(r, problem, path_checker)


# Two-cell corridors: at clearance 0.6 no cell centre is free, yet the corridor is (0.8 wide).
SNAKE = grid_of(
    [
        "##############",
        "#............#",
        "#............#",
        "##########...#",
        "##########...#",
        "#............#",
        "#............#",
        "#...##########",
        "#...##########",
        "#............#",
        "#............#",
        "##############",
    ]
)


def test_enhanced_finds_gaps_that_hold_no_cell_centre(path_checker):
    problem = Problem.create(SNAKE, (1.5, 1.5), (11.5, 9.5), 0.6)
    assert np.isinf(distance_field(problem.geometry, problem.goal).dist).all()  # the cell field is blind here
    # hand-computed optimum: hug the dilated wall ends (x = 10.1 and x = 2.9, rows 1.9-5.1 and 5.9-9.1)
    taut = np.array([(1.5, 1.5), (10.1, 1.9), (10.1, 5.1), (2.9, 5.9), (2.9, 9.1), (11.5, 9.5)])
    exact = path_length(taut)
    for seed in range(5):
        r = plan(problem, "mpso", seed=seed)
        _check(r, problem, path_checker)
        assert exact - 1e-6 <= r.length <= 1.01 * exact


@pytest.mark.parametrize("clearance", [0.0, 0.2, 0.35])
def test_small_random_maps_against_the_reference_optimum(clearance, path_checker):
    rng = np.random.default_rng(11)
    tried = 0
    while tried < 12:
        grid = rng.random((8, 8)) < 0.3
        free = np.argwhere(~grid)
        i, j = rng.choice(len(free), 2, replace=False)
        start, goal = tuple(free[i][::-1].tolist()), tuple(free[j][::-1].tolist())
        try:
            problem = Problem.create(grid, start, goal, clearance)
        except PlanningError:
            continue
        optimum = reference_shortest_length(grid, start, goal, clearance)
        if not np.isfinite(optimum):
            continue
        tried += 1
        r = plan(problem, "mpso", seed=tried)
        _check(r, problem, path_checker)
        assert r.length >= optimum - 1e-6


def test_off_centre_endpoints():
    problem = Problem.create(CUP, (0.7, 5.2), (13.4, 4.6))
    for seed in range(5):
        r = plan(problem, "mpso", seed=seed)
        assert r.status == Status.SOLVED and tuple(r.path[0]) == (0.7, 5.2) and tuple(r.path[-1]) == (13.4, 4.6)


def test_visible_goal_is_one_segment():
    problem = Problem.create(grid_of(["....", "....", "...."]), (0, 0), (3, 2))
    r = plan(problem, "mpso", seed=1)
    assert r.path.tolist() == [[0.0, 0.0], [3.0, 2.0]]


@pytest.mark.parametrize("variant", ["enhanced", "paper"])
def test_same_seed_same_result(variant):
    problem = get_preset("paper-env1")
    a = plan(problem, "mpso", variant=variant, seed=99, params={"particles": 10})
    b = plan(problem, "mpso", variant=variant, seed=99, params={"particles": 10})
    assert a.status == b.status and a.iterations == b.iterations and a.evaluations == b.evaluations
    assert (a.path is None and b.path is None) or np.array_equal(a.path, b.path)
    assert a.best_length_history == b.best_length_history
    c = plan(problem, "mpso", variant=variant, seed=100, params={"particles": 10})
    assert c.evaluations != a.evaluations or c.path is None or not np.array_equal(c.path, a.path)


def test_statistics_are_recorded():
    r = plan(get_preset("paper-env1"), "mpso", seed=3, params={"particles": 7})
    hist = r.best_length_history
    assert r.iterations == len(r.population_sizes)
    assert set(r.population_sizes) == {7}
    assert r.evaluations == 7 * r.iterations
    assert hist[-1] == r.length
    # a swarm has a path only once it arrives; a refinement that shortens it is one more step
    refined = len(hist) == r.iterations + 1
    assert len(hist) == r.iterations or (refined and hist[-2] > r.length)
    assert all(v is None for v in hist[: r.iterations - 1])


# ------------------------------------------------------------ stopping and closed maps


def test_deadline_before_arrival_gives_no_path():
    r = plan(get_preset("paper-env1"), "mpso", seed=1, termination=Termination(timeout_s=1e-9))
    assert r.status == Status.DEADLINE_EXCEEDED and r.path is None


def test_cancel_before_the_final_pass_returns_the_gbest_path(path_checker):
    problem = get_preset("paper-env1")
    full = plan(problem, "mpso", seed=4)
    polls = {"n": 0}

    def cancel() -> bool:  # polled once per iteration, and once more before the final pass
        polls["n"] += 1
        return polls["n"] > full.iterations

    r = plan(problem, "mpso", seed=4, termination=Termination(cancel=cancel))
    assert r.status == Status.CANCELLED and r.path is not None and r.feasible
    assert path_checker(problem.grid, r.path) and r.length >= full.length - 1e-9


def test_iteration_cap_from_the_termination():
    r = plan(get_preset("paper-env2"), "mpso", seed=2, termination=Termination(max_iterations=2))
    assert r.status == Status.NO_PATH_FOUND and r.iterations == 2


@pytest.mark.parametrize("variant", ["enhanced", "paper"])
@pytest.mark.parametrize("preset", ["paper-env1-closed", "paper-env2-closed"])
def test_closed_presets(variant, preset):
    problem = get_preset(preset)
    assert plan(problem, "mpso", variant=variant, seed=0).status == Status.CLOSED_ENVIRONMENT
    for iterations in (10, 50):
        r = plan(problem, "mpso", variant=variant, seed=0, precheck=False, params={"particles": 10, "iterations": iterations})
        assert r.status == Status.NO_PATH_FOUND and r.path is None and r.error["code"] == "no_path_found"
        assert 1 <= r.iterations <= iterations


# -------------------------------------------------------------------- parameters


@pytest.mark.parametrize(
    "params",
    [
        {"particles": 0},
        {"particles": 2.5},
        {"iterations": True},
        {"w": 1.5},
        {"c1": -1},
        {"wd": 0},
        {"wt": float("inf")},
        {"r_max": 3},
        {"lookahead": 0},
        {"speed": "fast"},
        {"refine": 1},
        {"swarm": 5},
    ],
)
def test_bad_parameters_are_refused(params):
    with pytest.raises(InvalidParameter):
        plan(get_preset("paper-env1"), "mpso", params=params, seed=0)


def test_good_parameters_are_used():
    r = plan(get_preset("paper-env1"), "mpso", variant="paper", seed=0, params={"particles": 100, "speed": "particle", "wt": 0})
    assert r.population_sizes[0] == 100
    r = plan(get_preset("paper-env1"), "mpso", seed=0, params={"refine": False, "lookahead": 1})
    assert r.status == Status.SOLVED
