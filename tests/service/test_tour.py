"""``POST /tour``: a start through waypoints, in the given order or the shortest one.

In process, on SQLite and PostgreSQL. A fixed tour's legs are checked against the same pairs
asked alone (``POST /plan``, exact); an optimised order of up to 12 waypoints against the brute
force over every order of those lengths; partial tours against Nav2's ``last_reached_index``.
"""

from __future__ import annotations

import itertools

import httpx
import numpy as np
import pytest

from planners.formats.presets import get_preset
from service.client import Client
from tests.planners.reference import reference_path_feasible
from tests.support import InProcessServer, assert_problem, job_count, wait_terminal

ENV1 = {"preset": "paper-env1"}
START = [1, 1]
STOPS = [[22, 30], [20, 3], [1, 28], [10, 10], [12, 25], [5, 15]]


@pytest.fixture
def client(app_client: httpx.Client) -> httpx.Client:
    return app_client


def _alone(client: httpx.Client, s: list[float], g: list[float]) -> float:
    r = client.post("/plan", json={"map": ENV1, "start": s, "goal": g, "algorithm": "exact"})
    assert r.status_code == 200, r.text
    return float(r.json()["result"]["length"])


def test_a_fixed_tour_is_the_sum_of_its_exact_legs(client: httpx.Client) -> None:
    grid = get_preset("paper-env1").grid
    job = client.post("/tour", json={"map": ENV1, "start": START, "waypoints": STOPS[:3], "end": [2, 2]},
                      params={"wait": 30}).json()  # fmt: skip
    assert job["kind"] == "tour" and job["status"] == "succeeded", job
    res = job["result"]
    assert res["order"] == [0, 1, 2] and res["complete"] and res["last_reached_index"] == 2 and res["method"] == "fixed"
    seq = [START, *STOPS[:3], [2, 2]]
    assert [(leg["from_point"], leg["to_point"]) for leg in res["legs"]] == [
        ("start", "waypoints[0]"), ("waypoints[0]", "waypoints[1]"), ("waypoints[1]", "waypoints[2]"), ("waypoints[2]", "end")]  # fmt: skip
    for leg, a, b in zip(res["legs"], seq[:-1], seq[1:], strict=True):
        assert leg["path"][0] == a and leg["path"][-1] == b and reference_path_feasible(grid, np.array(leg["path"]))
        assert leg["length"] == pytest.approx(_alone(client, a, b), abs=1e-6)
    assert res["length"] == pytest.approx(sum(leg["length"] for leg in res["legs"]), abs=1e-9)
    assert client.get(f"/jobs/{job['id']}").json() == job


@pytest.mark.parametrize("shape", ["open", "roundtrip", "end"])
def test_an_optimised_order_is_the_brute_force_optimum(client: httpx.Client, shape: str) -> None:
    stops = STOPS
    end = [20, 28] if shape == "end" else None
    body = {"map": ENV1, "start": START, "waypoints": stops, "order": "optimize", "roundtrip": shape == "roundtrip"}
    if end:
        body["end"] = end
    job = client.post("/tour", json=body, params={"wait": 30}).json()
    assert job["status"] == "succeeded", job
    res = job["result"]
    assert res["method"] == "held_karp" and res["proven_optimal"] and sorted(res["order"]) == list(range(len(stops)))
    pts = [START, *stops, *([end] if end else [])]
    d = {(i, j): _alone(client, pts[i], pts[j]) for i in range(len(pts)) for j in range(len(pts)) if i != j}

    def length(order: tuple[int, ...]) -> float:
        seq = [0, *[k + 1 for k in order]] + ([0] if shape == "roundtrip" else [len(pts) - 1] if end else [])
        return sum(d[a, b] for a, b in itertools.pairwise(seq))

    best = min(length(p) for p in itertools.permutations(range(len(stops))))
    assert res["length"] == pytest.approx(best, abs=1e-6)
    assert length(tuple(res["order"])) == pytest.approx(res["length"], abs=1e-6)


