"""The Polyanya backend against the exact planner, hand-computed optima and MovingAI.

Answer keys, never Polyanya's own output: ``planners.anyangle.exact`` (the lazy visibility
search, itself checked against a brute-force reference in test_exact.py), the hand
cases of test_exact.py, the brute-force reference on tiny maps and the 8-connected
optima of the MovingAI ``.scen`` files (an any-angle optimum is never longer). Every
path is checked with ``Geometry.path_free`` and with the independent reference judge.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planners.anyangle import polyanya
from planners.anyangle.exact import shortest_path as exact_path
from planners.geometry import Geometry, path_length
from tests.planners.conftest import draw_endpoints, free_lattice
from tests.planners.movingai_data import draw_maze_crop, scen_lines
from tests.planners.reference import reference_path_feasible, reference_shortest_length
from tests.planners.test_exact import HAND_CASES

SCEN_TOL = 1e-3  # the .scen files print 6 significant digits


def exact_length(geo: Geometry, s, g) -> float:
    res = exact_path(geo, np.asarray(s, float), np.asarray(g, float), prepare=False)
    assert res.proven
    return math.inf if res.path is None else path_length(res.path)


def polyanya_length(geo: Geometry, s, g, mesh=None) -> float:
    """Polyanya's length (inf: no path), after checking its path is feasible and well formed."""
    route = polyanya.shortest_path(mesh if mesh is not None else polyanya.build_mesh(geo), s, g)
    if route.path is None:
        assert math.isinf(route.length)
        return math.inf
    path = route.path
    assert np.array_equal(path[0], np.asarray(s, float)) and np.array_equal(path[-1], np.asarray(g, float))
    assert geo.path_free(path), path
    assert reference_path_feasible(geo.grid, path, geo.clearance), path
    assert route.length == pytest.approx(path_length(path), abs=1e-9)
    return route.length


# ------------------------------------------------------------------- hand cases

@pytest.mark.parametrize("name", sorted(HAND_CASES))
def test_hand_computed_optima(name):
    rows, s, g, d, want = HAND_CASES[name]
    grid = np.array([[c == "#" for c in r] for r in rows])
    got = polyanya_length(Geometry(grid, d), s, g)
    assert got == pytest.approx(want, abs=1e-9) if math.isfinite(want) else math.isinf(got)


def test_start_equals_goal_and_blocked_endpoints():
    grid = np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0]], dtype=bool)
    geo = Geometry(grid)
    route = polyanya.shortest_path(polyanya.build_mesh(geo), (2.0, 0.0), (2.0, 0.0))
    assert route.length == 0.0 and route.path.shape == (2, 2)
    mesh = polyanya.build_mesh(geo)
    assert polyanya.shortest_path(mesh, (1.0, 1.0), (0.0, 0.0)).path is None  # start inside an obstacle
    assert polyanya.shortest_path(mesh, (0.0, 0.0), (1.0, 1.0)).path is None
    assert polyanya.shortest_path(mesh, (1.0, 1.0), (1.0, 1.0)).path is None
    assert polyanya.shortest_path(mesh, (-1.0, 0.0), (0.0, 0.0)).path is None  # out of bounds
    empty = polyanya.build_mesh(Geometry(np.ones((3, 3), dtype=bool)))  # no free space: no polygon
    assert empty.n_polygons == 0 and polyanya.shortest_path(empty, (0.0, 0.0), (2.0, 2.0)).path is None
    closed = polyanya.build_mesh(Geometry(np.zeros((2, 2), dtype=bool), 1.0))  # clearance closes the map
    assert polyanya.shortest_path(closed, (0.5, 0.5), (0.5, 0.5)).path is None


