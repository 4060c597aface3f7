"""Theta*: never longer than the 8-connected optimum, always feasible, exact line of sight."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners import Problem, Status, plan
from planners.errors import GoalBlocked, GoalOutOfBounds, StartBlocked, StartOutOfBounds
from planners.geometry import TOL, Geometry
from planners.grid.thetastar import LineOfSight, los_d0
from tests.planners.reference import reference_path_feasible, reference_shortest_length

SMALL_SCENS = ("random-32-32-20-random-1.scen", "maze-32-32-2-random-1.scen", "arena.map.scen")
SQ2 = math.sqrt(2)


def grid_of(rows: list[str]) -> np.ndarray:
    """Rows as strings, row 0 first ('#' blocked)."""
    return np.array([[c == "#" for c in r] for r in rows])


# ------------------------------------------------- the independent checker itself


def test_independent_checker_knows_the_rules(path_checker):
    pinch = grid_of([".#", "#."])
    assert not path_checker(pinch, np.array([[0.0, 0.0], [1.0, 1.0]]))  # squeezes through a pinch point
    touch = grid_of([".#", ".."])
    assert path_checker(touch, np.array([[0.0, 0.0], [1.0, 1.0]]))  # touches one corner: allowed
    wall = grid_of(["...", "##.", "..."])
    assert not path_checker(wall, np.array([[0.5, 0.6], [0.5, 1.4]]))  # along the shared edge of two blocked cells
    assert path_checker(wall, np.array([[-0.5, 0.5], [2.0, 0.5]]))  # along a face
    assert not path_checker(wall, np.array([[0.0, 0.0], [0.2, 2.0]]))  # through a blocked cell
    assert not path_checker(np.zeros((2, 2), bool), np.array([[0.0, 0.0], [-0.6, 0.0]]))  # off the map
    # dilated: d = 0.3 keeps 0.8 from the blocked centre, and 0.2 inside the map edge
    one = grid_of(["...", ".#.", "..."])
    assert path_checker(one, np.array([[0.0, 0.0], [2.0, 0.0]]), 0.3)
    assert not path_checker(one, np.array([[0.0, 0.3], [2.0, 0.3]]), 0.3)
    assert not path_checker(one, np.array([[-0.25, 0.0], [0.0, 0.0]]), 0.3)


# ------------------------------------------------------------- line of sight


def random_grid(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    return rng.random((h, w)) < rng.uniform(0.05, 0.45)


def test_integer_walk_agrees_with_the_geometry_on_random_segments():
    rng = np.random.default_rng(1)
    checked = blocked = 0
    for _ in range(40):
        h, w = rng.integers(4, 40, 2)
        grid = random_grid(rng, int(h), int(w))
        free = np.argwhere(~grid)[:, ::-1]
        if len(free) < 2:
            continue
        p0 = free[rng.integers(0, len(free), 300)]
        p, q = p0, free[rng.integers(0, len(free), 300)]
        # plus segments through grid corners: slopes 1, 1/3 and 3
        k = rng.integers(1, 6, 300)
        for (sx, sy) in ((1, 1), (3, 1), (1, 3), (-1, 1), (3, -1)):
            q2 = p0 + np.column_stack([sx * k, sy * k])
            ok = (q2[:, 0] >= 0) & (q2[:, 0] < w) & (q2[:, 1] >= 0) & (q2[:, 1] < h)
            ok[ok] &= ~grid[q2[ok, 1], q2[ok, 0]]
            p, q = np.vstack([p, p0[ok]]), np.vstack([q, q2[ok]])
        want = Geometry(grid).segments_free(p.astype(float), q.astype(float))
        u8 = grid.astype(np.uint8)
        got = np.array([los_d0(int(a[0]), int(a[1]), int(b[0]), int(b[1]), u8) for a, b in zip(p, q)])
        assert np.array_equal(got, want)
        checked += len(p)
        blocked += int((~want).sum())
    assert checked > 10000 and 0.1 < blocked / checked < 0.9


def special_points(rng: np.random.Generator, geo: Geometry, m: int) -> np.ndarray:
    """Points on obstacle lines and crossings (corners), at centres, and anywhere."""
    x0, x1, y0, y1 = geo.bounds
    xs = rng.choice(geo.xs, m)
    ys = rng.choice(geo.ys, m)
    cx = rng.integers(0, geo.grid.shape[1], m).astype(float)
    cy = rng.integers(0, geo.grid.shape[0], m).astype(float)
    ux, uy = rng.uniform(x0 - 0.2, x1 + 0.2, m), rng.uniform(y0 - 0.2, y1 + 0.2, m)
    kind = rng.integers(0, 4, (m, 2))
    px = np.choose(kind[:, 0], [xs, cx, ux, xs + rng.choice([-1, 1], m) * TOL / 2])
    py = np.choose(kind[:, 1], [ys, cy, uy, ys])
    return np.column_stack([px, py])


@pytest.mark.parametrize("d", [0.0, 0.25, 0.3, 0.5, 1.0])
def test_numba_port_agrees_with_the_geometry_on_random_segments(d):
    rng = np.random.default_rng(int(d * 100) + 2)
    checked = 0
    for _ in range(25):
        h, w = rng.integers(4, 16, 2)
        grid = random_grid(rng, int(h), int(w))
        if 2 * d >= min(h, w):
            continue
        geo = Geometry(grid, d)
        los = LineOfSight.of(geo)
        p, q = special_points(rng, geo, 400), special_points(rng, geo, 400)
        # half of them axis-parallel, to run along edges
        flat = rng.random(400) < 0.25
        q[flat, 1] = p[flat, 1]
        steep = rng.random(400) < 0.25
        q[steep, 0] = p[steep, 0]
        want = geo.segments_free(p, q)
        got = np.array([los.segment(tuple(a), tuple(b)) for a, b in zip(p, q)])
        assert np.array_equal(got, want), (d, p[got != want][:3], q[got != want][:3])
        checked += len(p)
    assert checked >= 8000


# ---------------------------------------------------------------- answer key


@pytest.mark.parametrize("scen", SMALL_SCENS)
def test_never_longer_than_the_scen_optimum_on_any_line(scen, movingai, path_checker):
    grid, base, lines = movingai(scen)
    shorter = 0
    for ln in lines:
        r = plan(base.with_endpoints(ln.start, ln.goal), "thetastar", seed=0)
        assert r.status == Status.SOLVED, ln
        assert r.length <= ln.optimal_length + 1e-3, ln
        assert r.length >= math.dist(ln.start, ln.goal) - 1e-9
        assert tuple(r.path[0]) == ln.start and tuple(r.path[-1]) == ln.goal
        assert path_checker(grid, r.path, step=1e-2), ln
        shorter += r.length < ln.optimal_length - 1e-3
    assert shorter > len(lines) * 0.7  # any-angle: most paths are strictly shorter


def test_never_longer_on_a_sample_of_the_rooms_scen(movingai, path_checker):
    grid, base, lines = movingai("8room_000.map.scen")
    for ln in lines[7::48]:  # 41 of 1940, spread over the buckets
        r = plan(base.with_endpoints(ln.start, ln.goal), "thetastar", seed=0)
        assert r.status == Status.SOLVED and r.length <= ln.optimal_length + 1e-3, ln
        assert path_checker(grid, r.path, step=0.05), ln


# ---------------------------------------------------------------- hand grids


def test_touching_a_corner_is_allowed_where_astar_may_not_cut_it():
    p = Problem.create(grid_of([".#", ".."]), (0, 0), (1, 1))
    assert plan(p, "thetastar", seed=0).length == pytest.approx(SQ2)
    assert plan(p, "astar", seed=0).length == pytest.approx(2.0)


def test_open_map_gives_the_straight_line():
    r = plan(Problem.create(np.zeros((10, 10), bool), (0, 0), (9, 4)), "thetastar", seed=0)
    assert r.path.tolist() == [[0, 0], [9, 4]] and r.length == pytest.approx(math.sqrt(97))


def test_pinch_point_and_walled_goal_give_no_path():
    p = Problem.create(grid_of([".#", "#."]), (0, 0), (1, 1))
    assert plan(p, "thetastar", seed=0, precheck=False).status == Status.NO_PATH_FOUND
    p = Problem.create(grid_of([".....", "..###", "..#.#", "..###"]), (0, 0), (3, 2))
    assert plan(p, "thetastar", seed=0, precheck=False).status == Status.NO_PATH_FOUND


def test_wall_detour_between_the_exact_optimum_and_astar(path_checker):
    grid = grid_of([".....", ".###.", "....."])
    r = plan(Problem.create(grid, (0, 1), (4, 1)), "thetastar", seed=0)
    # exact: (0,1) -> (0.5,0.5) -> (3.5,0.5) -> (4,1) = 3 + sqrt(2); A*: 6
    assert 3 + SQ2 - 1e-9 <= r.length <= 6.0
    assert path_checker(grid, r.path)


def test_clearance_wide_gap(path_checker):
    g = np.zeros((9, 7), bool)
    g[[0, 2, 3, 4, 8], 3] = True  # gaps at y = 1 (narrow) and y = 5..7 (wide)
    r = plan(Problem.create(g, (1, 1), (5, 1), 0.6), "thetastar", seed=0)
    # exact: around the dilated corners (1.9, 5.1) and (4.1, 5.1); A*: 14
    exact = 2 * math.hypot(0.9, 4.1) + 2.2
    assert exact - 1e-9 <= r.length <= 14.0
    assert path_checker(g, r.path, 0.6)


def test_non_centre_endpoints():
    r = plan(Problem.create(np.zeros((1, 5), bool), (0.4, 0), (3.6, 0)), "thetastar", seed=0)
    assert r.length == pytest.approx(3.2)
    g = np.ones((4, 10), bool)
    g[1:3, :] = False  # 0.8 wide at d = 0.6: no valid centre, the straight segment is used
    r = plan(Problem.create(g, (1, 1.5), (8, 1.5), 0.6), "thetastar", seed=0)
    assert r.status == Status.SOLVED and r.length == pytest.approx(7.0)


@pytest.mark.parametrize("d", [0.0, 0.3])
def test_never_longer_than_astar_on_random_problems(d, path_checker):
    rng = np.random.default_rng(17)
    compared = 0
    for _ in range(30):
        grid = rng.random((16, 20)) < 0.2
        free = np.argwhere(~grid)
        (sy, sx), (gy, gx) = free[rng.choice(len(free), 2, replace=False)]
        start = (sx + rng.uniform(-0.4, 0.4), float(sy)) if rng.random() < 0.5 else (float(sx), float(sy))
        goal = (float(gx), gy + rng.uniform(-0.4, 0.4)) if rng.random() < 0.5 else (float(gx), float(gy))
        if not Geometry(grid, d).points_free([start, goal]).all():  # inside the dilated obstacles
            continue
        p = Problem.create(grid, start, goal, d)
        a = plan(p, "astar", seed=0)
        t = plan(p, "thetastar", seed=0)
        assert t.status == a.status
        if a.status == Status.SOLVED:
            assert t.length <= a.length + 1e-9
            assert path_checker(grid, t.path, d)
            compared += 1
    assert compared >= 10


def test_same_seed_same_result():
    rng = np.random.default_rng(23)
    grid = rng.random((40, 40)) < 0.25
    grid[:3, :3] = grid[-3:, -3:] = False
    p = Problem.create(grid, (0, 0), (39, 39))
    runs = [plan(p, "thetastar", seed=s) for s in (4, 4, 9)]
    assert all(r.status == Status.SOLVED for r in runs)
    assert all(np.array_equal(r.path, runs[0].path) for r in runs)


@pytest.mark.parametrize(("d", "seed"), [(0.0, 70), (0.3, 71), (1.0, 72)])
def test_taut_pass_reaches_the_reference_optimum_on_small_random_maps(d, seed):
    """Theta* bends at cell centres and its grid graph is stricter than the free space (a diagonal
    move may not touch a blocked corner); its final taut pass brings the path to the independent
    any-angle optimum (``reference.py``): 40 of 40 at each clearance when written. Without the
    pass, on these maps: 20, 9 and 36 of 40 at the optimum, worst 1.44x, 1.21x and 1.31x."""
    rng = np.random.default_rng(seed)
    ratios = []
    while len(ratios) < 40:
        grid = rng.random((10, 10)) < 0.25
        free = np.argwhere(~grid)[:, ::-1]
        a, b = (tuple(int(v) for v in c) for c in free[rng.choice(len(free), 2, replace=False)])
        try:
            p = Problem.create(grid, a, b, d)
        except (StartBlocked, GoalBlocked, StartOutOfBounds, GoalOutOfBounds):  # an endpoint the clearance rules out
            continue
        r = plan(p, "thetastar")
        if r.status != Status.SOLVED:
            continue
        assert reference_path_feasible(grid, r.path, d)
        ratios.append(r.length / reference_shortest_length(grid, a, b, d))
    ratios = np.array(ratios)
    assert ratios.min() >= 1 - 1e-9
    assert (ratios <= 1 + 1e-6).sum() >= 36 and ratios.max() <= 1.05