def test_many_waypoints_are_never_longer_than_the_given_order(client: httpx.Client) -> None:
    grid = get_preset("paper-env1").grid
    free = np.argwhere(~grid)
    rng = np.random.default_rng(3)
    stops = [[int(x), int(y)] for y, x in free[rng.choice(len(free), 20, replace=False)]]
    body = {"map": ENV1, "start": START, "waypoints": stops, "timeout_s": 60}  # a loaded test machine: room to finish
    fixed = client.post("/tour", json=body, params={"wait": 30}).json()
    best = client.post("/tour", json={**body, "order": "optimize"}, params={"wait": 30}).json()
    fixed, best = (wait_terminal(client, j["id"], timeout=120) if j["status"] in ("queued", "running") else j for j in (fixed, best))
    assert fixed["status"] == best["status"] == "succeeded", (fixed.get("error"), best.get("error"))
    assert sorted(best["result"]["order"]) == list(range(20)) and not best["result"]["proven_optimal"]
    assert best["result"]["length"] <= fixed["result"]["length"] + 1e-9


def test_an_unreachable_stop_ends_the_tour_or_refuses_it(client: httpx.Client) -> None:
    closed = get_preset("paper-env1-closed")
    s, g = list(closed.start), list(closed.goal)
    near = [s[0] + 1, s[1]] if not closed.grid[int(s[1]), int(s[0]) + 1] else [s[0], s[1] + 1]
    body = {"map": {"preset": "paper-env1-closed"}, "start": s, "waypoints": [near, g, near]}
    before = job_count(client)
    refused = assert_problem(client.post("/tour", json=body, params={"wait": 30}), 422, "closed_environment")
    assert refused["failed_leg"] == {"from": "waypoints[0]", "to": "waypoints[1]", "reason": "not_connected"}, refused
    assert job_count(client) == before + 1  # stored, as a plan's closed environment is
    partial = client.post("/tour", json={**body, "allow_partial": True}, params={"wait": 30}).json()
    res = partial["result"]
    assert partial["status"] == "succeeded" and not res["complete"] and res["last_reached_index"] == 0, partial
    assert res["failed_leg"] == {"from_point": "waypoints[0]", "to_point": "waypoints[1]", "reason": "not_connected"}
    assert len(res["legs"]) == 1
    # optimised: the unreachable stop goes last, every reachable one is visited first
    opt = client.post("/tour", json={**body, "allow_partial": True, "order": "optimize"}, params={"wait": 30}).json()
    assert opt["result"]["order"][-1] == 1 and opt["result"]["last_reached_index"] == 1, opt


@pytest.mark.parametrize(
    ("body", "code"),
    [
        ({"waypoints": []}, "invalid_parameter"),
        ({"waypoints": [[1, 1]] * 1001}, "invalid_parameter"),
        ({"waypoints": [[2, 2]], "end": [3, 3], "roundtrip": True}, "invalid_parameter"),
        ({"waypoints": [[2, 2], [99, 2]]}, "point_out_of_bounds"),
        ({"waypoints": [[2, 2]], "end": [2, -9]}, "point_out_of_bounds"),
        ({"waypoints": [[2, 2]], "order": "random"}, "invalid_parameter"),
    ],
)
def test_bad_input_gets_a_code_and_stores_nothing(client: httpx.Client, body: dict, code: str) -> None:
    before = job_count(client)
    assert_problem(client.post("/tour", json={"map": ENV1, "start": START, **body}), 422, code)
    assert job_count(client) == before


def test_the_python_client_asks_for_a_tour(app_server: InProcessServer) -> None:
    with Client(app_server.base_url, transport=app_server.transport()) as c:
        job = c.tour({"map": ENV1, "start": START, "waypoints": STOPS[:2], "roundtrip": True}, wait=30)
    assert job.status == "succeeded" and job.result is not None and job.result.legs[-1].to_point == "start", job
