"""Every route of the live service over HTTP: 200/201/202/404/409/422 paths and cancel."""

from __future__ import annotations

import math
import re
import time

import httpx
import pytest

from tests.support import (
    LONG_JOB,
    PROBLEM_JSON,
    assert_problem,
    polyline_length,
    wait_running,
    wait_terminal,
)


@pytest.fixture
def client(app_client: httpx.Client) -> httpx.Client:
    """This module's tests run in process (``tests/support.py``), on SQLite and PostgreSQL."""
    return app_client


# 3 x 4 map with a 2-cell wall in the middle row: from (0, 1) to (3, 1) a path must pass
# the wall's corners at y = 0.5 (or 1.5). Hand-computed optimum: two diagonals of
# length sqrt(0.5) from the endpoints to the corners, and 2 along the wall.
WALL = [[0, 0, 0, 0], [0, 1, 1, 0], [0, 0, 0, 0]]
ACROSS_WALL = {"start": [0, 1], "goal": [3, 1]}
WALL_OPT = 2 + 2 * math.sqrt(0.5)
# The 8-connected optimum without corner cutting: every diagonal move next to the wall
# needs a wall cell free, so A* goes up 1, along 3, down 1.
WALL_8CONN = 5.0


def test_healthz(client: httpx.Client) -> None:
    r = client.get("/healthz")
    assert r.status_code == 200 and r.json() == {"status": "ok"}


def test_readyz_reports_database_and_pool(client: httpx.Client) -> None:
    body = client.get("/readyz").json()
    assert body["status"] == "ready" and body["database"] is True
    assert body["pool"]["size"] == 2 and body["pool"]["ready_workers"] == 2


def test_presets_match_the_design_table(client: httpx.Client) -> None:
    presets = {p["name"]: p for p in client.get("/presets").json()}
    assert set(presets) == {
        "paper-env1",
        "paper-env2",
        "paper-env1-closed",
        "paper-env2-closed",
    }
    env1 = presets["paper-env1"]
    assert (env1["width"], env1["height"], env1["blocked_cells"]) == (23, 31, 76)
    assert env1["start"] == [1, 1] and env1["goal"] == [22, 30]
    assert 35.81 <= env1["exact_length"] <= 36.68
    assert re.fullmatch(r"[0-9a-f]{64}", env1["map_id"])
    assert presets["paper-env1-closed"]["exact_length"] is None
    assert client.get("/presets/paper-env2").json()["width"] == 20
    assert_problem(client.get("/presets/nope"), 404, "not_found")
    # the preset's grid is stored like any other map
    stored = client.get(f"/maps/{env1['map_id']}").json()
    assert sum(map(sum, stored["grid"])) == 76


def test_algorithms_list_params_schemas(client: httpx.Client) -> None:
    algos = {a["name"]: a for a in client.get("/algorithms").json()}
    assert set(algos) == {"mga", "mpso", "astar", "thetastar", "exact", "hybrid"}
    assert algos["mpso"]["variants"] == ["enhanced", "paper"] and algos["mpso"]["default_variant"] == "enhanced"
    assert algos["astar"]["variants"] == [None]
    iters = algos["mga"]["params"]["properties"]["iterations"]
    assert iters["type"] == "integer" and iters["minimum"] >= 1
    hybrid = algos["hybrid"]
    assert hybrid["available"] and hybrid["params"]["properties"]["headings"]["default"] == 72
    kin = hybrid["kinematics"]["properties"]
    assert kin["model"]["enum"] == ["dubins", "reeds_shepp"] and kin["reverse_penalty"]["default"] == 2.1
    assert algos["astar"]["kinematics"] is None


def test_maps_are_stored_by_content(client: httpx.Client) -> None:
    grid = [[0, 1, 0], [0, 0, 0]]
    first = client.post("/maps", json={"grid": grid})
    assert first.status_code == 201, first.text
    again = client.post("/maps", json={"grid": [[False, True, False], [False, False, False]]})  # same grid as booleans
    assert again.status_code == 200 and again.json()["id"] == first.json()["id"]
    other = client.post("/maps", json={"grid": [[0, 1, 0], [0, 0, 1]]})
    assert other.status_code == 201 and other.json()["id"] != first.json()["id"]
    got = client.get(f"/maps/{first.json()['id']}").json()
    assert got["grid"] == grid and (
        got["width"],
        got["height"],
        got["blocked_cells"],
    ) == (3, 2, 1)
    assert_problem(client.get("/maps/" + "0" * 64), 404, "not_found")


