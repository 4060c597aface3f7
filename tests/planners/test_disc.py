"""Round robots (../shared/DESIGN.md §1b) against the independent key in ``disc_reference``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planners import Problem, plan
from planners.disc import many
from planners.disc.exact import convex_corners, shortest_disc_path, shortest_disc_paths
from planners.disc.geometry import DiscGeometry
from planners.errors import (
    GoalBlocked,
    GoalOutOfBounds,
    InvalidParameter,
    RobotDoesNotFit,
    StartBlocked,
    StartOutOfBounds,
)
from planners.formats.maps import parse_ros_map

from . import disc_reference as ref

ROS = next(
    (d / "shared" / "data" / "ros" for d in Path(__file__).resolve().parents if (d / "shared" / "data" / "ros").is_dir()),
    Path("/work/shared/data/ros"),
)  # the first shared/data/ros above this file (a worktree's or the checkout's)
POLY_SLACK = 1e-3  # the polyline may be 0.1 % longer than the optimum


def _check_result(grid: np.ndarray, r: float, res, optimum: float | None = None) -> None:
    """A returned path is feasible by both reference judges, and no shorter than the optimum."""
    assert res.ok and res.feasible
    assert ref.path_free(grid, r, res.path)
    assert ref.sampled_path_free(grid, r, res.path, step=0.02)
    if optimum is not None:
        assert res.length >= optimum - 1e-7


# ------------------------------------------------------------------ analytic cases


def test_around_one_square_is_the_hand_computed_optimum() -> None:
    # square [1.5, 2.5]^2, r = 0.5: tangent 1.5, arc atan(3/4), the offset edge 1, mirrored
    grid = np.zeros((5, 5), dtype=bool)
    grid[2, 2] = True
    p = Problem.create(grid, (0, 2), (4, 2), robot_radius=0.5)
    res = plan(p, "exact")
    expected = 4.0 + math.atan(0.75)
    assert res.optimum == pytest.approx(expected, abs=1e-9)
    assert ref.reference_disc_optimum(grid, 0.5, (0, 2), (4, 2)) == pytest.approx(expected, abs=1e-6)
    assert res.length <= expected * (1 + POLY_SLACK)
    _check_result(grid, 0.5, res, expected)
    assert len(res.arcs) == 2 and all(a[2] == 0.5 for a in res.arcs)
    assert res.to_dict()["optimum"] == pytest.approx(expected)


def test_straight_when_visible() -> None:
    grid = np.zeros((6, 6), dtype=bool)
    grid[0, 5] = True
    res = plan(Problem.create(grid, (1, 1), (4, 4), robot_radius=0.4), "exact")
    assert res.optimum == pytest.approx(3 * math.sqrt(2)) and res.length == pytest.approx(3 * math.sqrt(2))
    assert res.arcs == []


def test_pinch_corner_is_no_circle() -> None:
    grid = np.zeros((4, 4), dtype=bool)
    grid[1, 1] = grid[2, 2] = True
    centres, _ = convex_corners(grid)
    assert not any(np.allclose(c, (1.5, 1.5)) for c in centres)
    assert len(centres) == 6  # three convex corners per cell


def test_closed_by_a_narrow_gap_is_a_closed_environment() -> None:
    # a wall with a one-cell gap: a disc of radius 0.6 cannot pass, a point robot can
    grid = np.zeros((7, 7), dtype=bool)
    grid[3, :] = True
    grid[3, 3] = False
    res = plan(Problem.create(grid, (3, 0.8), (3, 5.2), robot_radius=0.6), "exact")
    assert res.status.value == "closed_environment"
    assert ref.reference_disc_optimum(grid, 0.6, (3, 0.8), (3, 5.2)) == math.inf
    ok = plan(Problem.create(grid, (3, 0.8), (3, 5.2), robot_radius=0.45), "exact")
    _check_result(grid, 0.45, ok)
    # exactly as wide as the robot: touching both sides is allowed (§1b)
    tight = plan(Problem.create(grid, (3, 0.8), (3, 5.2), robot_radius=0.5), "exact")
    assert tight.ok and tight.optimum == pytest.approx(4.4)
    _check_result(grid, 0.5, tight, 4.4)


# ------------------------------------------------------------------------ the judge


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), r=st.floats(0.05, 1.3))
def test_disc_geometry_agrees_with_the_reference(seed: int, r: float) -> None:
    rng = np.random.default_rng(seed)
    grid = rng.random((7, 8)) < 0.25
    geo = DiscGeometry(grid, r)
    pts = rng.uniform(-0.6, 7.6, size=(200, 2))
    clear = ref.point_clearance(grid, pts)
    margin = np.minimum(np.abs(clear - r), np.abs(np.concatenate([pts[:, 0] - (-0.5 + r), (7.5 - r) - pts[:, 0]]).reshape(2, -1)).min(axis=0))
    firm = margin > 1e-6
    assert (geo.points_free(pts)[firm] == ref.points_free(grid, r, pts)[firm]).all()
    p, q = pts[:100], pts[100:]
    mine = geo.segments_free(p, q)
    for k in range(100):
        a, b = p[k], q[k]
        theirs = ref.segment_free(grid, r, a, b)
        tighter = ref.segment_free(grid, r + 1e-6, a, b)
        looser = ref.segment_free(grid, r - 1e-6, a, b)
        if tighter == looser:  # not within 1e-6 of touching
            assert mine[k] == theirs, (a, b)


# -------------------------------------------------------------------- the optimum


def _free_point(grid: np.ndarray, r: float, rng: np.random.Generator) -> tuple[float, float] | None:
    h, w = grid.shape
    for _ in range(200):
        p = rng.uniform([-0.5 + r, -0.5 + r], [w - 0.5 - r, h - 0.5 - r])
        if ref.point_clearance(grid, p[None])[0] >= r + 1e-6:
            return float(p[0]), float(p[1])
    return None


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    size=st.integers(4, 7),
    density=st.floats(0.1, 0.35),
    r=st.one_of(st.floats(0.05, 1.1), st.sampled_from([0.25, 0.5, 0.75, 1.0])),  # 0.5, 1: passages exactly 2r wide
)
def test_exact_optimum_matches_the_reference(seed: int, size: int, density: float, r: float) -> None:
    rng = np.random.default_rng(seed)
    grid = rng.random((size, size + 1)) < density
    if 2 * r >= size:
        return
    s, g = _free_point(grid, r, rng), _free_point(grid, r, rng)
    if s is None or g is None:
        return
    p = Problem.create(grid, s, g, robot_radius=r)
    want = ref.reference_disc_optimum(grid, r, s, g)
    res = plan(p, "exact")
    case = (seed, size, density, r, s, g)
    if want == math.inf:
        assert res.status.value == "closed_environment", case
        return
    assert res.ok, (res.status, case)
    assert res.optimum == pytest.approx(want, abs=1e-6), case
    assert res.length <= res.optimum * (1 + POLY_SLACK) + 1e-9
    _check_result(grid, r, res, want)
    for alg in ("astar", "thetastar"):
        other = plan(p, alg)
        if other.ok:
            _check_result(grid, r, other, want)
        else:
            assert other.status.value in ("no_path_found", "closed_environment")


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])  # the reference takes ~1.5 s a case
@given(seed=st.integers(0, 2**31 - 1), size=st.integers(5, 7), r=st.sampled_from([0.3, 0.5, 0.7]))
def test_one_search_to_many_goals_finds_each_reference_optimum(seed: int, size: int, r: float) -> None:
    """The Dijkstra a matrix row may use settles every goal at the reference optimum and at the A*'s."""
    rng = np.random.default_rng(seed)
    grid = rng.random((size, size + 1)) < 0.25
    s = _free_point(grid, r, rng)
    goals = [g for g in (_free_point(grid, r, rng) for _ in range(4)) if g is not None]
    if s is None or not goals:
        return
    geo = DiscGeometry(grid, r)
    routes = shortest_disc_paths(geo, np.array(s), np.array(goals))
    assert len(routes) == len(goals)
    for g, route in zip(goals, routes, strict=True):
        want = ref.reference_disc_optimum(grid, r, s, g)
        one = shortest_disc_path(geo, np.array(s), np.array(g))
        case = (seed, size, r, s, g)
        if want == math.inf:
            assert route.path is None and one.path is None, case
            continue
        assert route.optimum == pytest.approx(want, abs=1e-6), case
        assert route.optimum == pytest.approx(one.optimum, abs=1e-9), case
        assert route.path is not None and ref.path_free(grid, r, route.path), case


