"""Cost layers and path costs (DESIGN §1c) against plain-Python references written apart
from :mod:`planners.costs`: brute force over every blocked square, and integrals by
cutting segments at fine, evenly spaced points."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.costs import (
    INSCRIBED,
    LETHAL,
    UNKNOWN,
    center_distances,
    from_nav2,
    from_occupancy,
    inflation_layer,
    path_clearance,
    path_cost,
)
from tests.planners.cost_reference import dijkstra_8, point_square, segment_square


def _grids() -> st.SearchStrategy[np.ndarray]:
    @st.composite
    def build(draw: st.DrawFn) -> np.ndarray:
        w, h = draw(st.integers(1, 14)), draw(st.integers(1, 14))
        rng = np.random.default_rng(draw(st.integers(0, 10_000)))
        return rng.random((h, w)) < draw(st.sampled_from([0.05, 0.2, 0.5]))

    return build()


@settings(max_examples=60, deadline=None)
@given(_grids(), st.floats(0, 20))
def test_center_distances_are_the_brute_force_distances_to_squares(grid: np.ndarray, cap: float) -> None:
    got = center_distances(grid, cap)
    blocked = np.argwhere(grid)
    for (y, x), value in np.ndenumerate(got):
        ref = min((point_square(x, y, int(bx), int(by)) for by, bx in blocked), default=math.inf)
        if ref > cap:
            assert value == math.inf
        else:
            assert value == pytest.approx(ref, abs=1e-12)


def test_inflation_layer_is_nav2s_formula_on_the_exact_distances() -> None:
    rng = np.random.default_rng(3)
    grid = rng.random((30, 40)) < 0.08
    res, r, infl, k = 0.05, 0.22, 0.55, 10.0
    layer = inflation_layer(grid, robot_radius=r, inflation_radius=infl, cost_scaling_factor=k, resolution=res)
    blocked = np.argwhere(grid)
    for (y, x), c in np.ndenumerate(layer.values):
        d = min(point_square(x, y, int(bx), int(by)) for by, bx in blocked) * res
        if grid[y, x]:
            want = LETHAL
        elif d <= r:
            want = INSCRIBED
        elif d <= infl:
            want = 252 * math.exp(-k * (d - r))
        else:
            want = 0
        assert c == pytest.approx(want, rel=1e-6, abs=1e-4), (x, y, d)
    assert (layer.values == INSCRIBED).any() and ((layer.values > 0) & (layer.values < 252)).any()


def _integral(factors: np.ndarray, path: np.ndarray, pieces: int = 4000) -> float:
    """Midpoint rule on many equal pieces per segment, each charged at the cell holding its
    midpoint (no piece midpoint lies on a cell edge for the segments drawn below)."""
    total = 0.0
    h, w = factors.shape
    for a, b in itertools.pairwise(path):
        length = math.dist(a, b)
        for i in range(pieces):
            t = (i + 0.5) / pieces
            x, y = a + t * (b - a)
            cx, cy = min(max(math.floor(x + 0.5), 0), w - 1), min(max(math.floor(y + 0.5), 0), h - 1)
            total += length / pieces * factors[cy, cx]
    return total


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 5), st.floats(0, 3))
def test_path_cost_is_the_integral_of_the_factors(seed: int, n: int, weight: float) -> None:
    rng = np.random.default_rng(seed)
    layer = from_nav2(rng.integers(0, 256, (9, 11)))
    factors = layer.factors(weight)
    path = rng.uniform([-0.5, -0.5], [10.5, 8.5], (n, 2))
    got = path_cost(path, factors)
    # the midpoint rule errs by at most one piece's length times the factor spread per crossing
    crossings = sum(abs(b - a).sum() + 2 for a, b in itertools.pairwise(path))
    tol = crossings * max(math.dist(a, b) for a, b in itertools.pairwise(path)) / 4000 * (1 + weight)
    assert got == pytest.approx(_integral(factors, path), abs=tol + 1e-9)


def test_weight_zero_is_the_length_and_edges_take_the_cheaper_side() -> None:
    factors = np.array([[1.0, 3.0], [2.0, 5.0]])
    assert path_cost([[0, 0], [1, 1]], np.ones((2, 2))) == pytest.approx(math.sqrt(2))
    assert path_cost([[-0.5, 0.5], [1.5, 0.5]], factors) == pytest.approx(1 * 1.0 + 1 * 3.0)  # rows 0 and 1: row 0 cheaper
    assert path_cost([[0.5, -0.5], [0.5, 1.5]], factors) == pytest.approx(1 * 1.0 + 1 * 2.0)  # columns 0 and 1: column 0
    assert path_cost([[0, 0], [1, 0]], factors) == pytest.approx(0.5 * 1 + 0.5 * 3)
    assert path_cost([[0, 0], [1, 1]], factors) == pytest.approx(math.sqrt(2) / 2 * (1 + 5))  # through the corner


def test_costmaps_sent_as_nav2_values_or_occupancy() -> None:
    nav = from_nav2([[0, 100, 253], [254, 255, 10]])
    assert nav.blocked().tolist() == [[False, False, False], [True, True, False]]
    assert nav.blocked(unknown_free=True).tolist() == [[False, False, False], [True, False, False]]
    assert nav.factors(1.0)[0].tolist() == pytest.approx([1.0, 1 + 100 / 252, 2.0])
    occ = from_occupancy([[0, 50, 100, -1]])
    assert occ.values[0].tolist() == pytest.approx([0.0, 126.0, 252.0, UNKNOWN])
    for bad in ([[256]], [[-1]], [[math.nan]], [[]]):
        with pytest.raises(ValueError):
            from_nav2(bad)
    with pytest.raises(ValueError):
        from_occupancy([[101]])
    with pytest.raises(ValueError):
        nav.factors(-1)


@settings(max_examples=60, deadline=None)
@given(_grids(), st.integers(0, 10_000), st.integers(1, 4))
def test_path_clearance_is_the_brute_force_distance(grid: np.ndarray, seed: int, n: int) -> None:
    h, w = grid.shape
    rng = np.random.default_rng(seed)
    path = rng.uniform([-0.5, -0.5], [w - 0.5, h - 0.5], (n, 2))
    blocked = [(int(x), int(y)) for y, x in np.argwhere(grid)]
    segs = [(path[0], path[0])] if n == 1 else list(itertools.pairwise(path))
    ref = min((segment_square(tuple(a), tuple(b), x, y) for a, b in segs for x, y in blocked), default=math.inf)
    assert path_clearance(path, grid) == pytest.approx(ref, abs=1e-12)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 5))
def test_path_clearance_of_long_segments_is_the_brute_force_distance(seed: int, n: int) -> None:
    """Segments longer than the pieces the search is cut into (CLEARANCE_PIECE) on a 160² map."""
    rng = np.random.default_rng(seed)
    grid = rng.random((160, 160)) < 0.002
    path = rng.uniform([-0.5, -0.5], [159.5, 159.5], (n + 1, 2))
    blocked = [(int(x), int(y)) for y, x in np.argwhere(grid)]
    ref = min((segment_square(tuple(a), tuple(b), x, y) for a, b in itertools.pairwise(path) for x, y in blocked),
              default=math.inf)  # fmt: skip
    got = path_clearance(path, grid)
    assert (math.isinf(ref) and math.isinf(got)) if ref > 64 else got == pytest.approx(ref, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.floats(0, 4))
def test_astar_with_costs_reaches_the_reference_optimum_of_the_cost(seed: int, weight: float) -> None:
    from planners import Costs, Problem, inflation_layer, plan

    rng = np.random.default_rng(seed)
    h, w = rng.integers(4, 16, 2)
    grid = rng.random((h, w)) < 0.25
    free = np.argwhere(~grid)
    if len(free) < 2:
        return
    (sy, sx), (ty, tx) = free[rng.choice(len(free), 2, replace=False)]
    layer = inflation_layer(grid, robot_radius=0.3, inflation_radius=3.0, cost_scaling_factor=1.0)
    costs = Costs(layer, weight)
    problem = Problem.create(grid, (int(sx), int(sy)), (int(tx), int(ty)))
    ref = dijkstra_8(grid, costs.factors, (int(sx), int(sy)), (int(tx), int(ty)))
    res = plan(problem, "astar", costs=costs)
    if not math.isfinite(ref):
        assert not res.ok
        return
    assert res.ok and res.feasible
    assert res.cost == pytest.approx(ref, abs=1e-9)
    assert path_cost(res.path, costs.factors) == pytest.approx(res.cost, abs=1e-12)
    plain = plan(problem, "astar")
    assert res.cost <= costs.of(plain.path) + 1e-9  # never worse than ignoring the costs
    assert not res.proven_optimal or weight == 0


def test_costs_keep_every_planner_feasible_and_report_the_cost() -> None:
    from planners import Costs, inflation_layer, plan
    from planners.formats.presets import get_preset

    problem = get_preset("paper-env1")
    costs = Costs(inflation_layer(problem.grid, robot_radius=0.0, inflation_radius=4.0, cost_scaling_factor=0.5), 2.0)
    for algorithm in ("astar", "thetastar", "exact", "mpso"):
        res = plan(problem, algorithm, seed=1, costs=costs)
        assert res.ok and res.feasible, algorithm
        assert res.cost == pytest.approx(costs.of(res.path)) and res.cost >= res.length
        assert res.to_dict()["cost"] == res.cost
    assert "cost" not in plan(problem, "astar").to_dict()
    bad = Costs(inflation_layer(problem.grid[:-1], robot_radius=0.0, inflation_radius=1.0, cost_scaling_factor=1.0))
    from planners import InvalidParameter

    with pytest.raises(InvalidParameter):
        plan(problem, "astar", costs=bad)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0.0, 0.3]))
def test_thetastar_with_costs_is_feasible_and_never_dearer_than_the_grid_optimum(seed: int, clearance: float) -> None:
    from planners import Costs, PlanningError, Problem, inflation_layer, plan
    from tests.planners.reference import reference_path_feasible

    rng = np.random.default_rng(seed)
    h, w = rng.integers(6, 24, 2)
    grid = rng.random((h, w)) < 0.2
    free = np.argwhere(~grid)
    if len(free) < 2:
        return
    (sy, sx), (ty, tx) = free[rng.choice(len(free), 2, replace=False)]
    try:
        problem = Problem.create(grid, (float(sx), float(sy)), (float(tx), float(ty)), clearance)
    except PlanningError:  # an endpoint inside the clearance
        return
    costs = Costs(inflation_layer(grid, robot_radius=0.0, inflation_radius=3.0, cost_scaling_factor=1.0), 3.0)
    grid_opt = plan(problem, "astar", costs=costs)
    any_angle = plan(problem, "thetastar", costs=costs)
    assert grid_opt.ok == any_angle.ok
    if any_angle.ok:
        assert reference_path_feasible(grid, any_angle.path, clearance)
        assert any_angle.cost <= grid_opt.cost + 1e-9
        assert path_cost(any_angle.path, costs.factors) == pytest.approx(any_angle.cost)


def test_hybrid_with_a_cost_layer_is_never_dearer_and_stays_feasible() -> None:
    from planners import InvalidParameter
    from planners.vehicles import plan_vehicle
    from tests.planners.vehicles_reference import reference_problems

    grid = np.zeros((30, 40), dtype=bool)
    grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = True
    grid[8:22, 12:15] = grid[8:22, 25:28] = True
    factors = inflation_layer(grid, robot_radius=1.5, inflation_radius=6.0, cost_scaling_factor=0.6).factors(2.0)
    for model in ("dubins", "reeds_shepp"):
        for start, goal in (((4.0, 4.0, 0.0), (35.0, 25.0, 1.57)), ((20.0, 4.0, 1.57), (20.0, 25.0, 1.57)), ((4.0, 25.0, 0.0), (35.0, 4.0, None))):
            # no deadline that matters: the first call may compile the vehicle kernels (a fresh numba cache)
            kw = {"model": model, "min_turning_radius": 3.0, "robot_radius": 1.5, "deadline_s": 300.0}
            plain = plan_vehicle(grid, start, goal, **kw)
            costed = plan_vehicle(grid, start, goal, cost_factors=factors, **kw)
            assert (plain.poses is None) == (costed.poses is None)
            if costed.poses is None:
                continue
            assert reference_problems(grid, costed.poses, costed.reverse, model=model, radius=3.0, start=start, goal=goal, robot_radius=1.5) == []
            assert path_cost(costed.poses[:, :2], factors) <= path_cost(plain.poses[:, :2], factors) + 1e-9
    with pytest.raises(InvalidParameter):
        plan_vehicle(grid, (4.0, 4.0, 0.0), (35.0, 25.0, 0.0), model="dubins", min_turning_radius=3.0, robot_radius=1.5, cost_factors=np.ones((2, 2)))
    with pytest.raises(InvalidParameter):
        plan_vehicle(grid, (4.0, 4.0, 0.0), (35.0, 25.0, 0.0), model="dubins", min_turning_radius=3.0, robot_radius=1.5, cost_factors=np.zeros(grid.shape))


def _pieces_cost(factors: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """§1c's cost of one segment the plain way: every edge crossing in a sorted list, each
    piece at the cell of its midpoint (the cheaper side on an edge it runs along)."""
    h, w = factors.shape
    d = b - a
    length = math.hypot(*d)
    ts = {0.0, 1.0}
    for axis in (0, 1):
        if d[axis] != 0:
            for k in range(math.ceil(min(a[axis], b[axis]) - 0.5), math.floor(max(a[axis], b[axis]) - 0.5) + 1):
                if 0 < (t := (k + 0.5 - a[axis]) / d[axis]) < 1:
                    ts.add(t)
    on = [d[axis] == 0 and (a[axis] + 0.5) == math.floor(a[axis] + 0.5) for axis in (0, 1)]
    total = 0.0
    for t0, t1 in itertools.pairwise(sorted(ts)):
        m = a + (t0 + t1) / 2 * d
        cx, cy = math.floor(m[0] + 0.5), math.floor(m[1] + 0.5)
        near = [(cx + i, cy + j) for i in ((-1, 0) if on[0] else (0,)) for j in ((-1, 0) if on[1] else (0,))]
        total += (t1 - t0) * length * min((factors[y, x] for x, y in near if 0 <= x < w and 0 <= y < h), default=math.inf)
    return total


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.floats(0, 3))
def test_the_walked_segment_cost_is_the_cost_or_stops_only_past_its_limit(seed: int, weight: float) -> None:
    from planners.costs import _segment_cost_below

    rng = np.random.default_rng(seed)
    factors = from_nav2(rng.integers(0, 256, (9, 11))).factors(weight)
    ends = rng.uniform([-0.5, -0.5], [10.5, 8.5], (30, 2))
    ends[::3] = np.round(ends[::3])  # cell centres
    ends[1::5] = np.round(ends[1::5] * 2) / 2  # cell edges and corners
    ends[2::7, 0] = ends[1::7, 0][: len(ends[2::7])]  # runs along an axis
    for a, b in itertools.pairwise(ends):
        ref = _pieces_cost(factors, a, b)
        assert _segment_cost_below(factors, *a, *b, 0.0, math.inf, 0.0) == pytest.approx(ref, rel=1e-12, abs=1e-12)
        base, limit = rng.uniform(0, 5), rng.uniform(0, 40)
        got = _segment_cost_below(factors, *a, *b, base, limit, 1.0)
        assert got == pytest.approx(ref, rel=1e-12, abs=1e-12) if math.isfinite(got) else base + ref >= limit - 1e-9


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0.0, 0.3, 1.0, 1.5, 2.7]))
def test_roomy_cells_vouch_only_for_feasible_segments(seed: int, clearance: float) -> None:
    from planners.geometry import Geometry
    from planners.grid.costpull import _samples_roomy, roomy_cells
    from tests.planners.reference import reference_path_feasible

    rng = np.random.default_rng(seed)
    grid = rng.random((30, 36)) < rng.choice([0.005, 0.02, 0.05])
    roomy = roomy_cells(Geometry(grid, clearance))
    for _ in range(60):
        a, b = rng.uniform(-1, [36, 30], (2, 2))
        if rng.random() < 0.3:
            a, b = np.round(a), np.round(b)
        if _samples_roomy(roomy, *a, *b):
            assert reference_path_feasible(grid, np.array([a, b]), clearance), (a, b)
    open_map = roomy_cells(Geometry(np.zeros((30, 36), dtype=bool), clearance))
    r = math.ceil(clearance + 1.5 + 1e-6) - 1  # cells this close to the edge could put the robot outside
    assert open_map[r:-r, r:-r].all() and not open_map[:r].any() and not open_map[:, :r].any()
    assert _samples_roomy(open_map, 5.2, 5.0, 29.0, 24.5)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0.0, 0.3, 1.2]))
def test_cheapest_shortcuts_is_the_optimum_over_its_candidates(seed: int, clearance: float) -> None:
    from planners import Costs, PlanningError, Problem, plan
    from planners.grid.costpull import _offsets, cheapest_shortcuts, densify

    rng = np.random.default_rng(seed)
    h, w = rng.integers(8, 26, 2)
    grid = rng.random((h, w)) < 0.15
    free = np.argwhere(~grid)
    if len(free) < 2:
        return
    (sy, sx), (ty, tx) = free[rng.choice(len(free), 2, replace=False)]
    try:
        problem = Problem.create(grid, (float(sx), float(sy)), (float(tx), float(ty)), clearance)
    except PlanningError:
        return
    costs = Costs(inflation_layer(grid, robot_radius=0.0, inflation_radius=4.0, cost_scaling_factor=0.7), 2.5)
    grid_opt = plan(problem, "astar", costs=costs)
    if not grid_opt.ok:
        return
    window = 24
    got = cheapest_shortcuts(problem.geometry, grid_opt.path, costs.factors, window)
    # the same DP, every candidate priced in full and checked by the geometry
    pts = densify(grid_opt.path)
    best = [0.0] + [math.inf] * (len(pts) - 1)
    for j in range(1, len(pts)):
        for o in _offsets(window):
            if j - o >= 0 and (o == 1 or problem.geometry.segments_free([pts[j - o]], [pts[j]])[0]):
                best[j] = min(best[j], best[j - o] + costs.of(pts[[j - o, j]]))
    assert costs.of(got) == pytest.approx(best[-1], abs=1e-9)
    assert costs.of(got) <= grid_opt.cost + 1e-9
