"""No accepted job waits on a dead process (Celery mode): jobs a killed worker had prefetched,
and jobs a killed API process held back for fair shares, run elsewhere.

The broker's own redelivery is pushed out of reach (a one-hour visibility timeout), so only
the leases and the unclaimed-message bound of ``service/jobs/transitions.py`` can bring the
jobs back. Needs Redis and PostgreSQL (see ``test_celery.py``).
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import ServerProcess

from .test_celery import Stack, _require_services

QUICK = {"map": {"preset": "paper-env1"}, "algorithm": "mga", "params": {"iterations": 20}, "timeout_s": 5}
NO_BROKER_REDELIVERY = {"GRIDPLAN_VISIBILITY_TIMEOUT_S": "3600"}

pytestmark = pytest.mark.timeout(300)


@pytest.fixture
def stack(tmp_path: Path) -> Iterator[Stack]:
    _require_services()
    s = Stack(tmp_path)
    try:
        s.migrate()
        yield s
    finally:
        s.close()


def _submit(c: Any, n: int) -> list[str]:
    ids = []
    for i in range(n):
        r = c.post("/plan", params={"wait": 0}, json={**QUICK, "seed": i})
        assert r.status_code == 202, r.text
        ids.append(r.json()["id"])
    return ids


def test_jobs_a_killed_worker_had_prefetched_run_on_the_other(stack: Stack) -> None:
    api = stack.start_api(**NO_BROKER_REDELIVERY)
    stack.start_worker("a", GRIDPLAN_WORKERS="2", **NO_BROKER_REDELIVERY)
    stack.start_worker("b", GRIDPLAN_WORKERS="2", **NO_BROKER_REDELIVERY)
    with api.client() as c:
        ids = _submit(c, 40)
        stack.kill_worker("a")  # its running and its reserved messages die with it
        done = stack.wait_all(c, ids, timeout=150)  # far below the hour the broker would take
    assert {j["status"] for j in done.values()} == {"succeeded"}, {i: j["error"] for i, j in done.items()}
    assert all(1 <= j["attempts"] <= 2 for j in done.values())


def test_jobs_a_killed_api_held_back_run_through_the_other(stack: Stack) -> None:
    held_back = {"GRIDPLAN_CELERY_IN_FLIGHT": "1", **NO_BROKER_REDELIVERY}
    api1 = stack.start_api(**held_back)
    env = stack.env("api", **held_back)
    env.pop("GRIDPLAN_DATABASE_URL")
    api2 = ServerProcess(stack.db_url, stack.tmp / "api2.log", **env).start()
    try:
        stack.start_worker("a", **NO_BROKER_REDELIVERY)
        stack.start_worker("b", **NO_BROKER_REDELIVERY)
        with api1.client() as c1:
            ids = _submit(c1, 30)
            held = c1.get("/readyz").json()["pool"]["held"]
        assert held > 0, "the API sent every job at once: nothing was held back to test"
        assert api1.proc is not None
        api1.proc.send_signal(signal.SIGKILL)
        api1.proc.wait(10)
        with api2.client() as c2:
            done = stack.wait_all(c2, ids, timeout=150)
            assert {j["status"] for j in done.values()} == {"succeeded"}
            assert c2.get("/jobs", params={"limit": 1}).json()["total"] == len(ids)  # nothing lost, nothing doubled
    finally:
        api2.stop()
