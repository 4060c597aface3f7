"""POST /plan with ``robot_radius`` for the point planners (issue 23 item 1, DESIGN §1b), against
a real ``gridplan serve`` on a SQLite file.

Every path is judged by ``tests/planners/disc_reference.py`` (brute-force distances to every
blocked square), and ``exact``'s optimum is compared with that module's tangent-graph optimum,
both written apart from the planners.
"""

from __future__ import annotations

import functools
from typing import Any

import httpx
import numpy as np
import pytest

from planners.formats.presets import get_preset
from tests.planners.disc_reference import path_free, reference_disc_optimum
from tests.support import assert_problem, job_count, ros_occupancy


def _room() -> np.ndarray:
    g = np.zeros((18, 26), dtype=bool)
    g[5:13, 6:9] = True
    g[0:7, 15:17] = True
    g[11:18, 15:17] = True
    g[8:10, 20:22] = True
    return g


GRID = _room()
R = 1.2


@functools.cache
def _reference(start: tuple[float, ...], goal: tuple[float, ...]) -> float:
    """The independent optimum, once per pair in this module (a pure-Python tangent graph: seconds a pair)."""
    return reference_disc_optimum(GRID, R, start, goal)


@pytest.fixture(scope="module")
def client(make_module_server: Any) -> Any:
    srv = make_module_server().start()
    with srv.client(timeout=120) as c:
        yield c


def _plan(client: httpx.Client, **body: Any) -> dict[str, Any]:
    r = client.post("/plan", json={"map": {"grid": GRID.astype(int).tolist()}, **body}, params={"wait": 60})
    assert r.status_code == 200, r.text
    job: dict[str, Any] = r.json()
    assert job["status"] == "succeeded", job
    return job


@pytest.mark.parametrize(("start", "goal"), [((2.0, 2.0), (24.0, 15.5)), ((3.5, 15.0), (23.0, 2.0)), ((11.0, 9.0), (24.0, 9.0))])
def test_exact_reports_the_disc_optimum_and_a_feasible_polyline_near_it(client: httpx.Client, start: tuple[float, float],
                                                                         goal: tuple[float, float]) -> None:  # fmt: skip
    job = _plan(client, start=list(start), goal=list(goal), algorithm="exact", robot_radius=R)
    res = job["result"]
    want = _reference(start, goal)
    assert res["optimum"] == pytest.approx(want, abs=1e-6)
    assert path_free(GRID, R, res["path"])
    assert res["optimum"] - 1e-9 <= res["length"] <= res["optimum"] * 1.001
    assert res["arcs"] and all(abs(a[2] - R) < 1e-9 for a in res["arcs"])
    assert res["min_clearance"] >= R - 1e-9
    assert job["request"]["robot_radius"] == R and job["clearance"] == 0.0


@pytest.mark.parametrize("algorithm", ["astar", "thetastar"])
def test_grid_planners_return_disc_feasible_paths(client: httpx.Client, algorithm: str) -> None:
    start, goal = (2.0, 2.0), (24.0, 15.0)
    res = _plan(client, start=list(start), goal=list(goal), algorithm=algorithm, robot_radius=R)["result"]
    assert path_free(GRID, R, res["path"])
    assert res["length"] >= _reference(start, goal) - 1e-9
    assert res["min_clearance"] >= R - 1e-9


def test_a_round_robot_in_metres_with_costs(client: httpx.Client) -> None:
    res_m = 0.05
    body = {"map": ros_occupancy(GRID, res_m, (0.0, 0.0, 0.0)), "units": "metres", "algorithm": "exact",
            "start": [0.125, 0.125], "goal": [1.225, 0.775], "robot_radius": R * res_m,
            "cost": {"inflation_radius": 0.2, "cost_scaling_factor": 10}}  # fmt: skip
    r = client.post("/plan", json=body, params={"wait": 60})
    assert r.status_code == 200, r.text
    res = r.json()["result"]
    start, goal = (0.125 / res_m - 0.5, 0.125 / res_m - 0.5), (1.225 / res_m - 0.5, 0.775 / res_m - 0.5)
    assert res["optimum"] == pytest.approx(_reference(start, goal), abs=1e-6)
    assert res["optimum_m"] == pytest.approx(res["optimum"] * res_m)
    assert res["cost"] >= res["length"] and path_free(GRID, R, res["path"])


