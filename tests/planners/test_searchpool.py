"""The grid searches' reused node arrays (planners.grid.searchpool): clean after every search, bounded, thread-safe.

Results with reused arrays are checked against the independent Dijkstra of test_astar
and against a run on fresh arrays; the pooled arrays are checked entry by entry.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from planners import Problem, Status, Termination, plan
from planners.geometry import Geometry
from planners.grid import gridgraph, searchpool

from .test_astar import brute_graph, brute_shortest


def assert_pool_clean() -> None:
    for a in searchpool._FREE:
        assert np.isinf(a.g).all() and (a.g > 0).all()
        assert not a.closed.any() and not a.checked.any()
        assert (a.pos == -1).all()


def _cases(seed: int, count: int) -> list[tuple[np.ndarray, tuple[float, float], tuple[float, float], float]]:
    """Small maps of two shapes, clearances 0 / 0.3 / 1, centre and non-centre endpoints."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        shape = ((12, 14), (9, 16))[len(out) % 2]
        d = (0.0, 0.3, 1.0)[len(out) % 3]
        grid = rng.random(shape) < 0.15
        geo = Geometry(grid, d)
        ys, xs = np.nonzero(~grid)
        i, j = rng.choice(len(xs), 2, replace=False)
        start = (float(xs[i]), float(ys[i]))
        goal = (float(xs[j]), float(ys[j]))
        if rng.random() < 0.4:
            start = (start[0] + rng.uniform(-0.3, 0.3), start[1] + rng.uniform(-0.3, 0.3))
        if geo.points_free([start, goal]).all() and geo.connected(start, goal):
            out.append((grid, start, goal, d))
    return out


def test_reused_arrays_give_the_optimum_across_shapes_and_clearances():
    searchpool.clear()
    checked = 0
    for grid, start, goal, d in _cases(3, 18):
        want = brute_shortest(grid, d, start, goal, brute_graph(grid, d))
        r = plan(Problem.create(grid, start, goal, d), "astar", seed=0)
        theta = plan(Problem.create(grid, start, goal, d), "thetastar", seed=0)
        assert_pool_clean()
        if math.isinf(want):
            continue
        assert r.status == Status.SOLVED and r.length == pytest.approx(want, abs=1e-9)
        assert theta.status == Status.SOLVED and theta.length <= want + 1e-9
        checked += 1
    assert checked >= 10
    assert 1 <= len(searchpool.pooled()) <= searchpool.MAX_POOLED


@pytest.mark.parametrize("algorithm", ["astar", "thetastar"])
def test_reused_arrays_give_what_fresh_ones_give(algorithm):
    cases = _cases(8, 12)
    fresh = []
    for grid, start, goal, d in cases:
        searchpool.clear()
        fresh.append(plan(Problem.create(grid, start, goal, d), algorithm, seed=0))
    searchpool.clear()
    for (grid, start, goal, d), want in zip(cases * 2, fresh * 2):  # twice: every set reused
        got = plan(Problem.create(grid, start, goal, d), algorithm, seed=0)
        assert got.status == want.status and got.evaluations == want.evaluations
        assert (got.path is None) == (want.path is None)
        if got.path is not None:
            assert np.array_equal(got.path, want.path)


@pytest.mark.parametrize("algorithm", ["astar", "thetastar"])
def test_a_search_stopped_half_way_leaves_its_arrays_clean(algorithm, monkeypatch):
    grid = np.zeros((21, 21), bool)
    for x in range(2, 20, 2):  # a serpentine: walls with the gap at alternate ends
        grid[:, x] = True
        grid[20 if x % 4 else 0, x] = False
    p = Problem.create(grid, (0, 0), (20, 20))
    want = brute_shortest(grid, 0.0, (0, 0), (20, 20))
    searchpool.clear()
    monkeypatch.setattr(gridgraph, "SLICE", 8)
    calls = iter(range(1000))
    stop = Termination(cancel=lambda: next(calls) >= 3)  # a few slices, then cancel
    assert plan(p, algorithm, seed=0, termination=stop).status == Status.CANCELLED
    assert searchpool.pooled() == [21 * 21 + 2]
    assert_pool_clean()
    r = plan(p, algorithm, seed=0)
    assert r.length == pytest.approx(want, abs=1e-9) if algorithm == "astar" else r.length <= want + 1e-9


def test_the_pool_is_bounded(monkeypatch):
    searchpool.clear()
    for size in (5, 6, 7, 8):
        plan(Problem.create(np.zeros((size, size), bool), (0, 0), (size - 1, size - 1)), "astar")
    assert searchpool.pooled() == [7 * 7 + 2, 8 * 8 + 2][-searchpool.MAX_POOLED :]
    monkeypatch.setattr(searchpool, "MAX_POOLED_BYTES", 1000)  # 42 bytes a node: 8x8 is over
    searchpool.clear()
    plan(Problem.create(np.zeros((8, 8), bool), (0, 0), (7, 7)), "astar")
    assert searchpool.pooled() == []


def test_concurrent_searches_do_not_share_arrays():
    searchpool.clear()
    cases = _cases(21, 10)
    want = [brute_shortest(grid, d, s, g, brute_graph(grid, d)) for grid, s, g, d in cases]

    def run(i: int) -> float:
        grid, s, g, d = cases[i % len(cases)]
        return plan(Problem.create(grid, s, g, d), "astar", seed=0).length or math.inf

    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(run, range(4 * len(cases))))
    for i, length in enumerate(got):
        assert length == pytest.approx(want[i % len(cases)], abs=1e-9) or math.isinf(want[i % len(cases)])
    assert len(searchpool.pooled()) <= searchpool.MAX_POOLED
    assert_pool_clean()


def test_releasing_twice_hands_the_arrays_back_once():
    searchpool.clear()
    st = gridgraph.SearchState.start(11, 3, 1.0)
    st.release()
    st.release()
    assert searchpool.pooled() == [11]
    a, b = searchpool.take(11), searchpool.take(11)
    assert a is not b
