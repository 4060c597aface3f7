"""Guidance on the prepared visibility graph and on the Polyanya route (planners.metaheuristics.roadmap), and the compiled refine pass.

Answer keys: the any-angle optimum of ``exact``'s lazy search (``prepare=False``: it sweeps
per query and never reads the prepared graph; ``reference.py``'s all-pairs optimum on the
tiny map), the MovingAI ``.scen`` 8-connected optima (an any-angle path is never longer),
the independent dense feasibility checker, and the batched NumPy refine pass for the
compiled one.
"""

from __future__ import annotations

import numpy as np
import pytest

from planners import Problem, plan
from planners.anyangle import visgraph
from planners.anyangle.exact import shortest_path
from planners.anyangle.visibility import GridArrays
from planners.geometry import path_length
from planners.metaheuristics.roadmap import APPROACH, corner_field, offset_points, route_field
from planners.metaheuristics.smoothing import refine_many, refine_many_numpy
from tests.planners.conftest import SMALL_SCENS
from tests.planners.reference import reference_path_feasible, reference_shortest_length

SCEN_TOL = 1e-3  # the .scen files print 6 significant digits
LINES = 8


def _lines(lines, k: int = LINES):  # type: ignore[no-untyped-def]
    """``k`` lines spread over the file (long ones included: the files are sorted by bucket)."""
    idx = np.linspace(0, len(lines) - 1, k).round().astype(int)
    return [lines[i] for i in idx]


def test_corner_field_gives_exact_geodesic_distances(movingai):
    grid, base, lines = movingai("random-32-32-20-random-1.scen")
    geo = base.geometry
    graph = visgraph.prepared(geo)
    rng = np.random.default_rng(3)
    free = np.argwhere(~grid)
    for line in _lines(lines, 4):
        goal = np.array(line.goal, dtype=float)
        field, _ = corner_field(graph, goal)
        for y, x in free[rng.choice(len(free), 6, replace=False)]:
            p = np.array([x, y], dtype=float)
            want = path_length(shortest_path(geo, p, goal, prepare=False).path)
            if geo.segments_free(p[None], goal[None])[0]:
                got = float(np.hypot(*(p - goal)))
            else:
                got, _ = field.at(graph.endpoint_corners(p), p)
            assert got == pytest.approx(want, rel=1e-9, abs=1e-9)


def test_offset_points_are_free_and_next_to_their_corners(movingai):
    for scen in SMALL_SCENS:
        _, base, _ = movingai(scen)
        geo = base.geometry
        a = GridArrays(geo)
        pts = offset_points(a)
        assert geo.points_free(pts).all()
        d = np.abs(pts - np.column_stack([a.cx, a.cy]))
        assert (d > 0).all() and (d <= 0.5 + 1e-12).all()
        assert geo.segments_free(pts, np.column_stack([a.cx, a.cy])).all()


@pytest.mark.parametrize("clearance", [0.0, 0.3])
def test_route_field_follows_the_optimum_with_free_carrots_off_each_bend(clearance, movingai):
    grid, base, lines = movingai("maze-32-32-2-random-1.scen")
    base = Problem.create(grid, base.start, base.goal, clearance) if clearance else base
    geo = base.geometry
    corners = {tuple(c): tuple(d) for c, d in zip(geo.convex_corners.tolist(), geo.corner_blocked_direction.tolist())}
    checked = 0
    for line in _lines(lines):
        s, g = np.array(line.start, float), np.array(line.goal, float)
        if not geo.points_free(np.array([s, g])).all():
            continue
        want = shortest_path(geo, s, g, prepare=False).path
        route = route_field(geo, s, g)
        if len(want) < 3:
            assert route is None  # no bend: the caller's straight-line case
            continue
        assert route is not None
        nodes = np.column_stack([route.cx, route.cy])
        approach, bends, departure = nodes[0::3], nodes[1::3], nodes[2::3]  # around each bend, in route order
        assert len(nodes) % 3 == 0
        assert float(np.hypot(*(nodes[0] - s)) + route.dist[0]) == pytest.approx(path_length(want), rel=1e-9)
        assert route.dist[-1] == pytest.approx(float(np.hypot(*(nodes[-1] - g))), rel=1e-12)
        assert np.array_equal(route.succ, np.minimum(np.arange(len(nodes)) + 1, len(nodes) - 1))
        # approach and departure points lie on the route's segments into and out of their bend,
        # APPROACH from it (at most half way), with the route's exact length from there
        before, after = np.vstack([s, bends[:-1]]), np.vstack([bends[1:], g])
        for points, other, sign in ((approach, before, 1.0), (departure, after, -1.0)):
            off = np.hypot(*(bends - points).T)
            assert np.allclose(off, np.minimum(APPROACH, np.hypot(*(bends - other).T) / 2), rtol=1e-9)
            assert np.allclose(route.dist[1::3] + sign * off, route.dist[0::3] if sign > 0 else route.dist[2::3], rtol=1e-12)
            cross = (points - other)[:, 0] * (bends - other)[:, 1] - (points - other)[:, 1] * (bends - other)[:, 0]
            assert np.abs(cross).max() <= 1e-9 * max(1.0, float(np.abs(nodes).max()))
            assert geo.segments_free(other, points).all() and geo.segments_free(points, bends).all()
        assert np.array_equal(route.carrots[0::3], approach) and np.array_equal(route.carrots[2::3], departure)  # aimed at themselves
        assert geo.points_free(route.carrots).all()
        assert geo.segments_free(route.carrots[1::3], bends).all()
        for b, k in zip(bends.tolist(), route.carrots[1::3].tolist()):
            sx, sy = corners[tuple(b)]  # a taut route bends at convex corners only
            assert 0 < (b[0] - k[0]) * sx <= 0.5 and 0 < (b[1] - k[1]) * sy <= 0.5  # off it, away from the covered side
        checked += 1
    assert checked >= 3