def test_a_matrix_row_by_one_search_equals_its_pairs_by_a_star(monkeypatch: pytest.MonkeyPatch) -> None:
    """On a shared ROS map, rows settled by one Dijkstra (forced) give the matrix of one A* per pair;
    all-to-all (each pair searched from one end, mirrored) gives the full rows of sources x targets."""
    from planners.matrix import distance_matrix

    text = (ROS / "turtlebot3_world" / "map.yaml").read_text()
    md = parse_ros_map(text, (ROS / "turtlebot3_world" / "map.pgm").read_bytes())
    grid = np.asarray(md.grid, dtype=bool)
    geo = DiscGeometry(grid, 0.22 / float(md.resolution or 0.05))
    rng = np.random.default_rng(4)
    free = np.argwhere(~grid)
    pts = []
    while len(pts) < 9:
        c = free[rng.integers(len(free))][::-1].astype(float)
        if geo.points_free(c[None])[0]:
            pts.append(c)
    monkeypatch.setattr(many, "PROBE", 10**9)  # every pair by A*
    pairs = distance_matrix(geo, np.array(pts)).lengths
    monkeypatch.setattr(many, "PROBE", 0)  # every row by one Dijkstra
    rows = distance_matrix(geo, np.array(pts)).lengths
    assert np.isfinite(pairs).sum() > 40
    assert np.array_equal(np.isinf(rows), np.isinf(pairs))
    assert np.allclose(rows[np.isfinite(rows)], pairs[np.isfinite(pairs)], rtol=0, atol=1e-9)
    full = distance_matrix(geo, np.array(pts), np.array(pts[::-1])).lengths[:, ::-1]  # not all-to-all: every pair
    assert np.array_equal(np.isinf(full), np.isinf(rows))
    assert np.allclose(full[np.isfinite(full)], rows[np.isfinite(rows)], rtol=0, atol=1e-9)


