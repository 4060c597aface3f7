"""Distance matrices (``planners.matrix``): each cell against an independent answer.

``exact`` rows against the lazy visibility-graph search (``shortest_path(prepare=False)``, the
independent engine the Polyanya tests use) and the plain-Python reference on small maps; the
``astar`` rows against the MovingAI ``.scen`` optima; every path against the reference checker.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planners.matrix as matrix_module
from planners.anyangle import polyanya
from planners.anyangle.exact import shortest_path
from planners.geometry import Geometry, path_length
from planners.matrix import distance_matrix, pair_owners
from tests.planners.movingai_data import scen_lines
from tests.planners.reference import reference_path_feasible, reference_shortest_lengths


@st.composite
def _case(draw: st.DrawFn) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    w, h = draw(st.integers(4, 12)), draw(st.integers(4, 12))
    grid = np.array(draw(st.lists(st.lists(st.booleans(), min_size=w, max_size=w), min_size=h, max_size=h)), dtype=bool)
    grid &= np.random.default_rng(draw(st.integers(0, 99))).random(grid.shape) < 0.5
    d = draw(st.sampled_from([0.0, 0.0, 0.2]))
    pts = st.tuples(st.floats(-0.5 + d, w - 0.5 - d), st.floats(-0.5 + d, h - 0.5 - d))
    src = np.array(draw(st.lists(pts, min_size=1, max_size=3)))
    dst = np.array(draw(st.lists(pts, min_size=1, max_size=4)))
    return grid, d, src, dst


@settings(max_examples=30, deadline=None)
@given(_case())
def test_every_cell_is_the_reference_shortest_length(case: tuple[np.ndarray, float, np.ndarray, np.ndarray]) -> None:
    grid, d, src, dst = case
    geo = Geometry(grid, d)
    m = distance_matrix(geo, src, dst, paths=True, threads=2)
    refs = reference_shortest_lengths(grid, src, dst, d)
    for i, s in enumerate(src):
        for j, t in enumerate(dst):
            ref = refs[i, j]
            assert m.lengths[i, j] == pytest.approx(ref, abs=1e-6), (s, t)
            path = m.paths[i][j] if m.paths is not None else None
            if math.isfinite(ref):
                assert path is not None and reference_path_feasible(grid, path, d)
                assert path_length(path) == pytest.approx(m.lengths[i, j], abs=1e-9)
            else:
                assert path is None and m.reason(i, j) in ("source_blocked", "target_blocked", "not_connected")


def test_rows_on_a_movingai_map_equal_the_independent_search() -> None:
    grid, _ = scen_lines("8room_000.map.scen")
    geo = Geometry(grid)
    rng = np.random.default_rng(0)
    free = np.argwhere(~grid)
    pts = free[rng.choice(len(free), 24, replace=False)][:, ::-1].astype(float) + rng.uniform(-0.3, 0.3, (24, 2))
    pts = pts[geo.points_free(pts)]
    m = distance_matrix(geo, pts)
    assert np.allclose(m.lengths, m.lengths.T, atol=1e-9)
    for i in range(0, len(pts), 5):
        for j in range(len(pts)):
            alone = shortest_path(geo, pts[i], pts[j], prepare=False)
            want = math.inf if alone.path is None else path_length(alone.path)
            assert m.lengths[i, j] == pytest.approx(want, abs=1e-6), (i, j)


def test_the_same_points_as_sources_and_targets_search_half_the_matrix() -> None:
    grid, _ = scen_lines("8room_000.map.scen")
    geo = Geometry(grid)
    rng = np.random.default_rng(1)
    free = np.argwhere(~grid)
    pts = free[rng.choice(len(free), 16, replace=False)][:, ::-1].astype(float)
    both = distance_matrix(geo, pts, pts.copy(), paths=True)
    reordered = distance_matrix(geo, pts, pts[::-1].copy())  # not the same list: every row searched in full
    assert np.allclose(both.lengths, reordered.lengths[:, ::-1], atol=1e-9)
    assert np.array_equal(both.lengths, both.lengths.T)
    assert both.expansions < 0.9 * reordered.expansions  # each pair is searched by one of its rows (deterministic counts)
    for i in range(0, 16, 5):
        for j in range(16):
            path = both.paths[i][j] if both.paths is not None else None
            assert path is not None and reference_path_feasible(grid, path)
            assert np.array_equal(path[0], pts[i]) and np.array_equal(path[-1], pts[j])


def test_each_pair_goes_to_the_end_that_ranks_the_other_nearer() -> None:
    rng = np.random.default_rng(5)
    pts = rng.uniform(0, 50, (30, 2))
    pts[7] = pts[3]  # a repeated point: ranks tie on distance
    owns = pair_owners(pts)
    n = len(pts)
    for i in range(n):
        assert not owns[i, i]
        by_distance = sorted(range(n), key=lambda k: (math.dist(pts[i], pts[k]), k))  # stable ranks, written plainly
        for j in range(i + 1, n):
            rank_ij = by_distance.index(j)
            rank_ji = sorted(range(n), key=lambda k: (math.dist(pts[j], pts[k]), k)).index(i)
            assert owns[i, j] != owns[j, i]
            assert owns[i, j] == (rank_ij <= rank_ji), (i, j)


def test_sharing_pairs_by_rank_answers_the_same_matrix_with_less_search(monkeypatch: pytest.MonkeyPatch) -> None:
    grid, _ = scen_lines("8room_000.map.scen")
    geo = Geometry(grid)
    rng = np.random.default_rng(2)
    free = np.argwhere(~grid)
    pts = free[rng.choice(len(free), 20, replace=False)][:, ::-1].astype(float)
    shared = distance_matrix(geo, pts, paths=True)
    monkeypatch.setattr(matrix_module, "OWNERS_MAX_POINTS", 0)  # row i takes the points after it
    upper = distance_matrix(geo, pts)
    assert np.allclose(shared.lengths, upper.lengths, atol=1e-9)
    assert np.array_equal(np.isinf(shared.lengths), np.isinf(upper.lengths))
    assert shared.expansions < 0.95 * upper.expansions  # deterministic counts
    assert shared.paths is not None
    for i in range(len(pts)):
        for j in range(len(pts)):  # every path its cell's length and ends; the reference checker on every 4th row
            path = shared.paths[i][j]
            assert path is not None and np.array_equal(path[0], pts[i]) and np.array_equal(path[-1], pts[j])
            assert path_length(path) == pytest.approx(shared.lengths[i, j], abs=1e-9)
            assert i % 4 or reference_path_feasible(grid, path), (i, j)


def test_a_row_heads_for_the_targets_it_has_left_instead_of_flooding() -> None:
    """A row's bound (its root's distance to the nearest unsettled target) makes a one-target row
    about an A* search: without it the row floods every way out to the target's distance (5-13x
    the single query's expansions on these pairs)."""
    grid, _ = scen_lines("8room_000.map.scen")
    mesh = polyanya.prepare(Geometry(grid))
    rng = np.random.default_rng(3)
    free = np.argwhere(~grid)[:, ::-1].astype(float)
    for _ in range(5):
        s, near, far = free[rng.choice(len(free), 3, replace=False)]
        single = polyanya.shortest_path(mesh, s, far)
        row = polyanya.distances(polyanya.TargetSet(mesh, [far, near]), s, skip=np.array([False, True]))
        both = polyanya.distances(polyanya.TargetSet(mesh, [far, near]), s)
        assert row.lengths[0] == pytest.approx(single.length, abs=1e-9)
        assert both.lengths[0] == pytest.approx(single.length, abs=1e-9)
        assert row.expansions <= 2 * single.expansions + 50  # deterministic counts