def test_endpoints_on_lines_corners_and_next_to_a_pinch_point():
    # (1, 1) and (2, 2) blocked: the crossing (1.5, 1.5) is a pinch point.
    grid = np.array([[0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 0]], dtype=bool)
    geo = Geometry(grid)
    mesh = polyanya.build_mesh(geo)
    assert polyanya.shortest_path(mesh, (1.5, 1.5), (0.0, 0.0)).path is None  # on the pinch point itself
    cases = [
        ((1.5, 1.4), (1.4, 1.5)),  # on either side of the pinch, next to it: round an obstacle
        ((1.6, 1.5), (1.5, 1.6)),
        ((1.5, 0.5), (2.5, 1.5)),  # on obstacle corners (convex corners of the union)
        ((0.5, 0.5), (3.0, 3.0)),  # a corner of a cell, a corner of the union
        ((1.5, 0.0), (1.5, 3.0)),  # on a grid line, through the pinch line
        ((2.0, 1.5), (1.0, 1.5)),
        ((-0.5, -0.5), (3.5, 3.5)),  # corners of the map
        ((3.5, 0.0), (0.0, 3.5)),  # on the map's edges
    ]
    for s, g in cases:
        want = reference_shortest_length(grid, s, g)
        assert polyanya_length(geo, s, g, mesh) == pytest.approx(want, abs=1e-9), (s, g)
        assert polyanya_length(geo, g, s, mesh) == pytest.approx(want, abs=1e-9), (g, s)
    # the two free rectangles at the pinch belong to polygons that share no edge
    jj, ii = np.nonzero(geo.covered[:-1, :-1] & geo.covered[1:, 1:] & ~geo.covered[:-1, 1:] & ~geo.covered[1:, :-1])
    assert len(jj) == 1
    a, b = mesh.rect_poly[jj[0], ii[0] + 1], mesh.rect_poly[jj[0] + 1, ii[0]]
    assert a != b and b not in mesh.enbr[mesh.slots[a, 0] : mesh.slots[a, 1]]


# ------------------------------------------------------------------ mesh shape

@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(3, 30), d=st.sampled_from([0.0, 0.3, 1.0]))
def test_mesh_tiles_the_free_space_and_edges_pair_up(seed, n, d):
    grid = np.random.default_rng(seed).random((n, n)) < 0.35
    geo = Geometry(grid, d)
    m = polyanya.build_mesh(geo)
    assert np.array_equal(m.rect_poly.array() >= 0, ~geo.covered)  # every free rectangle in exactly one polygon
    b = m.box
    x0, x1, y0, y1 = geo.xs[b[:, 0] - 1], geo.xs[b[:, 1]], geo.ys[b[:, 2] - 1], geo.ys[b[:, 3]]
    area = np.diff(geo.xs)[None, :] * np.diff(geo.ys)[:, None]
    free_area = area[~geo.covered[1:-1, 1:-1]].sum()
    assert ((x1 - x0) * (y1 - y0)).sum() == pytest.approx(free_area)  # rectangles, disjoint, covering
    edges = {}
    for p in range(m.n_polygons):
        k0, k1 = m.slots[p, 0], m.slots[p, 1]
        for k in range(k0, k1):
            kn = k + 1 if k + 1 < k1 else k0
            a, b = (m.vx[k], m.vy[k]), (m.vx[kn], m.vy[kn])
            assert a != b
            if m.enbr[k] >= 0:
                edges[(p, a, b)] = int(m.enbr[k])
    for (p, a, b), q in edges.items():  # each shared edge appears reversed in the neighbour
        assert edges.get((q, b, a)) == p


# ------------------------------------------------------- against exact (random)

@st.composite
def maps(draw):
    """Random cells (8 to 40, density 0.2 to 0.4) or a crop of the MovingAI maze, with a clearance."""
    grid = draw_maze_crop(draw, 8, 32)
    if grid is None:
        n = draw(st.integers(8, 40))
        density = draw(st.floats(0.2, 0.4))
        grid = np.random.default_rng(draw(st.integers(0, 2**31))).random((n, n)) < density
    d = draw(st.sampled_from([0.0, 0.3, 1.0]))
    return grid, d


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(m=maps(), data=st.data())
def test_equals_the_exact_planner(m, data):
    grid, d = m
    geo = Geometry(grid, d)
    mesh = polyanya.build_mesh(geo)
    pts = free_lattice(grid, d, 2)  # centres, edges, corners
    if len(pts) < 2:
        return
    for _ in range(4):
        s, g = draw_endpoints(data, pts)
        want = exact_length(geo, s, g)
        got = polyanya_length(geo, s, g, mesh)
        assert got == pytest.approx(want, abs=1e-6) if math.isfinite(want) else math.isinf(got), (s, g)