def test_polyline_step_bounds_its_excess() -> None:
    rng = np.random.default_rng(3)
    grid = rng.random((12, 12)) < 0.2
    grid[0, 0] = grid[11, 11] = False
    geo = DiscGeometry(grid, 0.3)
    route = shortest_disc_path(geo, np.array([0.0, 0.0]), np.array([11.0, 11.0]))
    assert route.path is not None and geo.path_free(route.path)
    excess = sum(abs(sw) for *_, sw in route.visits) * 0.3 * (0.05**2 / 12) * 1.01
    from planners.geometry import path_length

    assert path_length(route.path) - route.optimum <= excess + 1e-9


# ------------------------------------------------------------------ grid planners


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), r=st.floats(0.1, 0.9))
def test_grid_planners_never_return_what_the_reference_rejects(seed: int, r: float) -> None:
    rng = np.random.default_rng(seed)
    grid = rng.random((14, 14)) < 0.2
    s, g = _free_point(grid, r, rng), _free_point(grid, r, rng)
    if s is None or g is None:
        return
    p = Problem.create(grid, s, g, robot_radius=r)
    opt = plan(p, "exact")
    for alg in ("astar", "thetastar"):
        res = plan(p, alg)
        assert res.status.value != "infeasible_path"
        if res.ok:
            _check_result(grid, r, res, opt.optimum)
    # integer endpoints (cell centres) take the graph's own nodes
    cells = np.argwhere(~grid)
    a, b = cells[rng.integers(len(cells), size=2)]
    try:
        p2 = Problem.create(grid, (float(a[1]), float(a[0])), (float(b[1]), float(b[0])), robot_radius=r)
    except (StartBlocked, GoalBlocked, StartOutOfBounds, GoalOutOfBounds):
        return
    for alg in ("astar", "thetastar"):
        res = plan(p2, alg)
        assert res.status.value != "infeasible_path"
        if res.ok:
            _check_result(grid, r, res)


def test_thetastar_is_never_longer_than_astar() -> None:
    rng = np.random.default_rng(11)
    grid = rng.random((30, 30)) < 0.2
    grid[0, 0] = grid[29, 29] = False
    p = Problem.create(grid, (0.3, 0.3), (28.7, 28.7), robot_radius=0.3)
    a, t, e = plan(p, "astar"), plan(p, "thetastar"), plan(p, "exact")
    if a.ok:
        assert t.ok and t.length <= a.length + 1e-9 and t.length >= e.optimum - 1e-9
        _check_result(grid, 0.3, t, e.optimum)


