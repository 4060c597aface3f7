"""Landmark bounds for the cost search (:mod:`planners.grid.landmarks`): with the table, A*
still reaches the independent Dijkstra's optimum; the table's distances are that
Dijkstra's; the shrunk bound never exceeds a move's cost; a build stopped between
landmarks goes on at the next search and gives the same answers."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners import Costs, PlanningError, Problem, inflation_layer, plan
from planners.grid import gridgraph as gg
from planners.grid import landmarks
from tests.planners.cost_reference import dijkstra_8, dijkstra_8_all
from tests.planners.reference import reference_path_feasible


@pytest.fixture(autouse=True)
def small_graphs_get_tables(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Tables on every graph (the default builds them from 500,000 nodes up), dropped after each test."""
    monkeypatch.setattr(landmarks, "MIN_NODES", 1)
    landmarks.clear()
    yield
    landmarks.clear()


def _case(seed: int, density: float = 0.25) -> tuple[np.ndarray, Costs, np.random.Generator]:
    rng = np.random.default_rng(seed)
    h, w = rng.integers(4, 18, 2)
    grid = rng.random((h, w)) < density
    return grid, Costs(inflation_layer(grid, robot_radius=0.3, inflation_radius=3.0, cost_scaling_factor=1.0), 2.5), rng


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000))
def test_astar_with_landmarks_reaches_the_reference_optimum(seed: int) -> None:
    grid, costs, rng = _case(seed)
    free = np.argwhere(~grid)
    if len(free) < 2:
        return
    for _ in range(4):
        (sy, sx), (ty, tx) = free[rng.choice(len(free), 2, replace=False)]
        ref = dijkstra_8(grid, costs.factors, (int(sx), int(sy)), (int(tx), int(ty)))
        res = plan(Problem.create(grid, (int(sx), int(sy)), (int(tx), int(ty))), "astar", costs=costs)
        assert res.ok == math.isfinite(ref)
        if res.ok:
            assert res.cost == pytest.approx(ref, abs=1e-9)
    geo = Problem.create(grid, tuple(free[0][::-1].tolist()), tuple(free[-1][::-1].tolist())).geometry
    valid, mask = gg.graph_moves(geo)
    assert isinstance(landmarks.landmarks_for(geo, valid, mask, grid.shape[1], costs.factors), landmarks.Landmarks)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_the_table_holds_reference_distances_and_its_bound_never_exceeds_a_move(seed: int) -> None:
    grid, costs, _ = _case(seed, 0.2)
    free = np.argwhere(~grid)
    if len(free) < 2:
        return
    w = grid.shape[1]
    geo = Problem.create(grid, (int(free[0][1]), int(free[0][0])), (int(free[-1][1]), int(free[-1][0]))).geometry
    valid, mask = gg.graph_moves(geo)
    table = landmarks.landmarks_for(geo, valid, mask, w, costs.factors)
    assert isinstance(table, landmarks.Landmarks)
    for k, node in enumerate(table.nodes.tolist()):
        ref = dijkstra_8_all(grid, costs.factors, (node % w, node // w))
        for y, x in free:
            assert table.table[y * w + x, k] == pytest.approx(ref.get((int(x), int(y)), 0.0), rel=1e-6)
    # every move of the graph: the shrunk bound drops by no more than the move costs
    f = costs.factors.ravel()
    for u in np.flatnonzero(valid).tolist():
        for k in range(8):
            if (int(mask[u]) >> k) & 1:
                v = u + int(gg.DX[k]) + int(gg.DY[k]) * w
                move = float(gg.COST[k]) * 0.5 * (f[u] + f[v])
                drop = np.abs(table.table[u].astype(np.float64) - table.table[v]).max() * table.shrink
                assert drop <= move + 1e-12


def test_a_build_stopped_between_landmarks_goes_on_and_answers_the_same() -> None:
    grid, costs, rng = _case(7, 0.15)
    free = np.argwhere(~grid)
    pairs = [tuple(map(tuple, free[rng.choice(len(free), 2, replace=False)][:, ::-1].tolist())) for _ in range(8)]
    whole = [plan(Problem.create(grid, a, b), "astar", costs=costs) for a, b in pairs]
    landmarks.clear()
    geo = Problem.create(grid, pairs[0][0], pairs[0][1]).geometry
    valid, mask = gg.graph_moves(geo)
    calls = iter(range(100))
    stopped = landmarks.landmarks_for(geo, valid, mask, grid.shape[1], costs.factors, lambda: "deadline" if next(calls) == 3 else None)
    assert stopped == "deadline"
    again = [plan(Problem.create(grid, a, b), "astar", costs=costs) for a, b in pairs]
    assert [r.cost for r in again] == [r.cost for r in whole]
    assert [r.path.tolist() for r in again] == [r.path.tolist() for r in whole]  # the same table, so the same ties


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0.0, 0.3, 1.2]))
def test_thetastar_and_off_centre_ends_keep_their_costs_with_the_table(seed: int, clearance: float) -> None:
    grid, costs, rng = _case(seed, 0.2)
    free = np.argwhere(~grid)
    if len(free) < 2:
        return
    (sy, sx), (ty, tx) = free[rng.choice(len(free), 2, replace=False)]
    off = rng.uniform(-0.45, 0.45, 4)
    try:
        problem = Problem.create(grid, (sx + off[0], sy + off[1]), (tx + off[2], ty + off[3]), clearance)
    except PlanningError:  # an endpoint inside the clearance
        return
    with_table = plan(problem, "astar", costs=costs), plan(problem, "thetastar", costs=costs)
    old = landmarks.MIN_NODES
    landmarks.MIN_NODES = 10**12
    try:
        without = plan(problem, "astar", costs=costs)
    finally:
        landmarks.MIN_NODES = old
    assert with_table[0].ok == without.ok == with_table[1].ok
    if without.ok:
        assert with_table[0].cost == pytest.approx(without.cost, abs=1e-9)
        assert with_table[1].cost <= with_table[0].cost + 1e-9
        assert reference_path_feasible(grid, with_table[1].path, clearance)