@pytest.mark.parametrize(("algorithm", "roadmap"), [("mpso", "corners"), ("mpso", "route"), ("mga", "corners"), ("mga", "mesh")])
@pytest.mark.parametrize("scen", SMALL_SCENS)
def test_corner_guided_variants_are_feasible_and_near_optimal(algorithm, roadmap, scen, movingai):
    grid, base, lines = movingai(scen)
    ratios = []
    for line in _lines(lines):
        p = base.with_endpoints(line.start, line.goal)
        r = plan(p, algorithm, seed=5, params={"roadmap": roadmap})
        assert r.path is not None, r.message
        path = np.asarray(r.path)
        assert reference_path_feasible(grid, path)
        assert tuple(path[0]) == tuple(map(float, line.start)) and tuple(path[-1]) == tuple(map(float, line.goal))
        assert r.length <= line.optimal_length + SCEN_TOL  # any-angle is never longer than the octile optimum
        opt = path_length(shortest_path(p.geometry, np.array(line.start, float), np.array(line.goal, float), prepare=False).path)
        assert r.length >= opt - 1e-9
        ratios.append(r.length / opt)
    assert float(np.median(ratios)) <= 1.01


def test_auto_uses_the_mesh_on_a_large_map_and_stays_near_optimal(movingai):
    grid, base, lines = movingai("8room_000.map.scen")
    assert grid.size >= 256 * 256  # "auto" picks the route (MPSO*) and the mesh's corners (MGA*) here
    for line in _lines(lines, 3):
        p = base.with_endpoints(line.start, line.goal)
        ex = plan(p, "exact")
        for algorithm in ("mpso", "mga"):
            r = plan(p, algorithm, seed=2)
            assert r.path is not None, r.message
            assert reference_path_feasible(grid, np.asarray(r.path))
            assert r.length <= line.optimal_length + SCEN_TOL
            assert r.length <= ex.length * 1.01 + 1e-9


def test_compiled_refine_is_feasible_and_no_longer_than_the_numpy_pass(movingai):
    for scen in SMALL_SCENS:
        grid, base, lines = movingai(scen)
        geo = base.geometry
        paths = []
        for line in _lines(lines, 6):
            r = plan(base.with_endpoints(line.start, line.goal), "astar")  # grid paths: many bends to pull taut
            paths.append(np.asarray(r.path))
        fast = refine_many(geo, paths)
        slow = refine_many_numpy(geo, paths)
        for src, a, b in zip(paths, fast, slow):
            assert reference_path_feasible(grid, a)
            assert np.array_equal(a[0], src[0]) and np.array_equal(a[-1], src[-1])
            assert path_length(a) <= path_length(src) + 1e-9
            assert path_length(a) <= path_length(b) + 1e-9


def test_corner_mode_on_a_tiny_map_matches_the_optimum():
    # a wall with a gap: the route must pass the gap's corners
    grid = np.zeros((9, 12), dtype=bool)
    grid[1:9, 5] = True
    p = Problem.create(grid, (1, 7), (10, 7))
    want = reference_shortest_length(grid, (1, 7), (10, 7))
    for algorithm, roadmap in (("mpso", "corners"), ("mpso", "route"), ("mga", "corners"), ("mga", "mesh")):
        r = plan(p, algorithm, seed=0, params={"roadmap": roadmap})
        assert reference_path_feasible(grid, np.asarray(r.path))
        assert r.length == pytest.approx(want, rel=1e-9)


def test_corner_index_is_built_once_per_geometry_and_released_with_it():
    import gc
    import weakref

    from planners.metaheuristics.fields import as_fast
    from planners.metaheuristics.smoothing import CornerIndex, corner_index

    grid = np.zeros((6, 7), dtype=bool)
    grid[2:4, 3] = True
    geo = Problem.create(grid, (0, 0), (6, 5)).geometry
    idx = corner_index(geo)
    assert corner_index(geo) is idx and corner_index(as_fast(geo)) is idx
    fresh = CornerIndex(geo)
    assert np.array_equal(idx.points, fresh.points) and np.array_equal(idx.dirs, fresh.dirs)
    other = Problem.create(grid, (0, 0), (6, 5), 0.3).geometry  # another clearance: its own corners
    assert corner_index(other) is not idx and not np.array_equal(corner_index(other).points, idx.points)
    gone = weakref.ref(idx)
    del geo, idx, fresh
    gc.collect()
    assert gone() is None