def test_bad_round_robot_requests_are_refused_and_store_nothing(client: httpx.Client) -> None:
    before = job_count(client)
    grid = {"grid": GRID.astype(int).tolist()}
    base = {"map": grid, "start": [2, 2], "goal": [24, 15], "algorithm": "exact"}
    assert_problem(client.post("/plan", json={**base, "robot_radius": -1}), 422, "invalid_radius")
    assert_problem(client.post("/plan", json={**base, "robot_radius": "x"}), 422, "invalid_radius")
    assert_problem(client.post("/plan", json={**base, "robot_radius": 1, "clearance": 0.5}), 422, "invalid_parameter")
    assert_problem(client.post("/plan", json={**base, "robot_radius": 1, "algorithm": "mpso"}), 422, "unsupported_parameter")
    assert_problem(client.post("/plan", json={**base, "robot_radius": 20}), 422, "robot_does_not_fit")
    # a free pose at distance >= r is never refused; one closer than r is start_blocked
    assert_problem(client.post("/plan", json={**base, "start": [5.0, 8.0], "robot_radius": 1.2}), 422, "start_blocked")
    assert job_count(client) == before


def _finished(client: httpx.Client, path: str, body: dict[str, Any]) -> dict[str, Any]:
    r = client.post(path, json={"map": {"grid": GRID.astype(int).tolist()}, **body}, params={"wait": 60})
    assert r.status_code == 200, r.text
    job: dict[str, Any] = r.json()
    assert job["status"] == "succeeded", job
    return job


STOPS = [[2.0, 2.0], [24.0, 15.5], [3.5, 15.0], [23.0, 2.0], [11.0, 9.0]]


def _optimum(i: int, j: int) -> float:
    return _reference(tuple(STOPS[i]), tuple(STOPS[j]))


def test_a_round_robots_matrix_is_the_length_of_its_disc_paths(client: httpx.Client) -> None:
    blocked = [7.5, 9.0]  # inside the first block: no disc fits
    job = _finished(client, "/matrix", {"points": [*STOPS, blocked], "robot_radius": R, "paths": True})
    res = job["result"]
    assert job["robot_radius"] == R
    n = len(STOPS)
    for i in range(n):
        for j in range(n):
            d, path = res["distances"][i][j], res["paths"][i][j]
            if i == j:
                assert d == 0.0
                continue
            assert path_free(GRID, R, path) and path[0] == STOPS[i] and path[-1] == STOPS[j]
            assert d == pytest.approx(res["distances"][j][i], abs=1e-9)
            if {i, j} in ({0, 1}, {2, 3}):  # the reference is a pure-Python tangent graph: ~5-20 s a pair
                want = _optimum(min(i, j), max(i, j))
                assert want - 1e-6 <= d <= want * 1.001, (i, j, d, want)  # the polyline around the optimum's arcs
    assert res["distances"][0][n] is None
    assert {(u["source"], u["target"], u["reason"]) for u in res["unreachable"] if u["source"] == 0} == {(0, n, "target_blocked")}


def test_a_round_robots_tour_drives_disc_feasible_legs(client: httpx.Client) -> None:
    body = {"start": STOPS[0], "waypoints": STOPS[1:], "robot_radius": R}
    fixed = _finished(client, "/tour", body)["result"]
    best = _finished(client, "/tour", {**body, "order": "optimize"})["result"]
    for tour in (fixed, best):
        assert all(path_free(GRID, R, leg["path"]) for leg in tour["legs"])
    assert best["length"] <= fixed["length"] + 1e-9 and best["proven_optimal"]