# ------------------------------------------------------------------ validation


def test_problem_codes() -> None:
    grid = np.zeros((6, 6), dtype=bool)
    grid[2, 2] = True
    with pytest.raises(InvalidParameter) as neg:
        Problem.create(grid, (0, 0), (5, 5), robot_radius=-0.1)
    assert neg.value.code == "invalid_parameter"
    with pytest.raises(InvalidParameter) as both:
        Problem.create(grid, (1, 1), (5, 5), clearance=0.2, robot_radius=0.3)
    assert both.value.code == "invalid_parameter"
    with pytest.raises(RobotDoesNotFit) as big:
        Problem.create(grid, (3, 3), (3, 3), robot_radius=3.5)
    assert big.value.code == "robot_does_not_fit"
    walls = np.ones((5, 5), dtype=bool)
    walls[1:4, 1:4] = False  # a 3 x 3 room: radius 1.6 fits nowhere
    with pytest.raises(RobotDoesNotFit):
        Problem.create(walls, (2, 2), (2, 2), robot_radius=1.6)
    assert Problem.create(walls, (2, 2), (2, 2), robot_radius=1.5).is_disc  # touching all four walls
    with pytest.raises(StartBlocked):
        Problem.create(grid, (2, 3.2), (4.5, 4.5), robot_radius=0.8)  # 0.7 from the square
    assert Problem.create(grid, (2, 3.3), (4.5, 4.5), robot_radius=0.8).robot_radius == 0.8  # 0.8: touching
    assert Problem.create(grid, (3.1, 3.1), (4.5, 4.5), robot_radius=0.6 * math.sqrt(2) - 1e-12).is_disc


def test_mga_and_mpso_refuse_a_disc() -> None:
    p = Problem.create(np.zeros((5, 5), dtype=bool), (1, 1), (3, 3), robot_radius=0.3)
    for alg in ("mga", "mpso"):
        with pytest.raises(InvalidParameter) as exc:
            plan(p, alg, seed=1)
        assert exc.value.code == "invalid_parameter"
        assert exc.value.details["parameter"] == "robot_radius"


def test_with_endpoints_keeps_the_radius() -> None:
    p = Problem.create(np.zeros((6, 6), dtype=bool), (1, 1), (3, 3), robot_radius=0.4)
    q = p.with_endpoints((2, 2), (4, 4))
    assert q.robot_radius == 0.4 and q.geometry is p.geometry


# --------------------------------------------------------------- ROS maps


def _ros(name: str) -> tuple[np.ndarray, float]:
    folder = ROS / name
    yaml_path = next(folder.glob("*.yaml"))
    image = next(p for p in folder.iterdir() if p.suffix in (".pgm", ".png"))
    data = parse_ros_map(yaml_path.read_text(), image.read_bytes())
    return data.grid, float(data.resolution)


def _near_free_cells(grid: np.ndarray, r: float, rng: np.random.Generator, n: int) -> np.ndarray:
    """Random points in random free cells (anywhere in them), inside the bounds shrunk by r."""
    h, w = grid.shape
    cells = np.argwhere(~grid)[:, ::-1].astype(float)
    pts = cells[rng.integers(len(cells), size=n)] + rng.uniform(-0.5, 0.5, size=(n, 2))
    ok = (pts[:, 0] >= -0.5 + r) & (pts[:, 0] <= w - 0.5 - r) & (pts[:, 1] >= -0.5 + r) & (pts[:, 1] <= h - 0.5 - r)
    return pts[ok]


@pytest.mark.parametrize("name", ["turtlebot3_world", "nav2_depot"])
def test_free_poses_on_a_ros_map_are_never_refused(name: str) -> None:
    grid, res = _ros(name)
    r = 0.22 / res
    rng = np.random.default_rng(5)
    pts = _near_free_cells(grid, r, rng, 4000)
    clear = ref.point_clearance(grid, pts)
    free = pts[clear >= r][:150]
    near = pts[(clear >= r) & (clear <= r + 0.1)][:50]  # poses close to touching
    blocked = pts[(clear < r - 1e-6) & (clear > 0)][:50]
    assert len(free) >= 100 and len(near) >= 10 and len(blocked) >= 10
    goal = tuple(free[0])
    for p in np.concatenate([free, near]):
        Problem.create(grid, tuple(p), goal, robot_radius=r)  # never raises
    for p in blocked:
        with pytest.raises(StartBlocked):
            Problem.create(grid, tuple(p), goal, robot_radius=r)