def test_plan_preset_waits_and_answers_200(client: httpx.Client) -> None:
    exact = client.get("/presets/paper-env1").json()["exact_length"]
    r = client.post("/plan", json={"map": {"preset": "paper-env1"}, "algorithm": "astar"})
    assert r.status_code == 200, r.text
    job = r.json()
    assert job["status"] == "succeeded" and job["error"] is None
    res = job["result"]
    assert res["feasible"] and res["planner_status"] == "solved"
    assert res["path"][0] == [1, 1] and res["path"][-1] == [22, 30]
    assert res["length"] == pytest.approx(polyline_length(res["path"]), abs=1e-9)
    assert res["length"] >= exact - 1e-6
    t = job["timings"]
    assert t["created_at"] <= t["started_at"] <= t["finished_at"]
    assert 0 <= t["queue_s"] <= t["total_s"] and 0 < t["planning_s"] <= t["total_s"]
    assert r.headers["location"].endswith(f"/jobs/{job['id']}")
    assert client.get(r.headers["location"]).json() == job


@pytest.mark.parametrize("algorithm", ["astar", "thetastar", "exact", "mpso", "mga"])
def test_plan_inline_grid_against_hand_computed_lengths(client: httpx.Client, algorithm: str) -> None:
    r = client.post("/plan", json={"map": {"grid": WALL}, **ACROSS_WALL, "algorithm": algorithm, "seed": 3})
    assert r.status_code == 200, r.text
    job = r.json()
    assert job["status"] == "succeeded", job
    length = job["result"]["length"]
    assert length >= WALL_OPT - 1e-7
    assert length == pytest.approx(polyline_length(job["result"]["path"]), abs=1e-9)
    if algorithm == "exact":
        assert length == pytest.approx(WALL_OPT, abs=1e-7)
    if algorithm == "astar":
        assert length == pytest.approx(WALL_8CONN, abs=1e-7)
    else:  # any-angle planners are never worse than the 8-connected optimum here
        assert length <= WALL_8CONN + 1e-7


def test_stored_map_by_id_and_clearance(client: httpx.Client) -> None:
    map_id = client.post("/maps", json={"grid": WALL}).json()["id"]
    r = client.post("/plan", json={"map": {"id": map_id}, **ACROSS_WALL, "algorithm": "exact", "clearance": 0.1})
    job = r.json()
    assert r.status_code == 200 and job["status"] == "succeeded" and job["map_id"] == map_id
    assert job["clearance"] == 0.1
    assert job["result"]["length"] > WALL_OPT  # a safety distance can only lengthen the path


def test_seed_is_generated_stored_and_reproducible(client: httpx.Client) -> None:
    a = client.post("/plan", json={"map": {"preset": "paper-env2"}, "algorithm": "mpso"}).json()
    assert isinstance(a["seed"], int) and 0 <= a["seed"] < 2**32
    b = client.post(
        "/plan",
        json={"map": {"preset": "paper-env2"}, "algorithm": "mpso", "seed": a["seed"]},
    ).json()
    assert b["seed"] == a["seed"] and b["result"]["path"] == a["result"]["path"]
    assert a["params"]["particles"] >= 1  # the effective parameters are stored, defaults included


def test_wait_zero_answers_202_with_location(client: httpx.Client) -> None:
    r = client.post(
        "/plan",
        params={"wait": 0},
        json={"map": {"preset": "paper-env1"}, "algorithm": "thetastar"},
    )
    assert r.status_code == 202, r.text
    job = r.json()
    assert job["status"] in ("queued", "running") and job["result"] is None
    assert r.headers["location"].endswith(f"/jobs/{job['id']}")
    done = wait_terminal(client, job["id"])
    assert done["status"] == "succeeded" and done["result"]["feasible"]


def test_closed_environment_is_422_and_stored(client: httpx.Client) -> None:
    r = client.post("/plan", json={"map": {"preset": "paper-env1-closed"}, "algorithm": "mpso"})
    body = assert_problem(r, 422, "closed_environment")
    job = client.get(f"/jobs/{body['job_id']}").json()
    assert job["status"] == "failed" and job["error"]["code"] == "closed_environment"
    assert job["result"]["path"] is None and job["preset"] == "paper-env1-closed"


def test_deadline_gives_best_path_or_deadline_exceeded(client: httpx.Client) -> None:
    body = {**LONG_JOB, "timeout_s": 0.5}
    job = client.post("/plan", json=body).json()
    if job["status"] == "succeeded":
        assert job["result"]["planner_status"] == "deadline_reached" and job["result"]["feasible"]
    else:
        assert job["status"] == "failed" and job["error"]["code"] == "deadline_exceeded"
    assert job["timings"]["planning_s"] < 8  # stopped near the deadline, not after 1000 generations (~20 s)


