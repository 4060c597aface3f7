"""Fair shares over real HTTP: 429s with Retry-After, interactive before batch, keys in
turn, and /scen batches that are stored whole or not at all even when they race."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.support import BLOCKER, LONG_JOB, assert_problem, wait_running, wait_status, wait_terminal

from .test_auth import PLAN, bearer, gridplan

MOVINGAI = Path(__file__).resolve().parents[3] / "shared" / "data" / "movingai"


def started(c: httpx.Client, job_id: str, headers: dict[str, str]) -> str:
    job = wait_terminal_as(c, job_id, headers)
    return str(job["timings"]["started_at"])


def wait_terminal_as(c: httpx.Client, job_id: str, headers: dict[str, str]) -> dict[str, Any]:
    return wait_terminal(c, job_id, timeout=120, headers=headers)


@pytest.fixture(scope="module")
def one_worker(make_module_app_server: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One planning process, and keys: a limited one, two batch submitters, an interactive one."""
    from tests.conftest import fresh_database_url

    url = fresh_database_url(tmp_path_factory.mktemp("fair"))
    keys = {
        "slow": gridplan(url, "keys", "create", "slow", "--rate", "0.01").stdout.strip(),
        "capped": gridplan(url, "keys", "create", "capped", "--max-queued", "1").stdout.strip(),
        "bulk": gridplan(url, "keys", "create", "bulk").stdout.strip(),
        "other": gridplan(url, "keys", "create", "other").stdout.strip(),
        "alice": gridplan(url, "keys", "create", "alice").stdout.strip(),
        "root": gridplan(url, "keys", "create", "root", "--admin").stdout.strip(),
    }
    srv = make_module_app_server(database_url=url, workers=1)
    return {"srv": srv, "h": {n: bearer(k) for n, k in keys.items()}}


def test_rate_limited_is_429_with_retry_after(one_worker: dict[str, Any]) -> None:
    h = one_worker["h"]["slow"]
    with one_worker["srv"].client() as c:
        assert c.post("/plan", json=PLAN, headers=h).status_code == 200  # the bucket's one token
        r = c.post("/plan", json=PLAN, headers=h)
        assert_problem(r, 429, "rate_limited")
        assert int(r.headers["retry-after"]) >= 1
        # refused before the map is decoded: a map too big to accept is still just rate limited
        big = {**PLAN, "map": {"grid": [[0] * 500 for _ in range(500)]}}
        assert_problem(c.post("/plan", json=big, headers=h), 429, "rate_limited")
        assert c.post("/plan", json=PLAN, headers=one_worker["h"]["alice"]).status_code == 200  # others unaffected


def test_queued_cap_is_429_quota_exceeded(one_worker: dict[str, Any]) -> None:
    h, root = one_worker["h"]["capped"], one_worker["h"]["root"]
    with one_worker["srv"].client() as c:
        a = c.post("/plan", params={"wait": 0}, json=LONG_JOB, headers=h).json()
        wait_status(c, a["id"], "running", headers=h)  # running in the database: it no longer counts as queued
        b = c.post("/plan", params={"wait": 0}, json=LONG_JOB, headers=h)
        assert b.status_code == 202, b.text  # queued: 1 of 1
        b = b.json()
        r = c.post("/plan", params={"wait": 0}, json=PLAN, headers=h)
        body = assert_problem(r, 429, "quota_exceeded")
        assert int(r.headers["retry-after"]) >= 1 and body["max_queued"] == 1
        for j in (b, a):
            assert c.delete(f"/jobs/{j['id']}", headers=root).status_code == 200
        wait_terminal_as(c, a["id"], root)


