"""Fair shares on the ``celery`` backend, end to end: real Redis, PostgreSQL and a real
``gridplan worker``. Within one priority, keys take turns: another key's job starts long
before one key's earlier backlog is done (the API keeps only a few jobs in the broker).

Needs Redis at 127.0.0.1:6379 and PostgreSQL at 127.0.0.1:5432 (skipped otherwise, except
under ``GRIDPLAN_REQUIRE_SERVICES=1``); each test takes its own Redis DB and database.
"""

from __future__ import annotations

import datetime as dt
import time
from pathlib import Path

import pytest

from tests.conftest import ServerProcess

from .test_auth import bearer, gridplan
from .test_celery import Stack, _require_services, wait_all

pytestmark = pytest.mark.timeout(240)

IN_FLIGHT = 2
# Runs to its 0.5 s deadline whatever the machine: each job holds the only worker that long.
SLOW_BATCH = {
    "map": {"preset": "paper-env1"},
    "algorithm": "mga",
    "params": {"iterations": 1000, "population": 2000, "max_population": 20000},
    "timeout_s": 0.5,
    "priority": "batch",
}


def started(job: dict) -> dt.datetime:
    return dt.datetime.fromisoformat(job["timings"]["started_at"])


def test_another_keys_batch_job_starts_before_one_keys_backlog_is_done(tmp_path: Path) -> None:
    _require_services()
    stack = Stack(tmp_path)
    try:
        stack.migrate()
        keys = {n: bearer(gridplan(stack.db_url, "keys", "create", n).stdout.strip()) for n in ("a", "b")}
        env = stack.env("api", GRIDPLAN_CELERY_IN_FLIGHT=str(IN_FLIGHT))
        env.pop("GRIDPLAN_DATABASE_URL")
        stack.api = ServerProcess(stack.db_url, tmp_path / "api.log", **env).start()
        stack.start_worker("only")  # one planning process: jobs run one at a time
        with stack.api.client() as c:
            a_ids = [
                c.post("/plan", params={"wait": 0}, json={**SLOW_BATCH, "seed": i}, headers=keys["a"]).json()["id"]
                for i in range(12)
            ]
            b = c.post("/plan", params={"wait": 0}, json={**SLOW_BATCH, "seed": 99}, headers=keys["b"])
            assert b.status_code == 202, b.text
            health = c.get("/readyz").json()["pool"]
            assert health["in_flight"]["batch"] <= IN_FLIGHT and health["held"] >= 12 - IN_FLIGHT - 1, health
            done_a = wait_all(_Keyed(c, keys["a"]), a_ids, timeout=180)
            done_b = wait_all(_Keyed(c, keys["b"]), [b.json()["id"]], timeout=60)
        b_start = started(done_b[b.json()["id"]])
        after_b = sorted(started(j) for j in done_a.values() if started(j) > b_start)
        # FIFO in the broker would start all 12 of a's jobs first; in turns b waits for
        # the jobs in flight and one more of a's, so most of a's backlog starts after it
        assert len(after_b) >= 12 - (IN_FLIGHT + 4), (
            len(after_b),
            b_start,
            sorted(started(j) for j in done_a.values()),
        )
    except BaseException:
        print(stack.logs())
        raise
    finally:
        stack.close()


class _Keyed:
    """A client that sends one key's header (wait_all takes a bare client)."""

    def __init__(self, client: object, headers: dict[str, str]) -> None:
        self.client, self.headers = client, headers

    def get(self, url: str, **kw: object) -> object:
        return self.client.get(url, headers=self.headers, **kw)  # type: ignore[attr-defined]


def test_a_worker_alone_purges_expired_idempotency_keys(tmp_path: Path) -> None:
    """Every worker's sweeper purges too (no API running here): an expired key goes, a live one stays."""
    from sqlalchemy import create_engine, insert, select

    from service.storage.models import IdempotencyRow

    _require_services()
    table = IdempotencyRow.__table__
    stack = Stack(tmp_path)
    try:
        stack.migrate()
        engine = create_engine(stack.db_url)
        now = dt.datetime.now(dt.UTC)
        with engine.begin() as conn:
            for key, age in (("old", dt.timedelta(hours=25)), ("live", dt.timedelta(hours=1))):
                conn.execute(insert(table).values(owner="", key=key, request_hash="h", ref="r", created_at=now - age))
        stack.start_worker("only", GRIDPLAN_SWEEP_S="0.2", GRIDPLAN_IDEMPOTENCY_PURGE_S="0.3")

        def keys() -> set[str]:
            with engine.connect() as conn:
                return {r[0] for r in conn.execute(select(table.c.key))}

        deadline = time.monotonic() + 60  # the worker's start-up included
        while "old" in keys() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert keys() == {"live"}, stack.logs()
        engine.dispose()
    finally:
        stack.close()