def test_jobs_list_filters_and_pages(client: httpx.Client) -> None:
    ids = [
        client.post("/plan", json={"map": {"preset": "paper-env2"}, "algorithm": "exact"}).json()["id"]
        for _ in range(5)
    ]
    page = client.get("/jobs", params={"algorithm": "exact", "limit": 2}).json()
    assert page["total"] >= 5 and len(page["items"]) == 2 and page["limit"] == 2 and page["offset"] == 0
    seen = []
    offset = 0
    while True:
        items = client.get("/jobs", params={"algorithm": "exact", "limit": 2, "offset": offset}).json()["items"]
        if not items:
            break
        seen += [j["id"] for j in items]
        offset += 2
    assert len(seen) == len(set(seen)) == page["total"]
    assert seen[:5] == ids[::-1]  # newest first
    assert all(j["algorithm"] == "exact" for j in client.get("/jobs", params={"algorithm": "exact"}).json()["items"])
    ok = client.get("/jobs", params=[("status", "succeeded"), ("status", "cancelled")]).json()
    assert ok["items"] and all(j["status"] in ("succeeded", "cancelled") for j in ok["items"])
    preset = client.get("/jobs", params={"preset": "paper-env2", "limit": 500}).json()
    assert set(ids) <= {j["id"] for j in preset["items"]}


def test_cancel_queued_and_running_jobs(client: httpx.Client) -> None:
    # two long jobs fill both workers; a third waits in the queue
    running = [client.post("/plan", params={"wait": 0}, json=LONG_JOB).json()["id"] for _ in range(2)]
    for job_id in running:
        wait_running(client, job_id)
    queued = client.post("/plan", params={"wait": 0}, json=LONG_JOB).json()["id"]
    assert client.get(f"/jobs/{queued}").json()["status"] == "queued"

    r = client.delete(f"/jobs/{queued}")
    assert r.status_code == 200 and r.json()["status"] == "cancelled" and r.json()["error"]["code"] == "cancelled"
    for job_id in running:
        r = client.delete(f"/jobs/{job_id}")
        assert r.status_code == 200 and r.json()["status"] == "cancelled"
    # the planners really stopped (cooperatively, or killed after the 2 s grace):
    # the workers are free long before a long job would end
    deadline = time.monotonic() + 15
    while {w["job_id"] for w in client.get("/readyz").json()["pool"]["workers"]} & set(running):
        assert time.monotonic() < deadline, "cancelled jobs still hold their workers"
        time.sleep(0.05)
    quick = client.post(
        "/plan",
        params={"wait": 20},
        json={"map": {"preset": "paper-env1"}, "algorithm": "astar"},
    )
    assert quick.status_code == 200 and quick.json()["status"] == "succeeded"
    for job_id in [queued, *running]:
        assert client.get(f"/jobs/{job_id}").json()["status"] == "cancelled"  # not overwritten by the stopped planner
        assert_problem(client.delete(f"/jobs/{job_id}"), 409, "job_finished")
    assert_problem(client.delete("/jobs/no-such-job"), 404, "not_found")


def test_docs_are_served_offline(client: httpx.Client) -> None:
    for page, assets in (
        ("/docs", ["swagger-ui-bundle.js", "swagger-ui.css"]),
        ("/redoc", ["redoc.standalone.js"]),
    ):
        html = client.get(page)
        assert html.status_code == 200 and "text/html" in html.headers["content-type"]
        urls = re.findall(r"""(?:src|href)=["']([^"']+)["']""", html.text)
        assert urls and not [u for u in urls if u.startswith(("http:", "https:", "//"))], urls
        for name in assets:
            url = next(u for u in urls if u.endswith(name))
            asset = client.get(url)
            assert asset.status_code == 200 and len(asset.content) > 10_000
        assert "googleapis" not in html.text and "cdn." not in html.text


def test_openapi_documents_problems_tags_and_examples(client: httpx.Client) -> None:
    spec = client.get("/openapi.json").json()
    post = spec["paths"]["/plan"]["post"]
    assert post["tags"] == ["plan"] and post["description"]
    assert set(post["responses"]) >= {"200", "202", "400", "413", "422", "503"}
    assert PROBLEM_JSON in post["responses"]["422"]["content"]
    examples = post["requestBody"]["content"]["application/json"]["examples"]
    assert {
        "paper-env1",
        "paper-env2",
        "paper-env1-closed",
        "paper-env2-closed",
    } <= set(examples)
    for path, ops in spec["paths"].items():
        for method, op in ops.items():
            assert op.get("tags") and op.get("summary"), (method, path)
