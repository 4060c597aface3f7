"""POST /plan with ``robot_radius`` for the point planners (issue 23 item 1, DESIGN §1b), against
a real ``gridplan serve`` on a SQLite file.

Every path is judged by ``tests/planners/disc_reference.py`` (brute-force distances to every
blocked square), and ``exact``'s optimum is compared with that module's tangent-graph optimum,
both written apart from the planners.
"""

from __future__ import annotations

from typing import Any

import httpx
import numpy as np
import pytest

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
    want = reference_disc_optimum(GRID, R, start, goal)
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
    assert res["length"] >= reference_disc_optimum(GRID, R, start, goal) - 1e-9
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
    assert res["optimum"] == pytest.approx(reference_disc_optimum(GRID, R, start, goal), abs=1e-6)
    assert res["optimum_m"] == pytest.approx(res["optimum"] * res_m)
    assert res["cost"] >= res["length"] and path_free(GRID, R, res["path"])


def test_bad_round_robot_requests_are_refused_and_store_nothing(client: httpx.Client) -> None:
    before = job_count(client)
    grid = {"grid": GRID.astype(int).tolist()}
    base = {"map": grid, "start": [2, 2], "goal": [24, 15], "algorithm": "exact"}
    assert_problem(client.post("/plan", json={**base, "robot_radius": -1}), 422, "invalid_radius")
    assert_problem(client.post("/plan", json={**base, "robot_radius": "x"}), 422, "invalid_radius")
    assert_problem(client.post("/plan", json={**base, "robot_radius": 1, "clearance": 0.5}), 422, "invalid_parameter")
    assert_problem(client.post("/plan", json={**base, "robot_radius": 1, "goal_tolerance": 1}), 422, "unsupported_parameter")
    assert_problem(client.post("/plan", json={**base, "robot_radius": 1, "algorithm": "mpso"}), 422, "unsupported_parameter")
    assert_problem(client.post("/plan", json={**base, "robot_radius": 20}), 422, "robot_does_not_fit")
    # a free pose at distance >= r is never refused; one closer than r is start_blocked
    assert_problem(client.post("/plan", json={**base, "start": [5.0, 8.0], "robot_radius": 1.2}), 422, "start_blocked")
    assert job_count(client) == before
