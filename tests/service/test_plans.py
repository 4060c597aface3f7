"""``POST /plans``: many pairs on one map in one job (the second job kind, on the kinds' seam).

In process, on SQLite and PostgreSQL. Lengths are checked against the MovingAI ``.scen``
optima (an outside answer), and every pair against the same pair asked alone by ``POST /plan``.
"""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from planners.formats.movingai import load_scen
from tests.support import InProcessServer, assert_problem, job_count

MOVINGAI = Path(__file__).resolve().parents[3] / "shared" / "data" / "movingai"
ENV1 = {"preset": "paper-env1"}


@pytest.fixture
def client(app_client: httpx.Client) -> httpx.Client:
    return app_client


@pytest.mark.skipif(not (MOVINGAI / "arena.map").is_file(), reason="shared MovingAI data not present")
def test_astar_pairs_equal_the_scen_optima_in_order(client: httpx.Client) -> None:
    stored = client.post("/maps", json={"format": "movingai", "text": (MOVINGAI / "arena.map").read_text()})
    assert stored.status_code in (200, 201), stored.text
    lines = load_scen(MOVINGAI / "arena.map.scen")[::7][:40]
    body = {
        "map": {"id": stored.json()["id"]},
        "pairs": [{"start": list(ln.start), "goal": list(ln.goal)} for ln in lines],
        "algorithm": "astar",
    }
    job = client.post("/plans", json=body, params={"wait": 60}).json()
    assert job["kind"] == "plans" and job["status"] == "succeeded" and job["pairs"] == len(lines), job
    for ln, res in zip(lines, job["results"], strict=True):
        assert res["feasible"] and res["path"][0] == list(ln.start) and res["path"][-1] == list(ln.goal)
        assert abs(res["length"] - ln.optimal_length) < 5e-4, (ln, res["length"])


def test_each_pair_is_the_plan_of_that_pair_alone(client: httpx.Client) -> None:
    pairs = [([1, 1], [22, 30]), ([2, 5], [20, 3]), ([10, 10], [1, 28]), ([22, 30], [1, 1])]
    body = {"map": ENV1, "pairs": [{"start": s, "goal": g} for s, g in pairs]}
    batch = client.post("/plans", json=body, params={"wait": 30}).json()
    assert batch["status"] == "succeeded", batch
    for (s, g), res in zip(pairs, batch["results"], strict=True):
        alone = client.post("/plan", json={"map": ENV1, "start": s, "goal": g, "algorithm": "exact"}).json()
        assert res["proven_optimal"] and res["planner_status"] == alone["result"]["planner_status"]
        assert res["length"] == pytest.approx(alone["result"]["length"], abs=1e-9)
        assert res["path"] == alone["result"]["path"]
    # the job reads back the same, lists with its kind, and has no picture
    again = client.get(f"/jobs/{batch['id']}").json()
    assert again == batch
    listed = client.get("/jobs", params={"limit": 500}).json()["items"]
    assert {"plan", "plans"} <= {j["kind"] for j in listed}
    assert_problem(client.get(f"/jobs/{batch['id']}/image.svg"), 404, "not_found")


def test_a_pair_with_no_path_is_an_answer_and_the_job_succeeds(client: httpx.Client) -> None:
    closed = client.get("/presets/paper-env1-closed").json()
    body = {
        "map": {"preset": "paper-env1-closed"},
        "pairs": [{"start": closed["start"], "goal": closed["goal"]}, {"start": closed["start"], "goal": closed["start"]}],
    }
    job = client.post("/plans", json=body, params={"wait": 30}).json()
    assert job["status"] == "succeeded", job
    first, second = job["results"]
    assert first["path"] is None and first["error"]["code"] == "closed_environment", first
    assert second["feasible"] and second["length"] == 0.0, second


@pytest.mark.parametrize(
    ("pairs", "status", "code", "pair"),
    [
        ([], 422, "invalid_parameter", None),
        ([{"start": [1, 1]}], 422, "invalid_parameter", None),
        ([{"start": [1, 1], "goal": [22, 30]}] * 1001, 422, "invalid_parameter", None),
        ([{"start": [1, 1], "goal": [22, 30]}, {"start": [99, 1], "goal": [22, 30]}], 422, "start_out_of_bounds", 1),
        ([{"start": [1, 1], "goal": [22, 30]}] * 3 + [{"start": [1, 1], "goal": [1, -9]}], 422, "goal_out_of_bounds", 3),
    ],
)
def test_bad_pairs_are_refused_with_a_code_and_store_nothing(
    client: httpx.Client, pairs: list[dict[str, list[int]]], status: int, code: str, pair: int | None
) -> None:
    before = job_count(client)
    body = assert_problem(client.post("/plans", json={"map": ENV1, "pairs": pairs}), status, code)
    if pair is not None:
        assert body["details"]["pair"] == pair, body
    assert job_count(client) == before


def test_a_blocked_point_names_its_pair(client: httpx.Client) -> None:
    grid = [[0, 0, 0], [0, 1, 0], [0, 0, 0]]
    pairs = [{"start": [0, 0], "goal": [2, 2]}, {"start": [0, 0], "goal": [1, 1]}]
    body = assert_problem(client.post("/plans", json={"map": {"grid": grid}, "pairs": pairs}), 422, "goal_blocked")
    assert body["details"]["pair"] == 1


def test_a_retry_with_the_same_key_is_the_same_job(client: httpx.Client) -> None:
    body = {"map": ENV1, "pairs": [{"start": [1, 1], "goal": [22, 30]}]}
    headers = {"Idempotency-Key": "plans-retry-1"}
    first = client.post("/plans", json=body, headers=headers).json()
    again = client.post("/plans", json=body, headers=headers).json()
    assert first["id"] == again["id"] and again["status"] == "succeeded"


def test_the_python_client_plans_a_batch(app_server: InProcessServer) -> None:
    from service.client import Client

    with Client(app_server.base_url, transport=app_server.transport()) as gp:
        job = gp.plans({"map": ENV1, "pairs": [{"start": [1, 1], "goal": [22, 30]}]}, wait=30)
    assert job.kind == "plans" and job.status == "succeeded" and job.results is not None
    assert job.results[0].proven_optimal