def test_interactive_goes_before_another_keys_200_batch_jobs(one_worker: dict[str, Any]) -> None:
    h = one_worker["h"]
    with one_worker["srv"].client() as c:
        blocker = c.post("/plan", params={"wait": 0}, json=BLOCKER, headers=h["bulk"]).json()
        wait_running(c, blocker["id"])  # the one worker is busy: everything below waits
        batch = [
            c.post("/plan", params={"wait": 0}, json={**PLAN, "seed": i, "priority": "batch"}, headers=h["bulk"]).json()
            for i in range(200)
        ]
        mine = c.post("/plan", params={"wait": 0}, json=PLAN, headers=h["alice"]).json()
        assert mine["status"] == "queued"
        gone = c.delete(f"/jobs/{blocker['id']}", headers=h["bulk"])
        assert gone.status_code == 200, (gone.text, c.get(f"/jobs/{blocker['id']}", headers=h["bulk"]).text[:600])
        first = started(c, mine["id"], h["alice"])
        later = [started(c, j["id"], h["bulk"]) for j in batch]
        assert all(first < t for t in later), "a batch job ran before the interactive one"


def test_keys_with_waiting_work_are_served_in_turn(one_worker: dict[str, Any]) -> None:
    h = one_worker["h"]
    with one_worker["srv"].client() as c:
        blocker = c.post("/plan", params={"wait": 0}, json=BLOCKER, headers=h["root"]).json()
        wait_running(c, blocker["id"])
        bulk = [c.post("/plan", params={"wait": 0}, json={**PLAN, "seed": i}, headers=h["bulk"]).json() for i in range(6)]
        other = [c.post("/plan", params={"wait": 0}, json={**PLAN, "seed": i}, headers=h["other"]).json() for i in range(3)]
        assert c.delete(f"/jobs/{blocker['id']}", headers=h["root"]).status_code == 200
        order = sorted(
            [(started(c, j["id"], h["bulk"]), "bulk") for j in bulk] + [(started(c, j["id"], h["other"]), "other") for j in other]
        )
        # round robin while both wait, then the rest of bulk's line (FIFO within a key)
        assert [who for _, who in order] == ["bulk", "other"] * 3 + ["bulk"] * 3
        assert [t for t, who in order if who == "bulk"] == [started(c, j["id"], h["bulk"]) for j in bulk]


@pytest.mark.skipif(not (MOVINGAI / "arena.map").is_file(), reason="shared MovingAI data not present")
def test_racing_scen_batches_are_stored_whole_or_not_at_all(make_app_server: Any) -> None:
    srv = make_app_server(workers=1, queue_limit=60)
    files = {"map": ("arena.map", (MOVINGAI / "arena.map").read_text()), "scen": ("a.scen", (MOVINGAI / "arena.map.scen").read_text())}
    with srv.client() as c:
        blocker = c.post("/plan", params={"wait": 0}, json=LONG_JOB).json()
        wait_running(c, blocker["id"])

        def batch(_: int) -> httpx.Response:
            with srv.client() as own:
                return own.post("/scen", files=files, data={"algorithm": "astar", "max_lines": "40", "wait": "0"})

        with ThreadPoolExecutor(2) as pool:
            answers = list(pool.map(batch, range(2)))
        ok = [a for a in answers if a.status_code == 200]
        refused = [a for a in answers if a.status_code != 200]
        assert len(ok) == 1, [a.text[:300] for a in answers]  # 80 jobs cannot fit in 60 places; 40 can
        assert_problem(refused[0], 503, "queue_full")
        total = c.get("/jobs", params={"limit": 1}).json()["total"]
        assert total == 1 + 40 * len(ok)
        ids = {ln["job_id"] for ln in ok[0].json()["lines"]}
        listed = {j["id"] for j in c.get("/jobs", params={"limit": 500}).json()["items"]}
        assert ids <= listed
        # a batch with one invalid line stores nothing (no jobs; the line is refused whole)
        bad_scen = (MOVINGAI / "arena.map.scen").read_text().splitlines()
        bad_scen.insert(3, "0\tarena.map\t49\t49\t0\t0\t9999\t9999\t1.0")
        r = c.post("/scen", files={**files, "scen": ("b.scen", "\n".join(bad_scen) + "\n")}, data={"max_lines": "10"})
        assert 400 <= r.status_code < 500
        assert c.get("/jobs", params={"limit": 1}).json()["total"] == total
        assert c.delete(f"/jobs/{blocker['id']}").status_code == 200
