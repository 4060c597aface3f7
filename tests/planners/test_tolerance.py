"""Nearest feasible point (goal/start tolerance): hand-computed cases and a brute-force check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planners.geometry import Geometry
from planners.tolerance import blocking_cells, nearest_feasible


def _grid(h: int, w: int, blocked: list[tuple[int, int]]) -> np.ndarray:
    g = np.zeros((h, w), dtype=bool)
    for x, y in blocked:
        g[y, x] = True
    return g


def test_goal_in_a_wall_cell_goes_to_its_nearest_edge() -> None:
    geo = Geometry(_grid(5, 5, [(2, 2)]), 0.0)
    near = nearest_feasible(geo, (2.0, 2.0))
    assert near is not None and near.distance == pytest.approx(0.5)  # the centre is 0.5 from each side
    near = nearest_feasible(geo, (2.2, 2.1))
    assert near is not None
    assert near.point == pytest.approx((2.5, 2.1)) and near.distance == pytest.approx(0.3)


@pytest.mark.parametrize(
    ("point", "expected", "distance"),
    [
        ((2.9, 2.9), (2.9, 3.0), 0.1),  # the dilated square [1, 3]^2: nearest side y = 3
        ((2.0, 1.2), (2.0, 1.0), 0.2),
        ((1.3, 2.5), (1.0, 2.5), 0.3),
    ],
)
def test_goal_in_the_inflation_goes_to_the_dilated_edge(point, expected, distance) -> None:
    geo = Geometry(_grid(5, 5, [(2, 2)]), 0.5)
    near = nearest_feasible(geo, point)
    assert near is not None
    assert near.point == pytest.approx(expected) and near.distance == pytest.approx(distance)


def test_start_in_the_inflation_of_the_map_edge() -> None:
    geo = Geometry(_grid(5, 5, []), 0.5)  # bounds shrink to [0, 4]^2
    near = nearest_feasible(geo, (-0.3, 2.0))
    assert near is not None and near.point == pytest.approx((0.0, 2.0)) and near.distance == pytest.approx(0.3)


def test_goal_nearest_to_what_the_start_reaches() -> None:
    # a full wall at x = 2 splits the map; the goal at (2.2, 2) is 0.3 from the right side
    # but the start is on the left: restricted to its component, (1.5, 2) at 0.7
    geo = Geometry(_grid(5, 5, [(2, y) for y in range(5)]), 0.0)
    anywhere = nearest_feasible(geo, (2.2, 2.0))
    assert anywhere is not None and anywhere.point == pytest.approx((2.5, 2.0))
    left = nearest_feasible(geo, (2.2, 2.0), component=geo.component((0.0, 2.0)))
    assert left is not None and left.point == pytest.approx((1.5, 2.0)) and left.distance == pytest.approx(0.7)


def test_pinch_point_is_left_by_a_nudge() -> None:
    geo = Geometry(_grid(4, 4, [(1, 1), (2, 2)]), 0.0)
    assert not geo.points_free(np.array([(1.5, 1.5)]))[0]  # two diagonal blocks meet there
    near = nearest_feasible(geo, (1.5, 1.5))
    assert near is not None and near.distance < 1e-5
    assert geo.points_free(np.array([near.point]))[0]


def test_nothing_feasible() -> None:
    geo = Geometry(np.ones((3, 3), dtype=bool), 0.0)
    assert nearest_feasible(geo, (1.0, 1.0)) is None


def test_far_answers_come_from_growing_windows() -> None:
    # a 200 x 200 block with one free cell at its corner (199, 199): from (0, 0) the nearest
    # feasible point is that cell's lower-left corner (198.5, 198.5)
    g = np.ones((200, 200), dtype=bool)
    g[199, 199] = False
    near = nearest_feasible(Geometry(g, 0.0), (0.0, 0.0))
    assert near is not None and near.point == pytest.approx((198.5, 198.5))
    assert near.distance == pytest.approx(math.hypot(198.5, 198.5))


@pytest.mark.parametrize("seed", range(6))
def test_brute_force_agrees(seed: int) -> None:
    """No sampled feasible point is nearer than the answer, and the answer is feasible."""
    rng = np.random.default_rng(seed)
    g = rng.random((9, 9)) < 0.35
    d = [0.0, 0.25, 0.4][seed % 3]
    geo = Geometry(g, d)
    step = 0.02
    xs = np.arange(-0.5, 8.5 + 1e-9, step)
    xx, yy = np.meshgrid(xs, xs)
    samples = np.column_stack((xx.ravel(), yy.ravel()))
    free = samples[geo.points_free(samples) & geo.in_bounds(samples)]
    for _ in range(15):
        p = rng.uniform(-0.5, 8.5, size=2)
        near = nearest_feasible(geo, (float(p[0]), float(p[1])))
        if len(free) == 0:
            continue
        best = float(np.hypot(*(free - p).T).min())
        assert near is not None
        assert geo.points_free(np.array([near.point]))[0] and geo.in_bounds(np.array([near.point]))[0]
        assert near.distance <= best + 1e-9  # never worse than a sample
        assert near.distance >= best - step * math.sqrt(2)  # and the samples come within a step of it


def test_blocking_cells_names_the_dilated_squares_holding_a_point() -> None:
    g = _grid(5, 5, [(2, 2), (3, 2)])
    assert blocking_cells(g, 0.0, (2.0, 2.0)).tolist() == [[2, 2]]
    assert sorted(blocking_cells(g, 0.6, (2.5, 1.0)).tolist()) == [[2, 2], [3, 2]]
    assert blocking_cells(g, 0.0, (0.0, 0.0)).tolist() == []


def test_max_distance_bounds_the_search() -> None:
    geo = Geometry(_grid(5, 5, [(2, 2)]), 0.5)
    assert nearest_feasible(geo, (2.0, 2.0), max_distance=0.99) is None  # the nearest side is 1.0 away
    near = nearest_feasible(geo, (2.0, 2.0), max_distance=1.0)
    assert near is not None and near.distance == pytest.approx(1.0)


def test_blocks_of_rectangles_give_the_same_answer(monkeypatch: pytest.MonkeyPatch) -> None:
    from planners import tolerance

    rng = np.random.default_rng(3)
    geo = Geometry(rng.random((40, 40)) < 0.5, 0.3)
    points = [tuple(p) for p in rng.uniform(0, 39, size=(20, 2))]
    whole = [nearest_feasible(geo, p) for p in points]
    monkeypatch.setattr(tolerance, "_BLOCK_RECTS", 7)
    for p, ref in zip(points, whole, strict=True):
        got = nearest_feasible(geo, p)
        assert got is not None and ref is not None and got.distance == pytest.approx(ref.distance)
