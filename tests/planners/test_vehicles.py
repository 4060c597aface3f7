"""planners.vehicles: Dubins / Reeds–Shepp curves and Hybrid-A* (issue 26, DESIGN §1d).

Every planned path is checked by tests/planners/vehicles_reference.py, written apart
from the library (dense samples, exact point-to-square distances).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from planners import Problem, plan
from planners.errors import GoalBlocked, GoalOutOfBounds, InvalidParameter, StartBlocked
from planners.vehicles import curves as cv
from planners.vehicles import plan_vehicle
from planners.vehicles.check import check_path
from planners.vehicles.footprint import CollisionMap, make_footprint
from tests.planners.vehicles_reference import reference_problems

ROS = Path(__file__).resolve().parents[2] / ".." / ".." / "shared" / "data" / "ros"
ROS_DIRS = [Path("/work/shared/data/ros"), ROS]

# ------------------------------------------------------------------------------ curves


def _random_poses(rng: np.random.Generator, n: int) -> list[tuple[tuple[float, float, float], tuple[float, float, float], float]]:
    out = []
    for _ in range(n):
        q0 = (float(rng.uniform(-8, 8)), float(rng.uniform(-8, 8)), float(rng.uniform(-math.pi, math.pi)))
        q1 = (float(rng.uniform(-8, 8)), float(rng.uniform(-8, 8)), float(rng.uniform(-math.pi, math.pi)))
        out.append((q0, q1, float(rng.uniform(0.5, 4.0))))
    return out


def _curvature_ok(poses: np.ndarray, radius: float) -> bool:
    ds = np.hypot(np.diff(poses[:, 0]), np.diff(poses[:, 1]))
    dth = np.abs(np.arctan2(np.sin(np.diff(poses[:, 2])), np.cos(np.diff(poses[:, 2]))))
    return bool(np.all(dth <= ds / radius + 1e-6))


@pytest.mark.parametrize("model", ["dubins", "reeds_shepp"])
def test_curves_reach_the_goal_within_the_turning_radius(model):
    for q0, q1, radius in _random_poses(np.random.default_rng(1), 400):
        c = cv.curve(model, q0, q1, radius)
        poses, rev = cv.sample(c)
        assert np.hypot(poses[-1, 0] - q1[0], poses[-1, 1] - q1[1]) < 1e-6, c.word
        assert abs(cv.wrap(poses[-1, 2] - q1[2])) < 1e-6, c.word
        assert _curvature_ok(poses, radius), c.word
        assert np.hypot(np.diff(poses[:, 0]), np.diff(poses[:, 1])).max() <= cv.safe_step(radius) + 1e-9
        assert c.length >= math.hypot(q1[0] - q0[0], q1[1] - q0[1]) - 1e-9
        if model == "dubins":
            assert not rev.any()
        # the polyline through the samples is about as long as the curve
        assert _polyline(poses) <= c.length + 1e-9
        assert _polyline(poses) >= c.length * (1 - 1e-3) - 1e-9


def _polyline(p: np.ndarray) -> float:
    return float(np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1])).sum())


def test_reeds_shepp_is_never_longer_than_dubins_and_dubins_never_shorter_than_euclid():
    for q0, q1, radius in _random_poses(np.random.default_rng(2), 1000):
        d = cv.dubins(q0, q1, radius).length
        rs = cv.reeds_shepp(q0, q1, radius).length
        assert rs <= d + 1e-9
        assert d >= math.hypot(q1[0] - q0[0], q1[1] - q0[1]) - 1e-9
        assert cv.dubins_length(*q0, *q1, radius) == pytest.approx(d)
        assert cv.reeds_shepp_length(*q0, *q1, radius) == pytest.approx(rs)


def test_curves_are_no_longer_than_random_feasible_words():
    """Brute force: any random word of arcs and straights ending at q1 bounds the optimum from above."""
    rng = np.random.default_rng(3)
    for _ in range(3000):
        radius = float(rng.uniform(0.5, 3.0))
        q0 = (float(rng.uniform(-3, 3)), float(rng.uniform(-3, 3)), float(rng.uniform(-math.pi, math.pi)))
        forward = bool(rng.random() < 0.5)
        nseg = int(rng.integers(1, 6))
        x, y, th = q0
        total = 0.0
        for _ in range(nseg):
            ty = int(rng.integers(0, 3))
            s = float(rng.uniform(0.0, 6.0)) * (1 if forward or rng.random() < 0.5 else -1)
            x, y, th = cv.advance(x, y, th, ty, s, radius)
            total += abs(s)
        q1 = (x, y, float(cv.wrap(th)))
        assert cv.reeds_shepp(q0, q1, radius).length <= total + 1e-7
        if forward:
            assert cv.dubins(q0, q1, radius).length <= total + 1e-7


def test_known_curves():
    assert cv.dubins((0, 0, 0), (5, 0, 0), 1).length == pytest.approx(5)
    assert cv.reeds_shepp((0, 0, 0), (-5, 0, 0), 1).length == pytest.approx(5)
    assert cv.reeds_shepp((0, 0, 0), (-5, 0, 0), 1).word == "S-"
    # a half circle to the left
    assert cv.dubins((0, 0, 0), (0, 2, math.pi), 1).length == pytest.approx(math.pi)
    # straight behind: Dubins must loop, longer than the reverse
    assert cv.dubins((0, 0, 0), (-5, 0, 0), 1).length > 5 + 2


# ------------------------------------------------------------------------- planning helpers


def _plan_and_check(grid, start, goal, *, model, radius, robot_radius=None, footprint=None, **kw):  # type: ignore[no-untyped-def]
    res = plan_vehicle(grid, start, goal, model=model, min_turning_radius=radius, robot_radius=robot_radius, footprint=footprint, **kw)
    if res.found:
        assert res.poses is not None and res.reverse is not None
        bad = reference_problems(
            grid, res.poses, res.reverse, model=model, radius=radius, start=start, goal=goal,
            robot_radius=robot_radius, footprint=footprint, yaw_tolerance=kw.get("goal_yaw_tolerance", 0.0),
        )
        assert bad == [], bad[:3]
        assert res.length == pytest.approx(_polyline(res.poses))
    return res


def _free_pose(rng, grid, r, margin=0.0):  # type: ignore[no-untyped-def]
    cm = CollisionMap.build(np.asarray(grid, bool))
    h, w = cm.blocked.shape
    while True:
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        if cm.dist[y, x] - 0.71 >= r + margin and r + margin <= x + 0.5 <= w - 0.5 - r - margin and r + margin <= y + 0.5 <= h - 0.5 - r - margin:
            return (float(x), float(y), float(rng.uniform(-math.pi, math.pi)))


def _random_map(seed: int, w: int = 36, h: int = 30, density: float = 0.08) -> np.ndarray:
    rng = np.random.default_rng(seed)
    g = rng.random((h, w)) < density
    # a few blocks so that some detours are forced
    for _ in range(3):
        x, y = int(rng.integers(0, w - 6)), int(rng.integers(0, h - 6))
        g[y : y + int(rng.integers(2, 6)), x : x + int(rng.integers(2, 6))] = True
    return g


# ------------------------------------------------------------------------------ planning


@pytest.mark.parametrize("model", ["dubins", "reeds_shepp"])
def test_random_maps_paths_pass_the_independent_checker(model):
    found = 0
    for seed in range(8):
        grid = _random_map(seed)
        rng = np.random.default_rng(100 + seed)
        start = _free_pose(rng, grid, 0.6)
        goal = _free_pose(rng, grid, 0.6)
        res = _plan_and_check(grid, start, goal, model=model, radius=2.5, robot_radius=0.6, deadline_s=5.0)
        found += res.found
        if res.found:
            lower = math.hypot(goal[0] - start[0], goal[1] - start[1])
            assert res.length >= lower - 1e-9
    assert found >= 4


def _ros_crop() -> np.ndarray | None:
    from planners.formats.maps import parse_ros_map

    for d in ROS_DIRS:
        y = d / "nav2_depot" / "depot.yaml"
        if y.is_file():
            md = parse_ros_map(y.read_text(), (d / "nav2_depot" / "depot.pgm").read_bytes())
            return np.asarray(md.grid[60:220, 100:300])
    return None


@pytest.mark.parametrize("model", ["dubins", "reeds_shepp"])
def test_ros_depot_crop_paths_pass_the_independent_checker(model):
    grid = _ros_crop()
    if grid is None:
        pytest.skip("no shared ROS maps")
    rng = np.random.default_rng(7)
    found = 0
    for _ in range(4):
        start = _free_pose(rng, grid, 4.0, 2.0)
        goal = _free_pose(rng, grid, 4.0, 2.0)
        res = _plan_and_check(grid, start, goal, model=model, radius=8.0, robot_radius=4.0, deadline_s=5.0)
        found += res.found
    assert found >= 2


def _aisle() -> tuple[np.ndarray, tuple[float, float, float]]:
    """A hall with a dead-end aisle 5 cells wide going up from its top wall."""
    g = np.zeros((50, 60), bool)
    g[:22, :] = True
    g[:22, 28:33] = False  # the aisle: x 28..32, y 3..21
    g[:3, :] = True  # its end wall
    end_facing_wall = (30.0, 6.0, -math.pi / 2)  # at the end of the aisle, nose to the wall (y decreases)
    return g, end_facing_wall


def test_reeds_shepp_backs_out_of_a_dead_end_that_dubins_cannot_leave():
    grid, parked = _aisle()
    goal = (45.0, 38.0, 0.0)
    dub = _plan_and_check(grid, parked, goal, model="dubins", radius=6.0, robot_radius=1.5, deadline_s=10.0)
    assert not dub.found
    assert dub.stopped in (None, "deadline_exceeded")
    rs = _plan_and_check(grid, parked, goal, model="reeds_shepp", radius=6.0, robot_radius=1.5, deadline_s=10.0)
    assert rs.found and rs.reverse is not None and rs.reverse.any()


def test_reeds_shepp_parks_nose_out_at_the_end_of_an_aisle():
    grid, parked = _aisle()
    nose_out = (parked[0], parked[1], math.pi / 2)
    start = (10.0, 38.0, 0.0)
    dub = _plan_and_check(grid, start, nose_out, model="dubins", radius=6.0, robot_radius=1.5, deadline_s=10.0)
    assert not dub.found
    rs = _plan_and_check(grid, start, nose_out, model="reeds_shepp", radius=6.0, robot_radius=1.5, deadline_s=10.0)
    assert rs.found and rs.reverse is not None and rs.reverse.any()


@pytest.mark.parametrize("model", ["dubins", "reeds_shepp"])
def test_kinematic_length_is_at_least_the_round_robot_optimum_bound(model):
    """Blocked squares dilated by r/sqrt(2) lie inside their Euclidean r-dilation, so the exact
    planner at clearance r/sqrt(2) is a lower bound for any path of a disc of radius r."""
    r = 1.0
    for seed in range(4):
        grid = _random_map(seed + 20, 40, 32, 0.05)
        rng = np.random.default_rng(seed)
        start = _free_pose(rng, grid, r, 0.5)
        goal = _free_pose(rng, grid, r, 0.5)
        res = _plan_and_check(grid, start, goal, model=model, radius=3.0, robot_radius=r, deadline_s=5.0)
        if not res.found:
            continue
        ex = plan(Problem.create(grid, start[:2], goal[:2], clearance=r / math.sqrt(2)), "exact")
        assert ex.path is not None
        assert res.length >= ex.length - 1e-6


def test_goal_without_yaw_and_with_a_tolerance():
    grid = np.zeros((30, 40), bool)
    grid[10:20, 20] = True
    res = _plan_and_check(grid, (5.0, 15.0, 0.0), (32.0, 15.0), model="dubins", radius=3.0, robot_radius=1.0)
    assert res.found
    tol = 0.3
    res = _plan_and_check(grid, (5.0, 15.0, 0.0), (32.0, 15.0, 1.2), model="dubins", radius=3.0, robot_radius=1.0, goal_yaw_tolerance=tol)
    assert res.found and res.poses is not None
    assert abs(cv.wrap(res.poses[-1, 2] - 1.2)) <= tol + 1e-6


@pytest.mark.parametrize("model", ["dubins", "reeds_shepp"])
def test_polygon_footprint(model):
    grid = np.zeros((40, 50), bool)
    grid[0:25, 24:27] = True
    grid[30:40, 12:14] = True
    rect = [[1.6, 0.8], [-0.6, 0.8], [-0.6, -0.8], [1.6, -0.8]]
    res = _plan_and_check(grid, (6.0, 8.0, 0.0), (40.0, 8.0, math.pi / 2), model=model, radius=3.0, footprint=rect, deadline_s=5.0)
    assert res.found


def test_a_tiny_deadline_returns_no_path_stopped():
    grid, parked = _aisle()
    big = np.zeros((300, 300), bool)
    big[: grid.shape[0], : grid.shape[1]] = grid
    res = plan_vehicle(big, parked, (250.0, 250.0, 0.0), model="reeds_shepp", min_turning_radius=6.0, robot_radius=1.5, deadline_s=1e-4)
    assert not res.found and res.stopped == "deadline_exceeded" and res.poses is None


def test_errors_have_their_codes():
    grid = np.zeros((20, 20), bool)
    grid[10, 10] = True
    kw = {"model": "dubins", "min_turning_radius": 2.0, "robot_radius": 1.0}
    with pytest.raises(StartBlocked):
        plan_vehicle(grid, (10.0, 9.5, 0.0), (3.0, 3.0, 0.0), **kw)
    with pytest.raises(GoalBlocked):
        plan_vehicle(grid, (3.0, 3.0, 0.0), (10.5, 11.0, 0.0), **kw)
    with pytest.raises(StartBlocked):  # the disc leaves the map
        plan_vehicle(grid, (0.2, 3.0, 0.0), (3.0, 3.0, 0.0), **kw)
    with pytest.raises(GoalOutOfBounds):
        plan_vehicle(grid, (3.0, 3.0, 0.0), (30.0, 3.0, 0.0), **kw)
    with pytest.raises(InvalidParameter):
        plan_vehicle(grid, (3.0, 3.0, 0.0), (6.0, 3.0, 0.0), model="bicycle", min_turning_radius=2.0, robot_radius=1.0)
    with pytest.raises(InvalidParameter):
        plan_vehicle(grid, (3.0, 3.0, 0.0), (6.0, 3.0, 0.0), model="dubins", min_turning_radius=0.0, robot_radius=1.0)
    with pytest.raises(InvalidParameter):
        plan_vehicle(grid, (3.0, 3.0, 0.0), (6.0, 3.0, 0.0), model="dubins", min_turning_radius=2.0)
    with pytest.raises(InvalidParameter):
        plan_vehicle(grid, (3.0, 3.0), (6.0, 3.0, 0.0), **kw)
    assert StartBlocked.code == "start_blocked" and GoalBlocked.code == "goal_blocked"


def test_the_library_check_rejects_bad_paths():
    grid = np.zeros((20, 20), bool)
    grid[10, 5:15] = True
    cm = CollisionMap.build(grid)
    fp = make_footprint(1.0, None)
    kw = {"model": "dubins", "radius": 3.0, "start": (3.0, 3.0, 0.0), "goal": (3.0, 16.0, 0.0)}
    xs = np.linspace(3.0, 3.0, 14)
    ys = np.linspace(3.0, 16.0, 14)
    sharp = np.column_stack((xs, ys, np.zeros(14)))  # heading 0 but moving along +y: the motion is sideways
    assert check_path(cm, fp, sharp, np.zeros(14, bool), **kw) is not None
    through = np.column_stack((np.full(14, 10.0), ys, np.full(14, math.pi / 2)))
    kw2 = dict(kw, start=(10.0, 3.0, math.pi / 2), goal=(10.0, 16.0, math.pi / 2))
    assert "blocked" in (check_path(cm, fp, through, np.zeros(14, bool), **kw2) or "")
    turn = np.array([[3.0, 3.0, 0.0], [3.5, 3.0, 1.0], [3.0, 16.0, 0.0]])
    assert check_path(cm, fp, turn, np.zeros(3, bool), **kw) is not None


@pytest.mark.parametrize("model", ["dubins", "reeds_shepp"])
def test_straight_runs_keep_one_pose_per_cell_and_arcs_their_safe_step(model):
    """§1d allows poses one cell apart; only arcs need the chord-safe step of their curvature test."""
    grid = np.zeros((20, 60), bool)
    res = _plan_and_check(grid, (3.0, 10.0, 0.0), (53.0, 10.0, 0.0), model=model, radius=4.0, robot_radius=1.0)
    steps = np.hypot(*np.diff(res.poses[:, :2], axis=0).T)
    # greedy over the samples: every kept step is within one sample step of a cell (the last one shorter)
    assert steps.max() <= 1.0 + 1e-12 and steps[:-1].min() >= 1.0 - cv.safe_step(4.0) - 1e-9 and len(res.poses) <= 53
    turn = _plan_and_check(grid, (3.0, 10.0, 0.0), (40.0, 4.0, math.pi), model=model, radius=4.0, robot_radius=1.0)
    d = np.hypot(*np.diff(turn.poses[:, :2], axis=0).T)
    bends = np.abs(np.arctan2(np.sin(np.diff(turn.poses[:, 2])), np.cos(np.diff(turn.poses[:, 2])))) > 1e-12
    assert bends.any() and d[bends].max() <= cv.safe_step(4.0) + 1e-9 and d[~bends].max() <= 1.0 + 1e-12
