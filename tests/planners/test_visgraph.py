"""The prepared visibility graph of ``exact`` against independent answer keys.

The optimum comes from ``tests/planners/reference.py`` (brute force, no ``planners``
import) or, on maps too large for it, from an all-pairs visibility graph tested pair by
pair; the graph's edges are checked against a brute-force list of tangent visible pairs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planners import Problem, Status, plan
from planners.anyangle import visgraph
from planners.anyangle.exact import shortest_path
from planners.anyangle.visibility import GridArrays, corner_tangent
from planners.geometry import Geometry, path_length
from tests.planners.conftest import all_pairs_visibility_length, draw_endpoints, free_lattice
from tests.planners.movingai_data import draw_maze_crop, maze_map
from tests.planners.reference import reference_path_feasible, reference_shortest_length

CLEARANCES = [0.0, 0.0, 0.1, 0.25, 0.3, 0.45, 0.5, 0.7]


MAZE = maze_map()


def _prepared_length(geo: Geometry, s: np.ndarray, g: np.ndarray, sweep: bool | None) -> float:
    """Length from the prepared graph (inf: no path); also checks the path independently."""
    res = shortest_path(geo, s, g, prepare=True)
    assert res.proven
    if res.path is None:
        return math.inf
    assert reference_path_feasible(geo.grid, res.path, geo.clearance)
    if res.prepared:  # also with the other way of linking the endpoints
        path, _ = visgraph.prepared(geo).shortest(s, g, sweep=sweep)
        assert path is not None and path_length(path) == pytest.approx(path_length(res.path), abs=1e-9)
        assert reference_path_feasible(geo.grid, path, geo.clearance)
    return path_length(res.path)


@st.composite
def small_maps(draw):
    """Random cells or a crop of the MovingAI maze, with a clearance."""
    grid = draw_maze_crop(draw, 4, 8)
    if grid is None:
        w = draw(st.integers(3, 7))
        h = draw(st.integers(3, 7))
        cells = draw(st.lists(st.sampled_from([False, False, True]), min_size=w * h, max_size=w * h))
        grid = np.array(cells, dtype=bool).reshape(h, w)
    d = draw(st.sampled_from(CLEARANCES))
    if 2 * d >= min(grid.shape):
        d = 0.0
    return grid, d


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(m=small_maps(), data=st.data())
def test_prepared_exact_equals_the_reference_optimum(m, data):
    grid, d = m
    pts = free_lattice(grid, d, 4)
    if len(pts) < 2:
        return
    s, g = draw_endpoints(data, pts)
    want = reference_shortest_length(grid, s, g, d)
    got = _prepared_length(Geometry(grid, d), s, g, sweep=data.draw(st.booleans(), label="sweep"))
    assert got == pytest.approx(want, abs=1e-6) if math.isfinite(want) else math.isinf(got)


def test_prepared_exact_through_plan_equals_the_reference():
    grid = np.array([[0, 0, 0, 0], [0, 1, 1, 0], [0, 0, 0, 0], [1, 1, 0, 1]], dtype=bool)
    for d in (0.0, 0.3):
        p = Problem.create(grid, (0, 0), (2, 3), d)
        res = plan(p, "exact")
        assert res.status is Status.SOLVED and res.proven_optimal
        assert res.length == pytest.approx(reference_shortest_length(grid, (0, 0), (2, 3), d), abs=1e-9)


def _tangent_pairs(geo: Geometry) -> set[tuple[int, int]]:
    """Brute force: every corner pair that sees each other and is tangent at both ends."""
    a = GridArrays(geo)
    n = a.n
    i, j = np.triu_indices(n, 1)
    tan = np.array([corner_tangent(a.cx[v], a.cy[v], a.q0[v], a.cx[u], a.cy[u]) and corner_tangent(a.cx[u], a.cy[u], a.q0[u], a.cx[v], a.cy[v]) for u, v in zip(i, j)], dtype=bool)
    i, j = i[tan], j[tan]
    pts = np.column_stack([a.cx, a.cy])
    ok = geo.segments_free(pts[i], pts[j])
    return set(zip(i[ok].tolist(), j[ok].tolist()))


@pytest.mark.parametrize("seed", range(6))
def test_graph_holds_exactly_the_tangent_visible_pairs(seed):
    rng = np.random.default_rng(seed)
    grid = rng.random((14, 14)) < rng.uniform(0.1, 0.35)
    d = float(rng.choice([0.0, 0.25, 0.5]))
    geo = Geometry(grid, d)
    g = visgraph.build(geo)
    got = {(u, int(v)) for u in range(g.n) for v in g.nbr[g.off[u] : g.off[u + 1]] if u < v}
    assert got == _tangent_pairs(geo)


@pytest.mark.parametrize("seed", range(4))
def test_endpoint_sweep_equals_testing_every_corner(seed):
    rng = np.random.default_rng(100 + seed)
    grid = rng.random((30, 30)) < 0.2
    geo = Geometry(grid, float(rng.choice([0.0, 0.3])))
    g = visgraph.prepared(geo)
    pts = rng.uniform(-0.5, 29.5, (40, 2))
    pts = np.vstack([pts, np.round(pts), np.round(pts) + 0.5])  # on lines and crossings too
    for p in pts[geo.points_free(pts)]:
        assert set(g.endpoint_corners(p, sweep=True).tolist()) == set(g.endpoint_corners(p, sweep=False).tolist()), p


@pytest.mark.parametrize("kind", ["random", "maze"])
def test_prepared_equals_all_pairs_on_medium_maps_with_both_endpoint_links(kind):
    if kind == "maze" and MAZE is None:
        pytest.skip("maze map not available")
    rng = np.random.default_rng(7)
    for d in (0.0, 0.3):
        grid = MAZE if kind == "maze" else rng.random((32, 32)) < 0.25
        geo = Geometry(grid, d)
        free = np.argwhere(np.ones((64, 64), dtype=bool))[:, ::-1] / 2.0
        free = free[geo.points_free(free)]
        graph = visgraph.prepared(geo)
        for _ in range(4):
            s, g = free[rng.integers(len(free))], free[rng.integers(len(free))]
            want = all_pairs_visibility_length(geo, s, g)
            if geo.segments_free(s[None], g[None])[0]:
                continue
            for sweep in (True, False):
                path, _ = graph.shortest(s, g, sweep=sweep)
                got = path_length(path) if path is not None else math.inf
                assert got == pytest.approx(want, abs=1e-6) if math.isfinite(want) else math.isinf(got), (kind, d, s, g, sweep)


def test_cache_is_shared_by_equal_maps_and_bounded_in_megabytes():
    visgraph.clear_cache()
    rng = np.random.default_rng(3)
    grid = rng.random((40, 40)) < 0.2
    a = visgraph.prepared(Geometry(grid.copy(), 0.2))
    assert visgraph.prepared(Geometry(grid.copy(), 0.2)) is a  # same content, other objects
    assert visgraph.prepared(Geometry(grid, 0.0)) is not a  # another clearance
    info = visgraph.cache_info()
    assert info["entries"] == 2
    try:
        visgraph.set_cache_limit_mb(a.nbytes * 1.5 / 2**20)
        assert visgraph.cache_info()["entries"] == 1
        assert visgraph.cache_info()["mb"] <= a.nbytes * 1.5 / 2**20
        visgraph.set_cache_limit_mb(0)
        with pytest.raises(visgraph.TooLarge):
            visgraph.prepared(Geometry(grid, 0.45))
    finally:
        visgraph.set_cache_limit_mb(visgraph.DEFAULT_CACHE_MB)
        visgraph.clear_cache()


def test_an_interrupted_build_resumes():
    visgraph.clear_cache()
    rng = np.random.default_rng(5)
    grid = rng.random((120, 120)) < 0.2
    geo = Geometry(grid)
    calls = [0]

    def stop_after_one_chunk() -> bool:
        calls[0] += 1
        return calls[0] > 1

    with pytest.raises(visgraph.BuildStopped):
        visgraph.prepared(geo, stop_after_one_chunk)
    resumed = visgraph.prepared(geo)
    fresh = visgraph.build(geo)
    assert np.array_equal(resumed.off, fresh.off) and np.array_equal(np.sort(resumed.nbr), np.sort(fresh.nbr))
    visgraph.clear_cache()
