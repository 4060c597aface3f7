"""Jump point search (planners.grid.jps) against an independent Dijkstra, the MovingAI rule and the plain kernel's graph."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from planners import Problem, Status, plan
from planners.geometry import Geometry
from planners.grid import astar
from planners.grid.jps import jump_grid

from .test_astar import brute_graph, brute_shortest, legal_moves


def scipy_8(grid: np.ndarray) -> coo_matrix:
    """The MovingAI graph (no corner cutting) built here from the grid, for scipy's Dijkstra."""
    h, w = grid.shape
    rows, cols, costs = [], [], []
    for y in range(h):
        for x in range(w):
            if grid[y, x]:
                continue
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    bx, by = x + dx, y + dy
                    if (dx or dy) and 0 <= bx < w and 0 <= by < h and not grid[by, bx]:
                        if dx and dy and (grid[y, bx] or grid[by, x]):
                            continue
                        rows.append(y * w + x)
                        cols.append(by * w + bx)
                        costs.append(math.sqrt(2) if dx and dy else 1.0)
    return coo_matrix((costs, (rows, cols)), shape=(h * w, h * w)).tocsr()


@pytest.mark.parametrize("density", [0.05, 0.2, 0.35])
def test_lengths_are_the_8_connected_optimum(density):
    rng = np.random.default_rng(int(density * 100))
    checked = 0
    for _ in range(16):
        h, w = rng.integers(6, 40, size=2)
        grid = rng.random((h, w)) < density
        if rng.random() < 0.5:  # rooms: walls with gaps, the shape jump points skip best
            grid[:, w // 2] = True
            grid[rng.integers(h, size=2), w // 2] = False
        assert jump_grid(Geometry(grid)) is not None
        graph = scipy_8(grid)
        ys, xs = np.nonzero(~grid)
        for _ in range(8):
            i, j = rng.choice(len(xs), 2)
            dist = dijkstra(graph, indices=int(ys[i] * w + xs[i]))[ys[j] * w + xs[j]]
            r = plan(Problem.create(grid, (xs[i], ys[i]), (xs[j], ys[j])), "astar", seed=0, precheck=False)
            if math.isinf(dist):
                assert r.status == Status.NO_PATH_FOUND
                continue
            assert r.status == Status.SOLVED and r.length == pytest.approx(dist, abs=1e-9)
            assert legal_moves(grid, r.path)
            checked += 1
    assert checked >= 40


@pytest.mark.parametrize("d", [1.0, 2.0])
def test_non_centre_endpoints_and_integer_clearance_against_an_independent_dijkstra(d):
    rng = np.random.default_rng(17)
    checked = 0
    for _ in range(8):
        grid = rng.random((13, 15)) < 0.1
        geo = Geometry(grid, d)
        graph = brute_graph(grid, d)
        nodes = graph[0]
        if len(nodes) < 2:
            continue
        centres = sorted(nodes)
        for _ in range(4):
            (sx, sy), (gx, gy) = (centres[i] for i in rng.choice(len(centres), 2, replace=False))
            start = (sx + rng.uniform(-0.3, 0.3), sy + rng.uniform(-0.3, 0.3))
            goal = (gx + rng.uniform(-0.3, 0.3), gy)
            if not geo.points_free([start, goal]).all():
                continue
            want = brute_shortest(grid, d, start, goal, graph)
            r = plan(Problem.create(grid, start, goal, d), "astar", seed=0, precheck=False)
            if math.isinf(want):
                continue
            assert r.status == Status.SOLVED and r.length == pytest.approx(want, abs=1e-9)
            checked += 1
    assert checked >= 10


def test_only_graphs_that_follow_the_movingai_rule_jump():
    rng = np.random.default_rng(2)
    grid = rng.random((14, 14)) < 0.2
    assert jump_grid(Geometry(grid, 0.0)) is not None
    # at d = 0.5 the dilated squares of (1, 1) and (3, 2) share the edge x = 2, y in [1, 2]:
    # the clearance graph there is not the MovingAI rule on its nodes, so A* does not jump
    grid = np.zeros((5, 5), bool)
    grid[1, 1] = grid[2, 3] = True
    assert jump_grid(Geometry(grid, 0.5)) is None
    geo = Geometry(grid, 0.5)
    free = [(x, y) for x in range(5) for y in range(5) if geo.points_free([(x, y)])[0]]
    assert len(free) >= 10
    for start, goal in zip(free[:5], free[::-1][:5]):
        want = brute_shortest(grid, 0.5, start, goal)
        r = plan(Problem.create(grid, start, goal, 0.5), "astar", seed=0, precheck=False)
        assert r.length == pytest.approx(want, abs=1e-9) if math.isfinite(want) else r.status == Status.NO_PATH_FOUND


def test_plain_kernel_and_jump_points_agree(monkeypatch):
    rng = np.random.default_rng(4)
    for _ in range(10):
        grid = rng.random((25, 30)) < 0.25
        ys, xs = np.nonzero(~grid)
        i, j = rng.choice(len(xs), 2)
        p = Problem.create(grid, (xs[i] + 0.2, ys[i]), (xs[j], ys[j]))
        jumped = plan(p, "astar", seed=0, precheck=False)
        monkeypatch.setattr(astar, "JUMP", False)
        plain = plan(p, "astar", seed=0, precheck=False)
        monkeypatch.setattr(astar, "JUMP", True)
        assert jumped.status == plain.status
        if plain.length is not None:
            assert jumped.length == pytest.approx(plain.length, abs=1e-9)
            assert jumped.evaluations <= plain.evaluations
