"""``POST /matrix``: distances from every source to every target, one search per source.

In process, on SQLite and PostgreSQL. Every cell is checked against the same pair asked alone
(``POST /plan``, exact), the ``astar`` matrix against the MovingAI ``.scen`` optima (an outside
answer), every returned path against the independent feasibility check of the planner tests,
and ``null`` against the reasons a pair can have no path.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import httpx
import numpy as np
import pytest

from planners.formats.movingai import load_scen
from planners.formats.presets import get_preset
from service.client import Client
from tests.planners.reference import reference_path_feasible
from tests.support import InProcessServer, assert_problem, job_count

MOVINGAI = Path(__file__).resolve().parents[3] / "shared" / "data" / "movingai"
ENV1 = {"preset": "paper-env1"}
POINTS = [[1, 1], [22, 30], [20, 3], [1, 28], [10, 10]]


@pytest.fixture
def client(app_client: httpx.Client) -> httpx.Client:
    return app_client


def _plan_length(client: httpx.Client, body: dict, s: list[float], g: list[float]) -> float | None:
    r = client.post("/plan", json={**body, "start": s, "goal": g, "algorithm": "exact"})
    if r.status_code == 422:
        return None
    assert r.status_code == 200, r.text
    return float(r.json()["result"]["length"])


def test_every_cell_is_the_exact_plan_of_that_pair(client: httpx.Client) -> None:
    sources, targets = POINTS[:3], POINTS[2:] + [[5.5, 7.25]]
    job = client.post("/matrix", json={"map": ENV1, "sources": sources, "targets": targets}, params={"wait": 30}).json()
    assert job["kind"] == "matrix" and job["status"] == "succeeded", job
    assert (job["sources"], job["targets"]) == (3, 4)
    res = job["result"]
    assert res["units"] == "cells" and res["unreachable"] == [] and res["searches"] == 3
    for i, s in enumerate(sources):
        for j, t in enumerate(targets):
            alone = _plan_length(client, {"map": ENV1}, s, t)
            assert res["distances"][i][j] == pytest.approx(alone, abs=1e-6), (s, t)
    assert client.get(f"/jobs/{job['id']}").json() == job
    assert "matrix" in {j["kind"] for j in client.get("/jobs", params={"limit": 500}).json()["items"]}
    assert_problem(client.get(f"/jobs/{job['id']}/image.svg"), 404, "not_found")


def test_all_to_all_is_symmetric_with_feasible_paths(client: httpx.Client) -> None:
    grid = get_preset("paper-env1").grid
    job = client.post("/matrix", json={"map": ENV1, "points": POINTS, "paths": True}, params={"wait": 30}).json()
    assert job["status"] == "succeeded", job
    d = np.array(job["result"]["distances"], dtype=float)
    assert np.allclose(d, d.T, atol=1e-9) and np.all(np.diag(d) == 0.0)
    for i, row in enumerate(job["result"]["paths"]):
        for j, path in enumerate(row):
            assert path[0] == POINTS[i] and path[-1] == POINTS[j]
            assert reference_path_feasible(grid, np.array(path), 0.0), (i, j)
            assert float(np.hypot(*np.diff(np.array(path), axis=0).T).sum()) == pytest.approx(d[i, j], abs=1e-9)


def test_null_says_why_a_pair_has_no_path(client: httpx.Client) -> None:
    closed = get_preset("paper-env1-closed")
    blocked = [int(x) for x in np.argwhere(closed.grid)[0][::-1]]
    s, g = list(closed.start), list(closed.goal)
    body = {"map": {"preset": "paper-env1-closed"}, "sources": [s, blocked], "targets": [g, s, blocked]}
    job = client.post("/matrix", json=body, params={"wait": 30}).json()
    assert job["status"] == "succeeded", job
    res = job["result"]
    dist = res["distances"]
    assert dist[0][0] is None and dist[0][1] == 0.0 and dist[0][2] is None
    assert dist[1] == [None, None, None]
    reasons = {(u["source"], u["target"]): u["reason"] for u in res["unreachable"]}
    assert reasons == {(0, 0): "not_connected", (0, 2): "target_blocked", (1, 0): "source_blocked",
                       (1, 1): "source_blocked", (1, 2): "source_blocked"}  # fmt: skip
    # the closed pair is the plan's closed environment
    assert_problem(client.post("/plan", json={"map": {"preset": "paper-env1-closed"}, "start": s, "goal": g}), 422,
                   "closed_environment")  # fmt: skip


@pytest.mark.skipif(not (MOVINGAI / "arena.map").is_file(), reason="shared MovingAI data not present")
def test_astar_matrix_is_the_scen_optimum_and_exact_never_longer(client: httpx.Client) -> None:
    stored = client.post("/maps", json={"format": "movingai", "text": (MOVINGAI / "arena.map").read_text()}).json()
    lines = load_scen(MOVINGAI / "arena.map.scen")[::23][:12]
    sources = [list(ln.start) for ln in lines]
    targets = [list(ln.goal) for ln in lines]
    body = {"map": {"id": stored["id"]}, "sources": sources, "targets": targets}
    grid_m = client.post("/matrix", json={**body, "algorithm": "astar"}, params={"wait": 60}).json()
    exact_m = client.post("/matrix", json=body, params={"wait": 60}).json()
    assert grid_m["status"] == exact_m["status"] == "succeeded", (grid_m, exact_m)
    for k, ln in enumerate(lines):
        assert grid_m["result"]["distances"][k][k] == pytest.approx(ln.optimal_length, abs=5e-4), ln
    g = np.array(grid_m["result"]["distances"], dtype=float)
    e = np.array(exact_m["result"]["distances"], dtype=float)
    assert np.all(e <= g + 1e-9) and np.all(e >= np.hypot(*(np.array(sources)[:, None] - np.array(targets)[None]).T).T - 1e-9)


def test_the_matrix_as_csv(client: httpx.Client) -> None:
    closed = get_preset("paper-env1-closed")
    body = {"map": {"preset": "paper-env1-closed"}, "sources": [list(closed.start)], "targets": [list(closed.start), list(closed.goal)]}
    job = client.post("/matrix", json=body, params={"wait": 30}).json()
    r = client.get(f"/jobs/{job['id']}/result.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv"), r.text
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert [(row["source"], row["target"], row["distance"], row["reason"]) for row in rows] == [
        ("0", "0", "0.0", ""), ("0", "1", "", "not_connected")]  # fmt: skip
    plan = client.post("/plan", json={"map": ENV1, "start": [1, 1], "goal": [2, 2]}, params={"wait": 30}).json()
    assert_problem(client.get(f"/jobs/{plan['id']}/result.csv"), 404, "not_found")


@pytest.mark.parametrize(
    ("body", "code", "details"),
    [
        ({"sources": [], "targets": [[1, 1]]}, "invalid_parameter", None),
        ({"sources": [[1, 1]]}, "invalid_parameter", None),
        ({"points": [[1, 1]], "sources": [[1, 1]], "targets": [[1, 1]]}, "invalid_parameter", None),
        ({"points": [[1, 1]] * 1001}, "invalid_parameter", None),
        ({"sources": [[1, 1]], "targets": [[1, 1], [99, 2]]}, "point_out_of_bounds", {"list": "targets", "index": 1}),
        ({"points": [[-3, 1]]}, "point_out_of_bounds", {"list": "points", "index": 0}),
        ({"points": [[1.5, 1]], "algorithm": "astar"}, "invalid_parameter", None),
        ({"points": [[1, 1]] * 101, "paths": True}, "invalid_parameter", None),
        ({"points": [[1, 1]], "units": "metres"}, "no_map_frame", None),
    ],
)
def test_bad_input_gets_a_code_and_stores_nothing(client: httpx.Client, body: dict, code: str, details: dict | None) -> None:
    before = job_count(client)
    problem = assert_problem(client.post("/matrix", json={"map": ENV1, **body}), 422, code)
    if details:
        assert {k: problem["details"][k] for k in details} == details, problem
    assert job_count(client) == before


def test_the_python_client_asks_for_a_matrix(app_server: InProcessServer) -> None:
    with Client(app_server.base_url, transport=app_server.transport()) as c:
        job = c.matrix({"map": ENV1, "sources": POINTS[:2], "targets": POINTS[2:]}, wait=30)
    assert job.status == "succeeded" and job.result is not None and len(job.result.distances) == 2, job