# ------------------------------------------------------------------ MovingAI

@pytest.mark.parametrize("scen", ["random-32-32-20-random-1.scen", "maze-32-32-2-random-1.scen", "arena.map.scen"])
def test_movingai_never_longer_than_the_8_connected_optimum_and_equal_to_exact(scen):
    grid, lines = scen_lines(scen)
    geo = Geometry(grid)
    mesh = polyanya.prepare(geo)
    buckets = sorted({line.bucket for line in lines})
    for line in lines:
        got = polyanya_length(geo, line.start, line.goal, mesh)
        assert math.dist(line.start, line.goal) - 1e-9 <= got <= line.optimal_length + SCEN_TOL, line
        if line.bucket in buckets[::4] or line is lines[-1]:
            assert got == pytest.approx(exact_length(geo, line.start, line.goal), abs=1e-6), line


def test_8room_buckets_equal_exact():
    grid, lines = scen_lines("8room_000.map.scen")
    geo = Geometry(grid)
    mesh = polyanya.prepare(geo)
    for line in lines[:: len(lines) // 8] + lines[-2:]:
        got = polyanya_length(geo, line.start, line.goal, mesh)
        assert got <= line.optimal_length + SCEN_TOL, line
        assert got == pytest.approx(exact_length(geo, line.start, line.goal), abs=1e-6), line


# ---------------------------------------------------------------------- cache

def test_cache_shares_equal_maps_and_is_bounded():
    polyanya.clear_cache()
    grid = np.random.default_rng(3).random((20, 20)) < 0.3
    a = polyanya.prepare(Geometry(grid))
    assert polyanya.prepare(Geometry(grid.copy())) is a
    assert polyanya.prepare(Geometry(grid, 0.3)) is not a
    assert polyanya.cache_info()["entries"] == 2
    polyanya.set_cache_limit_mb(0)
    try:
        assert polyanya.cache_info()["entries"] == 0
        assert polyanya.prepare(Geometry(grid)) is not a
    finally:
        polyanya.set_cache_limit_mb(polyanya.cache.DEFAULT_CACHE_MB)
        polyanya.clear_cache()


def test_deadline_in_the_past_stops_a_long_search():
    grid, lines = scen_lines("8room_000.map.scen")
    mesh = polyanya.prepare(Geometry(grid))
    line = max(lines, key=lambda x: x.optimal_length)
    route = polyanya.shortest_path(mesh, line.start, line.goal, deadline=0.0)
    assert route.stopped == "deadline_exceeded" and route.path is None


def test_equals_the_exact_planner_between_arbitrary_points():
    rng = np.random.default_rng(20)
    for _ in range(12):
        n = int(rng.integers(8, 24))
        grid = rng.random((n, n)) < rng.uniform(0.2, 0.4)
        geo = Geometry(grid, float(rng.choice([0.0, 0.25, 1.0])))
        mesh = polyanya.build_mesh(geo)
        pts = rng.uniform(-0.5, n - 0.5, size=(200, 2))
        pts = pts[geo.points_free(pts)]
        for _ in range(3):
            if len(pts) < 2:
                break
            s, g = pts[rng.integers(len(pts))], pts[rng.integers(len(pts))]
            want = exact_length(geo, s, g)
            got = polyanya_length(geo, s, g, mesh)
            assert got == pytest.approx(want, abs=1e-6) if math.isfinite(want) else math.isinf(got), (s, g)


# ---------------------------------------------------------- reused buffers

def test_reused_buffers_across_meshes_threads_and_stops():
    """A thread's buffers (best g stamped per query, dead ends closed again, node arrays
    kept) never carry one query's state into another: queries interleaved over several
    meshes, after stopped searches, and on several threads at once equal the exact planner."""
    from concurrent.futures import ThreadPoolExecutor

    from planners.anyangle.polyanya import query

    rng = np.random.default_rng(7)
    jobs = []
    for k, d in enumerate((0.0, 0.3, 0.0)):
        n = 16 + 4 * k
        grid = rng.random((n, n)) < 0.35
        geo = Geometry(grid, d)
        mesh = polyanya.build_mesh(geo)
        pts = np.argwhere(~grid)[:, ::-1].astype(float)
        pts = pts[geo.points_free(pts)]
        for _ in range(6):
            s, g = pts[rng.integers(len(pts))], pts[rng.integers(len(pts))]
            jobs.append((geo, mesh, s, g, exact_length(geo, s, g)))
    grid8, lines = scen_lines("8room_000.map.scen")
    geo8 = Geometry(grid8)
    mesh8 = polyanya.prepare(geo8)
    line = max(lines, key=lambda x: x.optimal_length)  # long enough to grow the node arrays
    jobs.append((geo8, mesh8, line.start, line.goal, exact_length(geo8, line.start, line.goal)))

    def check(job):
        geo, mesh, s, g, want = job
        got = polyanya_length(geo, s, g, mesh)
        assert got == pytest.approx(want, abs=1e-6) if math.isfinite(want) else math.isinf(got), (s, g)

    for _ in range(2):  # one thread, meshes interleaved, a stopped search before each query
        for job in jobs[::-1]:
            assert polyanya.shortest_path(mesh8, line.start, line.goal, deadline=0.0).path is None
            check(job)
    assert np.array_equal(query._local.blocked, query._local.mesh().pdead)
    with ThreadPoolExecutor(4) as pool:
        list(pool.map(check, jobs * 3))


@pytest.mark.parametrize("d", [0.0, 0.3, 1.0])
def test_corner_distances_are_the_reference_distances_within_the_ellipse(d):
    """The one-to-many search (MGA*'s fields): settled corners at their independent shortest
    distance (reference.py; a sample, the reference being slow), inside the ellipse, each with a
    predecessor chain that is a feasible path of that length; and the optimum's bends all settled.
    (Corners where no taut path turns are never settled: no via corner there is of use.)"""
    rng = np.random.default_rng(int(10 * d) + 3)
    checked = bends = 0
    n, density, maps = (14, 0.07, 20) if d >= 1 else (10, 0.22, 8)  # the clearance leaves little room on small maps
    for _ in range(maps):
        grid = rng.random((n, n)) < density
        geo = Geometry(grid, d)
        free = np.argwhere(~grid)[:, ::-1].astype(float)
        free = free[geo.points_free(free)]
        if len(free) < 2:
            continue
        s = free[rng.integers(len(free))]
        t = free[np.argmax(np.hypot(*(free - s).T))]  # a long query: a wide ellipse
        opt = reference_shortest_length(grid, s, t, d)
        if not np.isfinite(opt):
            continue
        mesh = polyanya.prepare(geo)
        bound = 1.2 * opt
        dist, pred = polyanya.corner_distances(mesh, s, t, bound)
        corners = np.column_stack([mesh.cx, mesh.cy])
        settled = np.flatnonzero(np.isfinite(dist))
        assert (dist[settled] + np.hypot(*(corners[settled] - t).T) <= bound + 1e-9).all()  # inside the ellipse
        for c in settled[rng.permutation(len(settled))[:3]]:
            want = reference_shortest_length(grid, s, corners[c], d)
            assert dist[c] == pytest.approx(want, abs=1e-6)
            chain, k = [corners[c]], int(c)
            while pred[k] >= 0:
                k = int(pred[k])
                chain.append(corners[k])
            chain = np.array([s, *chain[::-1]])
            assert reference_path_feasible(grid, chain, d)
            assert path_length(chain) == pytest.approx(want, abs=1e-6)
            checked += 1
        # the optimum's bends (exact's path, itself checked against the reference above) are all settled, at their prefix lengths
        path = exact_path(geo, s, t).path
        prefix = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
        for xy, want in zip(path[1:-1], prefix[1:-1]):
            c = int(np.flatnonzero((corners == xy).all(axis=1))[0])
            assert dist[c] == pytest.approx(want, abs=1e-6)
            bends += 1
    assert checked >= 12 and bends >= 4
