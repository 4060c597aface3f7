"""Theta*'s cheaper parts: the integer walk at integer clearance, Lazy Theta*'s repairs, the work budget."""

from __future__ import annotations

import numpy as np
import pytest

from planners import Problem, Status, plan
from planners.geometry import Geometry
from planners.grid import thetastar
from planners.grid.thetastar import LineOfSight, los_d0, walk_grid


def random_grid(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    return rng.random((h, w)) < rng.uniform(0.02, 0.2)


@pytest.mark.parametrize("d", [1.0, 2.0])
def test_integer_walk_is_exact_at_integer_clearance(d):
    """Centre-to-centre segments: the walk on walk_grid's cells equals the exact test."""
    rng = np.random.default_rng(int(d) + 40)
    checked = feasible = 0
    for _ in range(30):
        h, w = (int(v) for v in rng.integers(2 * int(d) + 3, 30, 2))
        grid = random_grid(rng, h, w)
        geo = Geometry(grid, d)
        blocked = walk_grid(geo)
        assert blocked is not None
        cells = np.argwhere(blocked == 0)[:, ::-1]
        if len(cells) < 2:
            continue
        # every unblocked walk cell is a free centre and every blocked one is not
        centres = np.argwhere(np.ones_like(grid))[:, ::-1].astype(float)
        assert np.array_equal(geo.points_free(centres), blocked[centres[:, 1].astype(int), centres[:, 0].astype(int)] == 0)
        p0 = cells[rng.integers(0, len(cells), 300)]
        p, q = p0, cells[rng.integers(0, len(cells), 300)]
        k = rng.integers(1, 5, 300)  # plus segments through corners (slopes 1 and 1/2)
        for sx, sy in ((1, 1), (2, 1), (-1, 2)):
            q2 = p0 + np.column_stack([sx * k, sy * k])
            ok = (q2[:, 0] >= 0) & (q2[:, 0] < w) & (q2[:, 1] >= 0) & (q2[:, 1] < h)
            ok[ok] &= blocked[q2[ok, 1], q2[ok, 0]] == 0
            p, q = np.vstack([p, p0[ok]]), np.vstack([q, q2[ok]])
        want = geo.segments_free(p.astype(float), q.astype(float))
        got = np.array([los_d0(int(a[0]), int(a[1]), int(b[0]), int(b[1]), blocked) for a, b in zip(p, q)])
        assert np.array_equal(got, want), (d, p[got != want][:3], q[got != want][:3])
        checked += len(p)
        feasible += int(want.sum())
    assert checked > 5000 and 0.1 < feasible / checked < 0.95


def test_no_walk_where_the_lines_are_not_cell_edges():
    grid = np.zeros((12, 12), bool)
    grid[5, 5] = True
    assert walk_grid(Geometry(grid, 0.3)) is None and walk_grid(Geometry(grid, 1.5)) is None
    assert np.array_equal(walk_grid(Geometry(grid, 0.0)), grid.astype(np.uint8))
    assert not LineOfSight.of(Geometry(grid, 0.3)).fast and LineOfSight.of(Geometry(grid, 2.0)).fast


@pytest.mark.parametrize("d", [1.0, 2.0])
def test_never_longer_than_astar_at_integer_clearance(d):
    """Feasibility is plan()'s exact re-check (SOLVED); the independent checker needs d off multiples of ½."""
    rng = np.random.default_rng(int(d) + 50)
    compared = shorter = 0
    for _ in range(25):
        grid = rng.random((24, 30)) < 0.06
        geo = Geometry(grid, d)
        free = np.argwhere(~grid)[:, ::-1].astype(float)
        free = free[geo.points_free(free)]
        if len(free) < 2:
            continue
        a, b = free[rng.choice(len(free), 2, replace=False)]
        p = Problem.create(grid, tuple(a), tuple(b), d)
        ra, rt = plan(p, "astar", seed=0), plan(p, "thetastar", seed=0)
        assert rt.status == ra.status
        if ra.status == Status.SOLVED:
            assert rt.length <= ra.length + 1e-9 and rt.feasible
            compared += 1
            shorter += rt.length < ra.length - 1e-6
    assert compared >= 10 and shorter >= compared // 2


def comb() -> np.ndarray:
    """Walls from alternate sides: every path zigzags, so many trusted links are hidden."""
    grid = np.zeros((21, 41), bool)
    for x in range(2, 40, 3):
        if (x // 3) % 2:
            grid[0:17, x] = True
        else:
            grid[4:21, x] = True
    return grid


def test_lazy_repairs_around_a_comb(path_checker):
    grid = comb()
    p = Problem.create(grid, (0, 0), (40, 20))
    ra, rt = plan(p, "astar", seed=0), plan(p, "thetastar", seed=0)
    assert ra.status == rt.status == Status.SOLVED
    assert rt.length <= ra.length + 1e-9 and path_checker(grid, rt.path)
    assert rt.message is None  # Theta* itself, not the fallback


def test_work_budget_falls_back_to_a_shortcut_astar_path(monkeypatch, path_checker):
    grid = comb()
    p = Problem.create(grid, (0, 0), (40, 20))
    full = plan(p, "thetastar", seed=0)
    monkeypatch.setattr(thetastar, "WORK_BUDGET_MIN", 10)
    monkeypatch.setattr(thetastar, "WORK_BUDGET_PER_CELL", 0.0)
    cut = plan(p, "thetastar", seed=0)
    ra = plan(p, "astar", seed=0)
    assert full.status == cut.status == ra.status == Status.SOLVED
    assert full.message is None and "budget" in (cut.message or "")
    assert cut.length <= ra.length + 1e-9 and path_checker(grid, cut.path)
