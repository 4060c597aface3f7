"""The ``exact`` planner against hand-computed optima, an independent reference and MovingAI.

Answer keys, never the planner's own output: lengths worked out by hand, the brute-force
visibility graph of ``tests/planners/reference.py`` (which does not import
``planners``), and the 8-connected optima of the MovingAI ``.scen`` files (an
any-angle optimum is never longer).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planners import Problem, Status, Termination, plan
from planners.anyangle.exact import VARIANTS, Params, shortest_path
from planners.anyangle.visibility import GridArrays, segments_free, sweep
from planners.geometry import Geometry, path_length
from planners.params import build_params, describe_params
from tests.planners.conftest import all_pairs_visibility_length, draw_endpoints, free_lattice
from tests.planners.movingai_data import maze_map, scen_lines
from tests.planners.reference import (
    reference_convex_corners,
    reference_path_feasible,
    reference_point_feasible,
    reference_segment_feasible,
    reference_shortest_length,
)

SCEN_TOL = 1e-3  # the .scen files print 6 significant digits (SOURCE.md)


def grid_of(rows: list[str]) -> np.ndarray:
    """Rows as strings, row 0 first ('#' blocked)."""
    return np.array([[c == "#" for c in r] for r in rows])


def exact_length(grid, start, goal, d=0.0, precheck=True) -> float:
    """Length returned by plan(..., 'exact'); inf when it reports no path.

    ``plan`` answers with Polyanya on the prepared mesh; this also runs the lazy search
    without its upper bound (on small maps the bound's grid path is often optimal
    already and would hide a search that misses the optimum) and checks both agree and
    are proven.
    """
    res = plan(Problem.create(grid, start, goal, d), "exact", seed=0, precheck=precheck)
    bare = shortest_path(Geometry(grid, d), np.asarray(start, float), np.asarray(goal, float), use_upper_bound=False, prepare=False)
    assert bare.proven
    if res.path is None:
        assert res.status in (Status.CLOSED_ENVIRONMENT, Status.NO_PATH_FOUND), res.status
        assert bare.path is None
        return math.inf
    assert res.status is Status.SOLVED and res.message is None, (res.status, res.message)
    assert np.allclose(res.path[0], start) and np.allclose(res.path[-1], goal)
    assert reference_path_feasible(grid, res.path, d)
    assert path_length(bare.path) == pytest.approx(res.length, abs=1e-9)
    return res.length


# ------------------------------------------------------------------- hand cases
# (grid, start, goal, clearance, optimum worked out by hand)
HAND_CASES = {
    "straight line": (["....."] * 5, (0, 0), (4, 3), 0.0, 5.0),
    "detour round one cell": (["...", ".#.", "..."], (0, 0), (2, 2), 0.0, math.sqrt(10)),  # via (1.5, 0.5)
    "corner touch is allowed": (["....", ".#..", "....", "...."], (1, 2), (2, 1), 0.0, math.sqrt(2)),  # through (1.5, 1.5)
    "pinch point forces a detour": (["....", ".#..", "..#.", "...."], (1, 2), (2, 1), 0.0, 2 + math.sqrt(2)),
    "along a face is allowed": (["...", "#..", "..."], (0.5, 0), (0.5, 2), 0.0, 2.0),
    "along a shared edge is not": (["...", "##.", "..."], (0.5, 0), (0.5, 2), 0.0, 1 + math.sqrt(5)),  # via (1.5, .5), (1.5, 1.5)
    "clearance widens the detour": (["...", ".#.", "..."], (0, 0), (2, 2), 0.25, 2 * math.sqrt(1.75**2 + 0.25**2)),
    "gap open at d = 0": (["....."] * 2 + ["##.##"] + ["....."] * 2, (2, 0), (2, 4), 0.0, 4.0),
    "gap open at d = 0.45": (["....."] * 2 + ["##.##"] + ["....."] * 2, (2, 0), (2, 4), 0.45, 4.0),
    "gap closed at d = 0.5": (["....."] * 2 + ["##.##"] + ["....."] * 2, (2, 0), (2, 4), 0.5, math.inf),
    "diagonal touching two corners": ([".....", "..#..", "...#.", ".....", "....."], (0, 0), (4, 4), 0.0, 4 * math.sqrt(2)),
}


@pytest.mark.parametrize("name", list(HAND_CASES))
def test_reference_matches_hand_computed_optimum(name):
    rows, s, g, d, want = HAND_CASES[name]
    got = reference_shortest_length(grid_of(rows), s, g, d)
    assert got == pytest.approx(want, abs=1e-9) if math.isfinite(want) else got == math.inf


@pytest.mark.parametrize("name", list(HAND_CASES))
def test_exact_matches_hand_computed_optimum(name):
    rows, s, g, d, want = HAND_CASES[name]
    got = exact_length(grid_of(rows), s, g, d)
    assert got == pytest.approx(want, abs=1e-9) if math.isfinite(want) else got == math.inf


def test_exact_bends_only_at_convex_corners():
    grid = grid_of(["......", ".##...", "...#..", ".#....", "......"])
    res = plan(Problem.create(grid, (0, 0), (5, 4)), "exact")
    corners = {tuple(c) for c in np.round(reference_convex_corners(grid), 9)}
    assert len(res.path) >= 3
    assert all(tuple(np.round(p, 9)) in corners for p in res.path[1:-1])


def test_no_path_is_reported_without_and_with_the_precheck():
    grid = grid_of(["....."] * 2 + ["##.##"] + ["....."] * 2)
    p = Problem.create(grid, (2, 0), (2, 4), 0.5)
    assert plan(p, "exact").status is Status.CLOSED_ENVIRONMENT
    res = plan(p, "exact", precheck=False)
    assert res.status is Status.NO_PATH_FOUND and res.path is None


def test_start_equal_to_goal():
    res = plan(Problem.create(grid_of(["..", ".."]), (1, 1), (1, 1)), "exact")
    assert res.status is Status.SOLVED and res.length == 0.0


def test_params_and_variants():
    assert VARIANTS == (None,)
    assert build_params(Params, {}) == Params()
    assert describe_params(Params)["properties"] == {}
    with pytest.raises(Exception) as err:
        build_params(Params, {"anything": 1})
    assert getattr(err.value, "code", None) == "invalid_parameter"


# ----------------------------------------------------------- reference, by hand

def test_reference_rules_by_hand():
    pinch = grid_of(["#.", ".#"])
    assert not reference_point_feasible(pinch, [[0.5, 0.5]])[0]
    assert not reference_path_feasible(pinch, [[1, 0], [0, 1]])
    single = grid_of(["...", ".#.", "..."])
    assert reference_path_feasible(single, [[0, 1], [1, 0]])  # touches (0.5, 0.5)
    assert reference_path_feasible(single, [[0.5, -0.5], [0.5, 2.5]])  # along a face, map edge to edge
    assert not reference_path_feasible(single, [[0, 0], [2, 2]])  # through the cell
    assert not reference_path_feasible(single, [[1, 0], [1, 2]])  # vertical, through the cell
    wall = grid_of(["...", "##.", "..."])
    assert not reference_segment_feasible(wall, (0.5, 0.6), (0.5, 1.4))  # shared edge
    assert not reference_point_feasible(wall, [[0.5, 1.0]])[0]
    assert reference_segment_feasible(wall, (-0.5, 0.5), (2.5, 0.5))  # along the wall's face
    # bounds, and clearance shrinking them
    assert reference_point_feasible(single, [[-0.5, -0.5]])[0]
    assert not reference_point_feasible(single, [[-0.6, 0.0]])[0]
    assert not reference_point_feasible(single, [[-0.5, 0.0]], 0.25)[0]
    assert reference_point_feasible(single, [[-0.25, 0.0]], 0.25)[0]
    assert not reference_point_feasible(single, [[0.3, 1.0]], 0.25)[0]  # inside the dilated square
    assert reference_point_feasible(single, [[0.25, 1.0]], 0.25)[0]  # on its face
    assert reference_point_feasible(single, [[0.25 - 5e-8, 1.0]], 0.25)[0]  # within TOL of it
    assert not reference_path_feasible(single, [[0, 0], [2, 0]], 0.5)  # zero-width corridor at d = 0.5
    assert reference_path_feasible(single, [[0, 0], [2, 0]], 0.49)


def test_reference_convex_corners_by_hand():
    assert sorted(map(tuple, reference_convex_corners(grid_of(["...", ".#.", "..."])))) == [(0.5, 0.5), (0.5, 1.5), (1.5, 0.5), (1.5, 1.5)]
    # an L of three cells: five convex corners; the inner corner (1.5, 1.5) is concave
    got = sorted(map(tuple, reference_convex_corners(grid_of(["....", ".##.", ".#..", "...."]))))
    assert got == [(0.5, 0.5), (0.5, 2.5), (1.5, 2.5), (2.5, 0.5), (2.5, 1.5)]
    # pinch pair: their meeting point has two covered quadrants, so it is not a convex corner
    assert (1.5, 1.5) not in set(map(tuple, reference_convex_corners(grid_of(["....", ".#..", "..#.", "...."]))))


# ----------------------------------------------- the kernels against Geometry

def _random_maps(seed: int, count: int):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        h, w = rng.integers(4, 14, 2)
        grid = rng.random((h, w)) < rng.uniform(0.1, 0.45)
        d = float(rng.choice([0.0, 0.1, 0.25, 0.3, 0.5, 0.7]))
        if 2 * d < min(h, w):
            yield rng, grid, d


def _sample(rng, geo: Geometry, kind: str, k: int) -> np.ndarray:
    """k points of one kind: convex corners, quarter-lattice points, line crossings, any."""
    top = max(geo.grid.shape)
    if kind == "corner" and len(geo.convex_corners):
        return geo.convex_corners[rng.integers(len(geo.convex_corners), size=k)]
    if kind == "quarter":
        return np.round(rng.uniform(-0.75, top, (k, 2)) * 4) / 4
    if kind == "crossing":
        return np.column_stack([rng.choice(geo.xs, k), rng.choice(geo.ys, k)])
    return rng.uniform(-1, top, (k, 2))


def test_line_of_sight_kernel_agrees_with_the_independent_reference():
    for rng, grid, d in _random_maps(1, 12):
        geo = Geometry(grid, d)
        arr = GridArrays(geo)
        kinds = [("corner", "corner", 150), ("corner", "quarter", 50), ("quarter", "quarter", 100), ("crossing", "crossing", 100), ("any", "any", 50)]
        p = np.vstack([_sample(rng, geo, a, n) for a, _, n in kinds])
        q = np.vstack([_sample(rng, geo, b, n) for _, b, n in kinds])
        # axis-parallel segments along lines and through crossings
        ax = _sample(rng, geo, "crossing", 60)
        p = np.vstack([p, ax, ax])
        q = np.vstack([q, np.column_stack([ax[:, 0], rng.choice(geo.ys, 60)]), np.column_stack([rng.choice(geo.xs, 60), ax[:, 1]])])
        want = [reference_segment_feasible(grid, a, b, d) for a, b in zip(p, q)]
        assert segments_free(arr, p, q).tolist() == want


def _pseudo_angle(dx, dy):
    with np.errstate(all="ignore"):
        return np.where(dy >= 0, np.where(dx > 0, dy / (dx + dy), 1 + (-dx) / (dy - dx)), np.where(dx <= 0, 2 + (-dy) / (-dx - dy), 3 + dx / (dx - dy)))


def test_sweep_lists_every_visible_corner():
    """The sweep's candidates are a superset of the corners visible in the arc."""
    for rng, grid, d in _random_maps(2, 40):
        geo = Geometry(grid, d)
        arr = GridArrays(geo)
        if arr.n < 2:
            continue
        c = np.column_stack([arr.cx, arr.cy])
        stamp = np.zeros(arr.n, np.int64)
        cand = np.empty(arr.n, np.int64)
        stats = np.zeros(3, np.int64)
        fw, iw = np.empty((6, 4)), np.empty((4, 4), np.int64)  # tiny scratch: exercises growth
        for k, u in enumerate(rng.integers(0, arr.n, 8)):
            lo, hi = (0.0, 4.0) if k % 2 else (rng.uniform(0, 4), 0.0)
            if k % 2 == 0:
                hi = lo + rng.uniform(0.05, 2.0)
            nc = sweep(u, arr.ci[u], arr.cj[u], arr.cx[u], arr.cy[u], lo, hi, math.inf, arr.xs, arr.ys, arr.cov, arr.cid, arr.tol, stamp, k + 1, cand, stats, fw, iw)
            seen = set(cand[:nc].tolist())
            vis = geo.segments_free(np.repeat(c[u : u + 1], arr.n, axis=0), c)
            vis[u] = False
            a = _pseudo_angle(c[:, 0] - c[u, 0], c[:, 1] - c[u, 1])
            in_arc = ((a >= lo) & (a <= hi)) | ((a + 4 >= lo) & (a + 4 <= hi))
            missing = set(np.nonzero(vis & in_arc)[0].tolist()) - seen
            assert not missing, (d, tuple(c[u]), [tuple(c[m]) for m in missing])


