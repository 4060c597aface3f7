"""The database is the source of truth: crashes of the server or of a worker lose no job."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from typing import Any

import httpx
from sqlalchemy import create_engine, text

from tests.support import (
    LONG_JOB,
    TERMINAL,
    assert_problem,
    job_count,
    wait_running,
    wait_terminal,
)

QUICK = [
    {"map": {"preset": "paper-env1"}, "algorithm": "mpso"},
    {"map": {"preset": "paper-env2"}, "algorithm": "astar"},
    {"map": {"preset": "paper-env1"}, "algorithm": "thetastar"},
    {"map": {"preset": "paper-env2"}, "algorithm": "exact"},
    {"map": {"preset": "paper-env2"}, "algorithm": "mga", "params": {"population": 20}},
]


def statuses(database_url: str) -> dict[str, str]:
    """Job statuses read straight from the database (the server may be dead)."""
    engine = create_engine(database_url)
    with engine.connect() as conn:
        rows = conn.execute(text("SELECT id, status FROM jobs")).all()
    engine.dispose()
    return {r[0]: r[1] for r in rows}


def test_sigkill_with_jobs_in_flight_loses_none(make_server: Any) -> None:
    srv = make_server(GRIDPLAN_WORKERS="1").start()
    with srv.client() as c:
        # a job that holds the one worker until its 5 s deadline (then succeeds with its best
        # path): the quick ones are still queued behind it at the kill, however fast the host
        r = c.post("/plan", params={"wait": 0}, json={**LONG_JOB, "timeout_s": 5})
        assert r.status_code == 202, r.text
        ids = [r.json()["id"]]
        for i in range(50):
            r = c.post("/plan", params={"wait": 0}, json={**QUICK[i % len(QUICK)], "seed": i})
            assert r.status_code == 202, r.text
            ids.append(r.json()["id"])
    srv.kill()
    before = statuses(srv.database_url)
    assert set(before) == set(ids)  # every accepted job was stored before its 202
    in_flight = [i for i in ids if before[i] in ("queued", "running")]
    assert in_flight, "the kill came too late to test recovery"

    again = make_server(database_url=srv.database_url).start()
    with again.client() as c:
        done = {i: wait_terminal(c, i, timeout=120) for i in ids}
    assert all(j["status"] == "succeeded" for j in done.values()), {
        i: j["error"] for i, j in done.items() if j["status"] != "succeeded"
    }
    assert all(done[i]["attempts"] >= 1 for i in in_flight)
    assert set(statuses(srv.database_url)) == set(ids)  # nothing lost, nothing duplicated


def test_killed_worker_runs_its_job_again_and_the_pool_recovers(make_server: Any) -> None:
    srv = make_server().start()
    with srv.client() as c:
        victim = c.post("/plan", params={"wait": 0}, json={**LONG_JOB, "timeout_s": 3}).json()["id"]
        bystander = c.post("/plan", params={"wait": 0}, json={**LONG_JOB, "seed": 8}).json()["id"]
        pid = wait_running(c, victim)["pid"]
        # LONG_JOB ends in ~3 s on an idle machine: hold the bystander's worker so that it
        # is surely still running when the victim's second run ends
        os.kill(wait_running(c, bystander)["pid"], signal.SIGSTOP)
        os.kill(pid, signal.SIGKILL)
        job = wait_terminal(c, victim, timeout=60)  # planning is deterministic per seed: run it again
        assert job["status"] == "succeeded" and job["attempts"] == 2, job
        assert c.get(f"/jobs/{bystander}").json()["status"] == "running"  # the other job goes on
        srv.wait_ready(30)  # a replacement worker is up
        assert pid not in {w["pid"] for w in c.get("/readyz").json()["pool"]["workers"]}
        assert c.delete(f"/jobs/{bystander}").json()["status"] == "cancelled"
        quick = c.post("/plan", params={"wait": 30}, json=QUICK[0])
        assert quick.status_code == 200 and quick.json()["status"] == "succeeded"


def test_queue_full_is_503_with_retry_after(make_server: Any) -> None:
    srv = make_server(GRIDPLAN_WORKERS="1", GRIDPLAN_QUEUE_LIMIT="2", GRIDPLAN_RETRY_AFTER_S="3").start()
    with srv.client() as c:
        first = c.post("/plan", params={"wait": 0}, json=LONG_JOB).json()["id"]
        wait_running(c, first)
        waiting = [c.post("/plan", params={"wait": 0}, json=LONG_JOB).json()["id"] for _ in range(2)]
        before = job_count(c)
        r = c.post("/plan", params={"wait": 0}, json=LONG_JOB)
        assert_problem(r, 503, "queue_full")
        assert r.headers["retry-after"] == "3"
        assert job_count(c) == before
        for job_id in [first, *waiting]:
            c.delete(f"/jobs/{job_id}")
        assert c.post("/plan", json=QUICK[2]).json()["status"] == "succeeded"  # room again


def test_recovery_gives_up_after_max_attempts(make_server: Any) -> None:
    srv = make_server(GRIDPLAN_MAX_ATTEMPTS="1").start()
    with srv.client() as c:
        job_id = c.post("/plan", params={"wait": 0}, json=LONG_JOB).json()["id"]
        wait_running(c, job_id)
        deadline = time.monotonic() + 10  # the local pool writes a claim 0.2 s into the run
        while statuses(srv.database_url)[job_id] != "running" and time.monotonic() < deadline:
            time.sleep(0.05)
    srv.kill()
    assert statuses(srv.database_url)[job_id] == "running"
    again = make_server(database_url=srv.database_url, GRIDPLAN_MAX_ATTEMPTS="1").start()
    with again.client() as c:
        job = wait_terminal(c, job_id, timeout=10)
    assert job["status"] == "failed" and job["error"]["code"] == "interrupted", job
    assert job["status"] in TERMINAL


def test_graceful_stop_finishes_short_jobs_and_leaves_long_ones_to_the_next_start(make_server: Any) -> None:
    srv = make_server(GRIDPLAN_STOP_GRACE_S="6").start()
    with srv.client() as c:
        short = c.post("/plan", params={"wait": 0}, json={**LONG_JOB, "timeout_s": 2}).json()["id"]
        long = c.post("/plan", params={"wait": 0}, json={**LONG_JOB, "seed": 8, "timeout_s": 60}).json()["id"]
        wait_running(c, short)
        # LONG_JOB ends in ~3 s on an idle machine, inside the grace: stop its worker so it
        # stands for a job that cannot end in time (SIGKILL at the end still takes it)
        os.kill(wait_running(c, long)["pid"], signal.SIGSTOP)
        time.sleep(0.5)  # its claim is written (a local job's claim waits 0.2 s)
    assert srv.proc is not None
    t0 = time.monotonic()
    srv.proc.send_signal(signal.SIGTERM)  # an orderly shutdown must not cancel or fail a job
    srv.proc.wait(60)
    stopped_s = time.monotonic() - t0
    after = statuses(srv.database_url)
    assert after[short] == "succeeded", after  # ended within the grace, its outcome stored
    assert after[long] == "running", after  # cut off: left to the next start
    assert stopped_s < 30, stopped_s
    again = make_server(database_url=srv.database_url).start()
    with again.client() as c:
        c.delete(f"/jobs/{long}")
        job = wait_terminal(c, long, timeout=30)
    assert job["status"] == "cancelled" and job["attempts"] == 2, job


def test_hung_planner_is_killed_after_its_deadline_or_cancel(make_server: Any) -> None:
    # SIGSTOP stands in for a planner that never checks its termination.
    srv = make_server(GRIDPLAN_KILL_GRACE_S="1").start()
    with srv.client() as c:
        late = c.post("/plan", params={"wait": 0}, json={**LONG_JOB, "timeout_s": 1}).json()["id"]
        stuck = c.post("/plan", params={"wait": 0}, json={**LONG_JOB, "seed": 9}).json()["id"]
        pids = [wait_running(c, late)["pid"], wait_running(c, stuck)["pid"]]
        for pid in pids:
            os.kill(pid, signal.SIGSTOP)
        assert c.delete(f"/jobs/{stuck}").json()["status"] == "cancelled"
        job = wait_terminal(c, late, timeout=30)
        assert job["status"] == "failed" and job["error"]["code"] == "deadline_exceeded", job
        srv.wait_ready(30)  # both hung workers were killed and replaced
        assert not set(pids) & {w["pid"] for w in c.get("/readyz").json()["pool"]["workers"]}
        assert c.get(f"/jobs/{stuck}").json()["status"] == "cancelled"
        assert c.post("/plan", json=QUICK[2]).json()["status"] == "succeeded"


def _ops_committed(client: Any) -> float:
    """Writes committed so far (the writer's batch-size histogram counts every op)."""
    for line in client.get("/metrics").text.splitlines():
        if line.startswith("gridplan_db_commit_batch_size_sum"):
            return float(line.split()[-1])
    raise AssertionError("no gridplan_db_commit_batch_size_sum in /metrics")


def test_a_short_local_job_costs_one_write_and_keeps_its_start(make_server: Any) -> None:
    """A short job waited for on the local pool is written once, finished (its accept, claim
    and outcome in one row), yet the stored job says when it started, on which attempt, held
    by whom; a job answered 202 is written before the answer (two writes: accept, finish); a
    long job is ``running`` in the database while it runs."""
    srv = make_server(GRIDPLAN_SWEEP_S="3600").start()  # no sweeper writes inside the count
    with srv.client() as c:
        c.post("/plan", json={"map": {"preset": "paper-env2"}, "algorithm": "astar"})  # the map is stored
        time.sleep(0.5)
        before = _ops_committed(c)
        jobs = [c.post("/plan", json={"map": {"preset": "paper-env2"}, "algorithm": "astar", "seed": i}).json() for i in range(10)]
        time.sleep(0.3)  # a late claim would have been written by now
        assert _ops_committed(c) - before == 10
        for job in jobs:
            assert job["status"] == "succeeded" and job["attempts"] == 1, job
            t = job["timings"]
            assert t["created_at"] <= t["started_at"] <= t["finished_at"], t
        stored = statuses(srv.database_url)
        assert all(stored[j["id"]] == "succeeded" for j in jobs)

        before = _ops_committed(c)
        queued = [c.post("/plan", params={"wait": 0}, json={"map": {"preset": "paper-env2"}, "algorithm": "astar", "seed": i}).json()
                  for i in range(5)]
        assert all(statuses(srv.database_url)[j["id"]] in ("queued", "running", "succeeded") for j in queued)  # stored before the 202
        for job in queued:
            wait_terminal(c, job["id"])
        assert _ops_committed(c) - before == 10

        long_id = c.post("/plan", params={"wait": 0}, json=LONG_JOB).json()["id"]
        wait_running(c, long_id)
        deadline = time.monotonic() + 5
        while statuses(srv.database_url)[long_id] != "running":
            assert time.monotonic() < deadline, "a long job was never claimed in the database"
            time.sleep(0.05)
        c.delete(f"/jobs/{long_id}")


def _stored(database_url: str) -> dict[str, tuple[str, Any]]:
    """Each job's status and result straight from the database (the server may be dead)."""
    engine = create_engine(database_url)
    with engine.connect() as conn:
        rows = conn.execute(text("SELECT id, status, result FROM jobs")).all()
    engine.dispose()
    return {r[0]: (r[1], r[2]) for r in rows}


def test_every_job_answered_before_a_sigkill_is_stored_as_answered(make_server: Any) -> None:
    """A job that ends within its wait is stored once, finished, before it is answered; a longer
    one is stored queued before its 202. Kill -9 the server while 16 clients are being answered:
    every job a client was told of is in the database, and each one answered finished is stored
    finished, with the same status and path length."""
    srv = make_server().start()
    answered: dict[str, dict[str, Any]] = {}
    lock = threading.Lock()
    stop = threading.Event()
    errors: list[str] = []

    def client(k: int) -> None:
        with srv.client(timeout=30) as c:
            i = 0
            while not stop.is_set():
                body: dict[str, Any] = {**QUICK[(k + i) % len(QUICK)], "seed": k * 1000 + i}
                params: dict[str, Any] = {"wait": 10}
                if i % 6 == 5:  # longer than the deferral: stored queued first, answered 202 or finished
                    body = {**LONG_JOB, "timeout_s": 0.5, "seed": k * 1000 + i}
                    params = {"wait": 0.05 if k % 2 else 10}
                try:
                    r = c.post("/plan", params=params, json=body)
                except httpx.HTTPError:
                    return  # the server is gone
                if r.status_code in (200, 202):
                    with lock:
                        answered[r.json()["id"]] = r.json()
                elif r.status_code != 503:
                    errors.append(f"{r.status_code} {r.text[:200]}")
                i += 1

    threads = [threading.Thread(target=client, args=(k,), daemon=True) for k in range(16)]
    for t in threads:
        t.start()
    deadline = time.monotonic() + 120
    while len(answered) < 200 and time.monotonic() < deadline:
        time.sleep(0.01)
    srv.kill()  # while answers are on their way
    stop.set()
    for t in threads:
        t.join(timeout=30)
    assert not errors, errors[:3]
    with lock:
        told = dict(answered)
    assert len(told) >= 50, len(told)
    stored = _stored(srv.database_url)
    missing = [i for i in told if i not in stored]
    assert not missing, f"{len(missing)} of {len(told)} answered jobs are not stored"
    finished = 0
    for job_id, job in told.items():
        status, result = stored[job_id]
        if job["status"] in TERMINAL:
            finished += 1
            assert status == job["status"], (job_id, status, job["status"])
            if isinstance(result, str):
                result = json.loads(result)
            assert (result or {}).get("length") == (job.get("result") or {}).get("length"), job_id
        else:
            assert status in ("queued", "running", "succeeded"), (job_id, status)
    assert finished and finished < len(told), (finished, len(told))  # both kinds of answer were given