def test_exact_on_a_ros_map_is_feasible_and_close() -> None:
    grid, res = _ros("turtlebot3_world")
    r = 0.22 / res
    rng = np.random.default_rng(2)
    pts = _near_free_cells(grid, r, rng, 300)
    free = pts[ref.point_clearance(grid, pts) >= r + 1e-6]
    done = 0
    for k in range(0, 12, 2):
        p = Problem.create(grid, tuple(free[k]), tuple(free[k + 1]), robot_radius=r)
        out = plan(p, "exact")
        if not out.ok:
            assert out.status.value == "closed_environment"
            continue
        done += 1
        assert out.length <= out.optimum * (1 + POLY_SLACK) + 1e-9
        assert ref.path_free(grid, r, out.path)
        th = plan(p, "thetastar")
        if th.ok:
            assert ref.path_free(grid, r, th.path) and th.length >= out.optimum - 1e-7
    assert done >= 2


def test_costs_on_a_disc_are_never_worse_than_astars() -> None:
    from planners.costs import Costs, inflation_layer

    rng = np.random.default_rng(4)
    grid = rng.random((20, 20)) < 0.15
    grid[0, 0] = grid[19, 19] = False
    costs = Costs(inflation_layer(grid, robot_radius=0.3, inflation_radius=3.0, cost_scaling_factor=1.0), 2.0)
    p = Problem.create(grid, (0.2, 0.2), (18.8, 18.8), robot_radius=0.3)
    a, t = plan(p, "astar", costs=costs), plan(p, "thetastar", costs=costs)
    if a.ok:
        assert t.ok and t.cost <= a.cost + 1e-9
        _check_result(grid, 0.3, t)


def test_compiled_bitangent_candidates_match_numpy() -> None:
    from planners.disc.exact import prepared

    rng = np.random.default_rng(8)
    grid = rng.random((25, 25)) < 0.2
    for r in (0.3, 0.5, 1.2):
        prep = prepared(DiscGeometry(grid, r))
        for i in range(0, prep.n, max(1, prep.n // 15)):
            for sigma in (1, -1):
                a = prep.candidates(i, sigma)
                b = prep.candidates_numpy(i, sigma)
                order_a = np.lexsort((a[1], a[0]))
                order_b = np.lexsort((b[1], b[0]))
                assert len(a[0]) == len(b[0])
                for x, y in zip(a, b, strict=True):
                    np.testing.assert_allclose(x[order_a], y[order_b], atol=1e-9)


@pytest.mark.parametrize("seed", range(12))
def test_the_nearest_point_a_disc_fits_is_never_beaten_by_a_sampled_free_point(seed: int) -> None:
    """nearest_free_disc against a dense sample judged by the independent reference (distances to every square)."""
    from planners.disc.tolerance import nearest_free_disc

    rng = np.random.default_rng(seed)
    grid = rng.random((10, 12)) < 0.25
    r = float(rng.uniform(0.2, 1.0))
    q = (float(rng.uniform(0, 11)), float(rng.uniform(0, 9)))
    found = nearest_free_disc(DiscGeometry(grid, r), q, max_distance=3.0)
    xs, ys = np.meshgrid(np.linspace(q[0] - 3, q[0] + 3, 241), np.linspace(q[1] - 3, q[1] + 3, 241))
    samples = np.column_stack([xs.ravel(), ys.ravel()])
    d = np.hypot(samples[:, 0] - q[0], samples[:, 1] - q[1])
    free = ref.points_free(grid, r, samples) & (d <= 3.0)
    if found is None:
        assert not free.any()
        return
    assert bool(ref.points_free(grid, r, [found.point])[0]) and found.distance <= 3.0 + 1e-9
    assert not free.any() or d[free].min() >= found.distance - 1e-9
    assert not free.any() or d[free].min() <= found.distance + 3 * 6 / 240  # and the sample comes close to it
