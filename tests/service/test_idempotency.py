"""Idempotency-Key on POST /plan over real HTTP: retries, conflicts, races, restarts."""

from __future__ import annotations

import uuid
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx
import pytest

from .service_helpers import assert_problem, wait_terminal

PLAN = {"map": {"grid": [[0, 0, 0, 0], [0, 1, 1, 0], [0, 0, 0, 0]]}, "start": [0, 0], "goal": [3, 2], "algorithm": "astar"}


@pytest.fixture(scope="module")
def srv(make_module_server: Any) -> Any:
    return make_module_server().start()


def total(c: httpx.Client) -> int:
    return int(c.get("/jobs", params={"limit": 1}).json()["total"])


def test_a_retry_gets_the_first_job_and_stores_nothing(srv: Any) -> None:
    key = {"Idempotency-Key": str(uuid.uuid4())}
    with srv.client() as c:
        first = c.post("/plan", json=PLAN, headers=key)
        assert first.status_code == 200 and first.json()["status"] == "succeeded"
        before = total(c)
        # the same body with its keys in another order is the same request
        again = c.post("/plan", json=dict(reversed(list(PLAN.items()))), headers=key)
        assert again.status_code == 200, again.text
        assert again.json()["id"] == first.json()["id"] and again.json()["result"] == first.json()["result"]
        assert total(c) == before
        # without the header, the same body is a new job
        assert c.post("/plan", json=PLAN).json()["id"] != first.json()["id"]


def test_the_same_key_with_another_body_is_422_and_stores_nothing(srv: Any) -> None:
    key = {"Idempotency-Key": str(uuid.uuid4())}
    with srv.client() as c:
        first = c.post("/plan", json=PLAN, headers=key).json()
        before = total(c)
        assert_problem(c.post("/plan", json={**PLAN, "goal": [3, 0]}, headers=key), 422, "idempotency_conflict")
        assert total(c) == before
        assert c.post("/plan", json=PLAN, headers=key).json()["id"] == first["id"]
        assert_problem(c.post("/plan", json=PLAN, headers={"Idempotency-Key": "x" * 256}), 400, "invalid_parameter")


def test_ten_concurrent_duplicates_make_one_job(srv: Any) -> None:
    key = {"Idempotency-Key": str(uuid.uuid4())}
    with srv.client() as c:
        before = total(c)

        def post(_: int) -> httpx.Response:
            with srv.client() as own:
                return own.post("/plan", params={"wait": 0}, json={**PLAN, "seed": 99}, headers=key)

        with ThreadPoolExecutor(10) as pool:
            answers = list(pool.map(post, range(10)))
        assert all(a.status_code in (200, 202) for a in answers), [a.text for a in answers]
        ids = {a.json()["id"] for a in answers}
        assert len(ids) == 1, ids
        assert total(c) == before + 1
        assert wait_terminal(c, ids.pop())["status"] == "succeeded"


def test_keys_survive_a_restart(make_server: Any) -> None:
    key = {"Idempotency-Key": "robot-7/attempt-1"}
    first_srv = make_server(GRIDPLAN_WORKERS="1").start()
    with first_srv.client() as c:
        first = c.post("/plan", json=PLAN, headers=key).json()
    first_srv.stop()
    again_srv = make_server(database_url=first_srv.database_url, GRIDPLAN_WORKERS="1").start()
    with again_srv.client() as c:
        again = c.post("/plan", json=PLAN, headers=key)
        assert again.status_code == 200 and again.json()["id"] == first["id"]
        assert total(c) == 1


def test_maps_with_an_idempotency_key(srv: Any) -> None:
    key = {"Idempotency-Key": str(uuid.uuid4())}
    grid = [[0, 1, 0], [0, 0, 0]]
    with srv.client() as c:
        first = c.post("/maps", json={"grid": grid}, headers=key)
        assert first.status_code in (200, 201), first.text
        again = c.post("/maps", json={"grid": grid}, headers=key)
        assert again.status_code == 200 and again.json()["id"] == first.json()["id"]
        assert_problem(c.post("/maps", json={"grid": [[0, 0, 0], [0, 0, 0]]}, headers=key), 422, "idempotency_conflict")