def test_a_round_robots_batch_plans_every_pair_for_the_disc(client: httpx.Client) -> None:
    pairs = [{"start": STOPS[i], "goal": STOPS[i + 1]} for i in range(len(STOPS) - 1)]
    job = _finished(client, "/plans", {"pairs": pairs, "robot_radius": R})
    for k, (pair, got) in enumerate(zip(pairs, job["results"], strict=True)):
        assert path_free(GRID, R, got["path"]) and got["path"][0] == pair["start"] and got["path"][-1] == pair["goal"]
        if k == 0:
            assert got["length"] >= _optimum(0, 1) - 1e-6
    before = job_count(client)
    bad = client.post("/plans", json={"map": {"grid": GRID.astype(int).tolist()}, "robot_radius": R,
                                      "pairs": [*pairs, {"start": [7.0, 4.3], "goal": [2.0, 2.0]}]})  # fmt: skip
    assert assert_problem(bad, 422, "start_blocked")["details"]["pair"] == len(pairs)
    for path, extra, code in (("/matrix", {"points": STOPS, "clearance": 0.5}, "invalid_parameter"),
                              ("/matrix", {"points": STOPS, "algorithm": "astar"}, "unsupported_parameter"),
                              ("/tour", {"start": STOPS[0], "waypoints": STOPS[1:], "robot_radius": 20}, "robot_does_not_fit"),
                              ("/plans", {"pairs": pairs, "algorithm": "mpso"}, "unsupported_parameter")):  # fmt: skip
        radius = {} if "robot_radius" in extra else {"robot_radius": R}
        r = client.post(path, json={"map": {"grid": GRID.astype(int).tolist()}, **radius, **extra})
        assert_problem(r, 422, code)
    assert job_count(client) == before


def test_a_round_robot_on_a_stored_map_and_a_preset(client: httpx.Client) -> None:
    stored = client.post("/maps", json={"grid": GRID.astype(int).tolist()}).json()["id"]
    for ref in ({"id": stored}, {"preset": "paper-env1"}):
        start, goal = ([2.0, 2.0], [24.0, 15.5]) if "id" in ref else ([1.0, 1.0], [22.0, 30.0])
        r = client.post("/plan", json={"map": ref, "start": start, "goal": goal, "algorithm": "exact", "robot_radius": 0.3},
                        params={"wait": 60})  # fmt: skip
        assert r.status_code == 200, r.text
        grid = GRID if "id" in ref else get_preset("paper-env1").grid
        assert path_free(grid, 0.3, r.json()["result"]["path"])


def test_a_tolerance_moves_a_round_robots_start_to_the_nearest_point_it_fits(client: httpx.Client) -> None:
    """[5.0, 8.0] is 1 cell from the first block, closer than R: the start moves to the nearest point a disc of R
    fits, which no point of a fine sample of free points (judged by the independent checker) beats."""
    from tests.planners.disc_reference import points_free

    asked = [5.0, 8.0]
    job = _plan(client, start=asked, goal=[24.0, 15.0], algorithm="exact", robot_radius=R, start_tolerance=2.0)
    start = job["result"]["path"][0]
    moved = float(np.hypot(start[0] - asked[0], start[1] - asked[1]))
    assert 0 < moved <= 2.0 and bool(points_free(GRID, R, [start])[0])
    assert path_free(GRID, R, job["result"]["path"])
    xs, ys = np.meshgrid(np.linspace(asked[0] - 2, asked[0] + 2, 161), np.linspace(asked[1] - 2, asked[1] + 2, 161))
    samples = np.column_stack([xs.ravel(), ys.ravel()])
    free = samples[points_free(GRID, R, samples)]
    assert np.hypot(free[:, 0] - asked[0], free[:, 1] - asked[1]).min() >= moved - 1e-9
    short = client.post("/plan", json={"map": {"grid": GRID.astype(int).tolist()}, "start": asked, "goal": [24.0, 15.0],
                                       "algorithm": "exact", "robot_radius": R, "start_tolerance": moved / 2})  # fmt: skip
    body = assert_problem(short, 422, "start_blocked")
    assert body["details"]["nearest_feasible_distance"] == pytest.approx(moved, abs=1e-9)