def test_an_astar_all_to_all_matrix_searches_each_pair_once_and_equals_full_rows() -> None:
    grid, _ = scen_lines("arena.map.scen")
    geo = Geometry(grid)
    rng = np.random.default_rng(4)
    free = np.argwhere(~grid)
    pts = free[rng.choice(len(free), 25, replace=False)][:, ::-1].astype(float)
    shared = distance_matrix(geo, pts, algorithm="astar", paths=True)
    full = distance_matrix(geo, pts, pts[::-1].copy(), algorithm="astar")  # not the same list: every row in full
    assert np.array_equal(np.isinf(shared.lengths), np.isinf(full.lengths[:, ::-1]))
    assert np.allclose(shared.lengths, full.lengths[:, ::-1], atol=1e-9)
    assert shared.expansions < 0.8 * full.expansions  # deterministic counts
    assert shared.paths is not None
    for i in range(0, 25, 6):
        for j in range(25):
            path = shared.paths[i][j]
            if math.isinf(shared.lengths[i, j]):
                assert path is None
                continue
            assert path is not None and np.array_equal(path[0], pts[i]) and np.array_equal(path[-1], pts[j])
            assert path_length(path) == pytest.approx(shared.lengths[i, j], abs=1e-9)
            assert reference_path_feasible(grid, path), (i, j)


def test_astar_rows_are_the_scen_optima() -> None:
    grid, lines = scen_lines("arena.map.scen")
    picked = lines[::37][:10]
    geo = Geometry(grid)
    m = distance_matrix(geo, [ln.start for ln in picked], [ln.goal for ln in picked], algorithm="astar", paths=True)
    for k, ln in enumerate(picked):
        assert m.lengths[k, k] == pytest.approx(ln.optimal_length, abs=5e-4)
        assert reference_path_feasible(grid, m.paths[k][k])