# ----------------------------------------------------- property: vs reference

@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_exact_equals_reference_on_random_small_maps(data):
    w = data.draw(st.integers(3, 7), label="width")
    h = data.draw(st.integers(3, 7), label="height")
    cells = data.draw(st.lists(st.sampled_from([False, False, True]), min_size=w * h, max_size=w * h), label="cells")
    grid = np.array(cells, dtype=bool).reshape(h, w)
    d = data.draw(st.sampled_from([0.0, 0.0, 0.1, 0.25, 0.3, 0.45, 0.5, 0.7]), label="clearance")
    if 2 * d >= min(w, h):
        d = 0.0
    pts = free_lattice(grid, d, 4)
    if len(pts) < 2:
        return
    s, g = draw_endpoints(data, pts)
    want = reference_shortest_length(grid, s, g, d)
    got = exact_length(grid, s, g, d, precheck=data.draw(st.booleans(), label="precheck"))
    assert got == pytest.approx(want, abs=1e-6) if math.isfinite(want) else math.isinf(got)


# ------------------------------------------------------------------ MovingAI

@pytest.mark.parametrize("scen", ["random-32-32-20-random-1.scen", "maze-32-32-2-random-1.scen", "arena.map.scen"])
def test_never_longer_than_the_8_connected_optimum(scen):
    grid, lines = scen_lines(scen)
    geo = Geometry(grid)
    for line in lines:
        s, g = np.array(line.start, float), np.array(line.goal, float)
        res = shortest_path(geo, s, g)
        assert res.path is not None and res.proven
        length = path_length(res.path)
        assert math.dist(line.start, line.goal) - 1e-9 <= length <= line.optimal_length + SCEN_TOL, line
        assert reference_path_feasible(grid, res.path), line


