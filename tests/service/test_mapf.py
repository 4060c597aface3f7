"""``POST /mapf``: collision-free paths for many agents, on the kinds' seam.

In process, on SQLite and PostgreSQL. Every answer is checked by the independent validator of
the planner tests (``tests/planners/mapf_reference.py``), costs against their lower bounds, and
``cbs``'s proven optimum against the brute force on a tiny instance.
"""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from service.client import Client
from tests.planners.mapf_reference import brute_force_soc, check, soc
from tests.support import InProcessServer, assert_problem, job_count

MAPF = Path(__file__).resolve().parents[3] / "shared" / "data" / "mapf"
ENV1 = {"preset": "paper-env1"}
TINY = [[0, 0, 0, 0], [0, 1, 1, 0], [0, 0, 0, 0]]


@pytest.fixture
def client(app_client: httpx.Client) -> httpx.Client:
    return app_client


def test_two_agents_swap_without_colliding(client: httpx.Client) -> None:
    agents = [{"start": [0, 0], "goal": [3, 2]}, {"start": [3, 2], "goal": [0, 0]}]
    job = client.post("/mapf", json={"map": {"grid": TINY}, "agents": agents, "solver": "cbs"}, params={"wait": 30}).json()
    assert job["kind"] == "mapf" and job["status"] == "succeeded", job
    res = job["result"]
    starts, goals = [a["start"] for a in agents], [a["goal"] for a in agents]
    grid = [[bool(c) for c in row] for row in TINY]
    assert check(grid, starts, goals, res["paths"]) == []
    assert res["proven_optimal"] and res["sum_of_costs"] == soc(goals, res["paths"])
    assert res["sum_of_costs"] == brute_force_soc(grid, starts, goals)
    assert res["sum_of_costs"] >= res["sum_of_costs_lower_bound"] and res["makespan"] >= res["makespan_lower_bound"]
    assert client.get(f"/jobs/{job['id']}").json() == job
    assert "mapf" in {j["kind"] for j in client.get("/jobs", params={"limit": 500}).json()["items"]}


@pytest.mark.skipif(not (MAPF / "random-32-32-20.map").is_file(), reason="shared MAPF data not present")
@pytest.mark.parametrize(("solver", "agents"), [("lacam", 100), ("cbs", 12)])
def test_a_movingai_scen_upload_is_solved_and_valid(client: httpx.Client, solver: str, agents: int) -> None:
    from planners.formats.movingai import parse_map, parse_scen

    text = (MAPF / "random-32-32-20.map").read_text()
    scen = (MAPF / "random-32-32-20-random-1.scen").read_text()
    stored = client.post("/maps", json={"format": "movingai", "text": text}).json()
    body = {"map": {"id": stored["id"]}, "scen": scen, "agents": agents, "solver": solver, "timeout_s": 30}
    job = client.post("/mapf", json=body, params={"wait": 40}).json()
    assert job["status"] == "succeeded" and job["agents"] == agents, job
    lines = parse_scen(scen)[:agents]
    grid = parse_map(text).tolist()
    starts = [[int(ln.start[0]), int(ln.start[1])] for ln in lines]
    goals = [[int(ln.goal[0]), int(ln.goal[1])] for ln in lines]
    res = job["result"]
    assert check(grid, starts, goals, res["paths"]) == []
    assert res["sum_of_costs"] == soc(goals, res["paths"]) >= res["sum_of_costs_lower_bound"]
    if solver == "cbs":
        assert res["proven_optimal"]


@pytest.mark.parametrize(
    ("body", "code"),
    [
        ({"agents": [{"start": [0, 0], "goal": [3, 0]}, {"start": [0, 0], "goal": [3, 2]}]}, "duplicate_start"),
        ({"agents": [{"start": [0, 0], "goal": [3, 0]}, {"start": [0, 2], "goal": [3, 0]}]}, "duplicate_goal"),
        ({"agents": [{"start": [1, 1], "goal": [3, 0]}]}, "start_blocked"),
        ({"agents": [{"start": [0, 0], "goal": [9, 0]}]}, "point_out_of_bounds"),
        ({"agents": [{"start": [0.5, 0], "goal": [3, 0]}]}, "invalid_parameter"),
        ({"agents": 3}, "invalid_parameter"),
        ({"agents": []}, "invalid_parameter"),
        ({"agents": [{"start": [0, 0], "goal": [3, 0]}], "solver": "magic"}, "invalid_parameter"),
    ],
)
def test_bad_input_gets_a_code_and_stores_nothing(client: httpx.Client, body: dict, code: str) -> None:
    before = job_count(client)
    assert_problem(client.post("/mapf", json={"map": {"grid": TINY}, **body}), 422, code)
    assert job_count(client) == before


def test_more_agents_than_free_cells_is_refused(client: httpx.Client) -> None:
    grid = [[0, 0], [0, 1]]
    agents = [{"start": [0, 0], "goal": [1, 0]}, {"start": [1, 0], "goal": [0, 1]}, {"start": [0, 1], "goal": [0, 0]},
              {"start": [0, 0], "goal": [0, 1]}]  # fmt: skip
    problem = assert_problem(client.post("/mapf", json={"map": {"grid": grid}, "agents": agents}), 422, "too_many_agents")
    assert problem["details"] == {"agents": 4, "free_cells": 3}, problem


def test_a_goal_its_start_cannot_reach_is_refused(client: httpx.Client) -> None:
    walled = [[0, 1, 0], [0, 1, 0]]
    assert_problem(client.post("/mapf", json={"map": {"grid": walled}, "agents": [{"start": [0, 0], "goal": [2, 0]}]}),
                   422, "goal_unreachable")  # fmt: skip


def test_the_python_client_solves_agents(app_server: InProcessServer) -> None:
    with Client(app_server.base_url, transport=app_server.transport()) as c:
        job = c.mapf({"map": {"grid": TINY}, "agents": [{"start": [0, 0], "goal": [3, 0]}]}, wait=30)
    assert job.status == "succeeded" and job.result is not None and job.result.paths[0][-1] == (3, 0), job
