"""Idempotency-Key on POST /plan, /maps and /scen, in process: retries, conflicts, races, restarts."""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.support import LONG_JOB, assert_problem, wait_terminal

from .test_auth import bearer, gridplan

PLAN = {
    "map": {"grid": [[0, 0, 0, 0], [0, 1, 1, 0], [0, 0, 0, 0]]},
    "start": [0, 0],
    "goal": [3, 2],
    "algorithm": "astar",
}


@pytest.fixture(scope="module")
def srv(make_module_app_server: Any) -> Any:
    return make_module_app_server()


def total(c: httpx.Client) -> int:
    return int(c.get("/jobs", params={"limit": 1}).json()["total"])


def ten_at_once(srv: Any, send: Callable[[httpx.Client], httpx.Response]) -> list[httpx.Response]:
    """``send`` from ten threads at once, each on a client of its own."""

    def one(_: int) -> httpx.Response:
        with srv.client() as own:
            return send(own)

    with ThreadPoolExecutor(10) as pool:
        return list(pool.map(one, range(10)))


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
        answers = ten_at_once(srv, lambda own: own.post("/plan", params={"wait": 0}, json={**PLAN, "seed": 99}, headers=key))
        assert all(a.status_code in (200, 202) for a in answers), [a.text for a in answers]
        ids = {a.json()["id"] for a in answers}
        assert len(ids) == 1, ids
        assert total(c) == before + 1
        assert wait_terminal(c, ids.pop())["status"] == "succeeded"


def test_keys_survive_a_restart(make_app_server: Any) -> None:
    key = {"Idempotency-Key": "robot-7/attempt-1"}
    first_srv = make_app_server(workers=1)
    with first_srv.client() as c:
        first = c.post("/plan", json=PLAN, headers=key).json()
    first_srv.stop()
    again_srv = make_app_server(database_url=first_srv.database_url, workers=1)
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


MOVINGAI = Path(__file__).resolve().parents[3] / "shared" / "data" / "movingai"
needs_movingai = pytest.mark.skipif(not (MOVINGAI / "arena.map").is_file(), reason="shared MovingAI data not present")


def scen_files(lines: int = 8) -> dict[str, tuple[str, str]]:
    scen = (MOVINGAI / "arena.map.scen").read_text().splitlines()
    return {
        "map": ("arena.map", (MOVINGAI / "arena.map").read_text()),
        "scen": ("arena.map.scen", "\n".join(scen[: lines + 1]) + "\n"),
    }


def scen_optima(lines: int) -> list[float]:
    """The file's own optima (9th column), independent of the service's parser."""
    return [float(r.split("\t")[8]) for r in (MOVINGAI / "arena.map.scen").read_text().splitlines()[1 : lines + 1]]


@needs_movingai
def test_scen_retry_gets_the_same_jobs_and_other_files_are_422(srv: Any) -> None:
    key = {"Idempotency-Key": str(uuid.uuid4())}
    with srv.client() as c:
        first = c.post("/scen", files=scen_files(), data={"wait": "30"}, headers=key)
        assert first.status_code == 200, first.text
        ids = [ln["job_id"] for ln in first.json()["lines"]]
        assert len(set(ids)) == 8
        before = total(c)
        # a retry waiting less still gets the same finished jobs, and stores nothing
        again = c.post("/scen", files=scen_files(), data={"wait": "5"}, headers=key)
        assert again.status_code == 200, again.text
        assert [ln["job_id"] for ln in again.json()["lines"]] == ids
        lengths = [ln["length"] for ln in again.json()["lines"]]
        assert all(abs(a - b) < 5e-4 for a, b in zip(lengths, scen_optima(8), strict=True)), lengths
        assert again.json()["finished"] == 8 and total(c) == before
        # other lines, another algorithm or another count under the same key: 422, nothing stored
        assert_problem(c.post("/scen", files=scen_files(7), headers=key), 422, "idempotency_conflict")
        assert_problem(
            c.post("/scen", files=scen_files(), data={"algorithm": "thetastar"}, headers=key),
            422,
            "idempotency_conflict",
        )
        assert_problem(
            c.post("/scen", files=scen_files(), data={"max_lines": "3"}, headers=key), 422, "idempotency_conflict"
        )
        assert total(c) == before
        # the same files without a key, or under another key, are a new batch
        fresh = c.post("/scen", files=scen_files(), data={"wait": "0"}).json()
        assert not set(ids) & {ln["job_id"] for ln in fresh["lines"]}
        assert total(c) == before + 8