def test_8room_sample_never_longer_than_the_8_connected_optimum():
    grid, lines = scen_lines("8room_000.map.scen")
    geo = Geometry(grid)
    for line in lines[:: len(lines) // 10] + lines[-2:]:
        res = shortest_path(geo, np.array(line.start, float), np.array(line.goal, float))
        assert res.proven
        length = path_length(res.path)
        assert math.dist(line.start, line.goal) - 1e-9 <= length <= line.optimal_length + SCEN_TOL, line
        assert reference_path_feasible(grid, res.path), line


def test_cancel_and_deadline_stop_a_long_search():
    grid, lines = scen_lines("8room_000.map.scen")
    p = Problem.create(grid, lines[-1].start, lines[-1].goal)
    res = plan(p, "exact", termination=Termination(cancel=lambda: True))
    assert res.status is Status.CANCELLED
    assert res.path is None or reference_path_feasible(grid, res.path)
    res = plan(p, "exact", termination=Termination(timeout_s=1e-3))
    assert res.status in (Status.DEADLINE_REACHED, Status.DEADLINE_EXCEEDED)
    if res.path is not None:
        assert reference_path_feasible(grid, res.path) and res.length >= path_length(shortest_path(Geometry(grid), np.array(p.start), np.array(p.goal)).path) - 1e-9


# ------------------------------------------- medium maps: plain visibility graph

def _medium_maps():
    rng = np.random.default_rng(11)
    maze = maze_map()
    for k in range(9):
        if k % 3 == 0:
            grid = rng.random((24, 24)) < rng.uniform(0.05, 0.35)
        elif k % 3 == 1 and maze is not None:
            y, x = rng.integers(0, 9, 2)
            grid = maze[y : y + 24, x : x + 24].copy()
        else:  # axis-aligned blocks: long faces, collinear corners
            grid = np.zeros((24, 24), dtype=bool)
            for _ in range(10):
                x, y = rng.integers(0, 22, 2)
                grid[y : y + rng.integers(1, 4), x : x + rng.integers(1, 8)] = True
        yield rng, grid, float(rng.choice([0.0, 0.2, 0.35, 0.5, 0.75]))


def test_exact_equals_the_plain_visibility_graph_on_medium_maps():
    for rng, grid, d in _medium_maps():
        geo = Geometry(grid, d)
        free = np.argwhere(np.ones((48, 48), dtype=bool))[:, ::-1] / 2.0  # half-cell lattice
        free = free[geo.points_free(free)]
        if len(free) < 2:
            continue
        for _ in range(3):
            s, g = free[rng.integers(len(free))], free[rng.integers(len(free))]
            want = all_pairs_visibility_length(geo, s, g)
            for ub, prep in ((True, False), (False, False), (True, True)):
                res = shortest_path(geo, s, g, use_upper_bound=ub, prepare=prep)
                got = path_length(res.path) if res.path is not None else math.inf
                assert res.proven
                assert got == pytest.approx(want, abs=1e-6) if math.isfinite(want) else math.isinf(got), (d, s, g, ub, prep)
