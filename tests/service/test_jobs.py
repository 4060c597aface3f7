"""The job rules (service/jobs/transitions.py) against a real SQLite file: two holders
racing on one job, leases that a dead process cannot keep, retries and giving up. Times
are passed in, so no test sleeps."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import Engine

from service.jobs import repository as repo
from service.jobs.records import new_job_record
from service.jobs.spec import JobSpec, Outcome
from service.jobs.transitions import Transitions
from service.maps.packing import pack
from service.settings import Settings
from service.storage import migrate
from service.storage.engine import make_engine
from service.storage.models import utcnow

LEASE = 15.0


@pytest.fixture
def engine(tmp_path: Path) -> Engine:
    url = f"sqlite:///{tmp_path / 'jobs.db'}"
    migrate.upgrade(url)
    eng = make_engine(url)
    yield eng
    eng.dispose()


def tx(engine: Engine, fn, *args, **kw):  # type: ignore[no-untyped-def]
    with engine.begin() as conn:
        return fn(conn, *args, **kw)


INPUTS = {"start": (0.0, 0.0), "goal": (2.0, 2.0), "clearance": 0.0, "algorithm": "astar", "variant": None, "params": {}}


def _job(engine: Engine, job_id: str, *, held_by: str = "api", now: dt.datetime | None = None) -> str:
    """A job accepted (and so held) by ``held_by``."""
    pm = pack(np.zeros((3, 3), dtype=bool))
    rec = new_job_record(JobSpec(job_id, "plan", pm.id, 1, 5.0, INPUTS), None, utcnow())
    rules = _rules(held_by)
    tx(engine, rules.accept, rules.hold([rec], now), pm)
    return job_id


def _rules(name: str, attempts: int = 3) -> Transitions:
    return Transitions(Settings(lease_s=LEASE, max_attempts=attempts), name)


def test_a_stored_plan_reads_back_as_its_spec(engine: Engine) -> None:
    _job(engine, "j0")
    rec = tx(engine, repo.get, "j0")
    assert (rec.kind, rec.inputs, rec.worker_id) == ("plan", None, "api")  # a plan's inputs are columns
    assert rec.spec == JobSpec("j0", "plan", rec.map_id, 1, 5.0, INPUTS)


def test_only_one_of_two_workers_claims_a_job(engine: Engine) -> None:
    _job(engine, "j1")
    a, b = _rules("a"), _rules("b")
    got_a = tx(engine, a.claim, "j1")
    got_b = tx(engine, b.claim, "j1")
    assert got_a is not None and got_b is None
    stored = tx(engine, repo.get, "j1")
    assert (stored.status, stored.worker_id, stored.attempts) == ("running", "a", 1)


def test_an_expired_lease_is_requeued_and_the_old_holder_cannot_finish(engine: Engine) -> None:
    _job(engine, "j2")
    a, b, sweeper = _rules("a"), _rules("b"), _rules("sweeper")
    t0 = utcnow()
    assert tx(engine, a.claim, "j2", t0) is not None
    # before the lease runs out nothing happens, even for many sweepers
    early = tx(engine, sweeper.sweep, t0 + dt.timedelta(seconds=LEASE - 1))
    assert early.requeued == [] and tx(engine, repo.get, "j2").status == "running"
    # a renewal moves the lease on; past the old expiry the job is still held
    assert tx(engine, a.heartbeat, "j2", t0 + dt.timedelta(seconds=5)) == 1
    assert tx(engine, sweeper.sweep, t0 + dt.timedelta(seconds=LEASE + 1)).requeued == []
    # a stops renewing: the sweeper requeues and hands it over exactly once
    late = t0 + dt.timedelta(seconds=5 + LEASE + 1)
    s1 = tx(engine, sweeper.sweep, late)
    s2 = tx(engine, _rules("other").sweep, late)
    assert s1.requeued == ["j2"] and [r.id for r in s1.dispatch] == ["j2"]
    assert s2.requeued == [] and s2.dispatch == []
    assert tx(engine, b.claim, "j2", late) is not None
    # a wakes up: its lease and its result are refused, b's result stands
    assert tx(engine, a.heartbeat, "j2", late) == 0
    assert tx(engine, a.finish, "j2", Outcome("succeeded", {"a": 1}, planning_s=1.0)) is None
    assert tx(engine, b.finish, "j2", Outcome("succeeded", {"b": 1}, planning_s=1.0)) is not None
    final = tx(engine, repo.get, "j2")
    assert (final.status, final.result, final.attempts, final.lease_expires_at) == ("succeeded", {"b": 1}, 2, None)


def test_a_job_that_keeps_losing_its_worker_is_given_up(engine: Engine) -> None:
    _job(engine, "j3")
    now = utcnow()
    for attempt in range(1, 3):
        w = _rules(f"w{attempt}", attempts=2)
        assert tx(engine, w.claim, "j3", now) is not None
        now += dt.timedelta(seconds=LEASE + 1)
        s = tx(engine, _rules("sweeper", attempts=2).sweep, now)
        if attempt < 2:
            assert s.requeued == ["j3"]
        else:
            assert s.given_up == ["j3"]
    final = tx(engine, repo.get, "j3")
    assert (final.status, final.error_code, final.attempts) == ("failed", "interrupted", 2)


def test_a_dead_local_worker_is_retried_then_given_up(engine: Engine) -> None:
    _job(engine, "j4")
    pool = _rules("pool", attempts=2)
    rec = tx(engine, pool.claim, "j4")
    assert tx(engine, pool.retry, rec, "worker died") is True
    assert tx(engine, repo.get, "j4").status == "queued"
    rec = tx(engine, pool.claim, "j4")
    assert rec is not None and rec.attempts == 2
    assert tx(engine, pool.retry, rec, "worker died") is False
    final = tx(engine, repo.get, "j4")
    assert (final.status, final.error_code) == ("failed", "worker_lost")


def test_a_job_held_by_a_dead_api_is_taken_over_once_when_its_lease_runs_out(engine: Engine) -> None:
    t0 = utcnow()
    _job(engine, "j5", held_by="api1", now=t0)
    api1, api2, worker = _rules("api1"), _rules("api2"), _rules("worker")
    # api1 renews while it lives: nobody takes its job
    assert tx(engine, api1.sweep, t0 + dt.timedelta(seconds=5)).renewed == 1
    assert tx(engine, api2.sweep, t0 + dt.timedelta(seconds=LEASE + 1)).dispatch == []
    # api1 dies: past its lease, one sweeper (of any process) takes the job over, once
    late = t0 + dt.timedelta(seconds=5 + LEASE + 1)
    s1, s2 = tx(engine, worker.sweep, late), tx(engine, api2.sweep, late)
    assert [r.id for r in s1.dispatch] == ["j5"] and s1.taken_over == ["j5"] and s2.dispatch == []
    stored = tx(engine, repo.get, "j5")
    assert (stored.status, stored.worker_id, stored.attempts) == ("queued", "worker", 0)
    # the old holder cannot finish it any more; the new one can run it
    assert tx(engine, api1.finish, "j5", Outcome("succeeded", {}, planning_s=0.1)) is None
    assert tx(engine, _rules("w").claim, "j5", late) is not None


def test_a_message_nobody_claims_is_sent_again_after_the_dispatch_timeout(engine: Engine) -> None:
    t0 = utcnow()
    for job_id in ("j6", "j7"):
        _job(engine, job_id, held_by="api", now=t0)
    api, other = _rules("api"), _rules("other")
    tx(engine, api.sent, ["j6", "j7"], t0)
    w = _rules("w")
    assert tx(engine, w.claim, "j7", t0) is not None  # j7's message reached a worker; j6's was lost
    assert tx(engine, w.heartbeat, "j7", t0 + dt.timedelta(seconds=5)) == 1
    # before the bound: nothing (the holder is alive and renews, the message may just wait)
    assert tx(engine, other.sweep, t0 + dt.timedelta(seconds=LEASE - 1)).dispatch == []
    later = t0 + dt.timedelta(seconds=LEASE + 1)
    got = tx(engine, other.sweep, later)
    assert [r.id for r in got.dispatch] == ["j6"] and tx(engine, api.sweep, later).dispatch == []
    stored = tx(engine, repo.get, "j6")
    assert (stored.status, stored.worker_id, stored.dispatched_at) == ("queued", "other", None)


def test_unheld_queued_jobs_are_taken_once_and_cancel_wins_over_a_late_result(engine: Engine) -> None:
    _job(engine, "j8", held_by="gone")
    _job(engine, "j9")
    tx(engine, _rules("gone").unhold, ["j8"])  # a sweeper that could not hand it over
    s1 = tx(engine, _rules("s1").sweep)
    s2 = tx(engine, _rules("s2").sweep)
    assert [r.id for r in s1.dispatch] == ["j8"] and s2.dispatch == []  # j9 is held by a live api already
    w = _rules("w")
    assert tx(engine, w.claim, "j8") is not None
    changed, rec = tx(engine, w.cancel, "j8")
    assert changed and rec.status == "cancelled"
    assert tx(engine, w.finish, "j8", Outcome("succeeded", {}, planning_s=0.1)) is None
    assert tx(engine, w.cancel, "j8")[0] is False
    assert tx(engine, repo.get, "j8").status == "cancelled"