@needs_movingai
def test_ten_concurrent_identical_scen_requests_make_one_batch(srv: Any) -> None:
    key = {"Idempotency-Key": str(uuid.uuid4())}
    with srv.client() as c:
        before = total(c)
        answers = ten_at_once(
            srv, lambda own: own.post("/scen", files=scen_files(), data={"wait": "0", "max_lines": "8"}, headers=key)
        )
        assert all(a.status_code == 200 for a in answers), [a.text[:300] for a in answers]
        batches = {tuple(ln["job_id"] for ln in a.json()["lines"]) for a in answers}
        assert len(batches) == 1, batches
        assert total(c) == before + 8
        jobs = [wait_terminal(c, j) for j in batches.pop()]
        assert [round(j["result"]["length"], 3) for j in jobs] == [round(x, 3) for x in scen_optima(8)]


@needs_movingai
def test_a_scen_retry_skips_the_queued_jobs_cap(make_app_server: Any, tmp_path: Path) -> None:
    """A retry is not new work: a key at its cap (its own batch still queued) gets its batch back, not 429."""
    from tests.conftest import fresh_database_url

    url = fresh_database_url(tmp_path / "cap")
    auth = bearer(gridplan(url, "keys", "create", "robot", "--max-queued", "8").stdout.strip())
    srv = make_app_server(database_url=url, workers=1, auth="required")
    key = {**auth, "Idempotency-Key": "batch-1"}
    with srv.client() as c:
        blocker = c.post("/plan", params={"wait": 0}, json=LONG_JOB, headers=auth)  # holds the only worker
        first = c.post("/scen", files=scen_files(7), data={"wait": "0"}, headers=key)
        assert first.status_code == 200, first.text
        assert_problem(c.post("/scen", files=scen_files(7), data={"wait": "0"}, headers=auth), 429, "quota_exceeded")
        again = c.post("/scen", files=scen_files(7), data={"wait": "0"}, headers=key)
        assert again.status_code == 200, again.text
        assert [ln["job_id"] for ln in again.json()["lines"]] == [ln["job_id"] for ln in first.json()["lines"]]
        c.delete(f"/jobs/{blocker.json()['id']}", headers=auth)


def test_the_sweeper_purges_expired_keys_and_the_key_is_free_again(make_app_server: Any) -> None:
    import datetime as dt

    from sqlalchemy import create_engine, func, select, update

    from service.storage.models import IdempotencyRow

    table = IdempotencyRow.__table__
    srv = make_app_server(workers=1, sweep_s=0.2, idempotency_purge_s=0.3)
    engine = create_engine(srv.database_url)

    def stored(key: str) -> int:
        with engine.connect() as conn:
            return int(conn.execute(select(func.count()).where(table.c.key == key)).scalar_one())

    old, recent = "old-" + uuid.uuid4().hex, "recent-" + uuid.uuid4().hex
    with srv.client() as c:
        first = c.post("/plan", json=PLAN, headers={"Idempotency-Key": old}).json()
        c.post("/plan", json=PLAN, headers={"Idempotency-Key": recent})
        assert stored(old) == 1 and stored(recent) == 1
        with engine.begin() as conn:  # as if sent 25 h ago
            conn.execute(
                update(table)
                .where(table.c.key == old)
                .values(created_at=dt.datetime.now(dt.UTC) - dt.timedelta(hours=25))
            )
        deadline = time.monotonic() + 15
        while stored(old) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert stored(old) == 0, "the sweeper never purged the expired key"
        assert stored(recent) == 1  # a key inside its 24 h stays
        # the expired key is free again: another body under it is a new job, not 422
        again = c.post("/plan", json={**PLAN, "goal": [3, 0]}, headers={"Idempotency-Key": old})
        assert again.status_code == 200, again.text
        assert again.json()["id"] != first["id"] and again.json()["result"]["length"] == pytest.approx(3.0)
    engine.dispose()
