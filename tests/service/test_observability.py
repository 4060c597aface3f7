"""/metrics in Prometheus text format and request ids (on the shared server, and on an own one for queue depth)."""

from __future__ import annotations

from typing import Any

import httpx
import pytest
from prometheus_client.parser import text_string_to_metric_families

from tests.support import LONG_JOB, wait_running


@pytest.fixture
def client(app_client: httpx.Client) -> httpx.Client:
    """This module's tests run in process (``tests/support.py``), on SQLite and PostgreSQL, except where a process is the point."""
    return app_client


def _samples(text: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    out = {}
    for fam in text_string_to_metric_families(text):
        for s in fam.samples:
            out[(s.name, tuple(sorted(s.labels.items())))] = s.value
    return out


def test_metrics_count_jobs_and_time_them(client: httpx.Client) -> None:
    before = _samples(client.get("/metrics").text)
    body = {"map": {"preset": "paper-env1"}, "algorithm": "thetastar", "seed": 5}
    ids = [client.post("/plan", json={**body, "seed": 5 + i}).json() for i in range(3)]
    assert all(j["status"] == "succeeded" for j in ids)
    r = client.get("/metrics")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain")
    after = _samples(r.text)
    key = ("gridplan_jobs", (("algorithm", "thetastar"), ("status", "succeeded")))
    assert after[key] - before.get(key, 0) >= 3  # counted in the database: other tests may add more
    total = [k for k in after if k[0] == "gridplan_jobs"]
    listed = client.get("/jobs", params={"limit": 1}).json()["total"]
    assert sum(after[k] for k in total) <= listed  # every counted job exists
    hist = ("gridplan_job_planning_seconds_count", (("algorithm", "thetastar"),))
    assert after[hist] - before.get(hist, 0) >= 3
    assert after[("gridplan_db_write_seconds_count", ())] > before.get(("gridplan_db_write_seconds_count", ()), 0)
    assert ("gridplan_queue_depth", (("priority", "interactive"),)) in after
    assert ("gridplan_lease_expiries_total", ()) in after and ("gridplan_job_retries_total", ()) in after


def test_request_id_is_echoed_or_made(client: httpx.Client) -> None:
    mine = client.get("/healthz", headers={"X-Request-ID": "abc-123"})
    assert mine.headers["x-request-id"] == "abc-123"
    made = [client.get("/healthz").headers["x-request-id"] for _ in range(2)]
    assert all(len(m) == 32 for m in made) and made[0] != made[1]
    bad = client.get("/healthz", headers={"X-Request-ID": "no spaces\tor tabs" * 20})
    assert bad.headers["x-request-id"] != "no spaces\tor tabs" * 20
    err = client.get("/jobs/nope", headers={"X-Request-ID": "err-1"})
    assert err.status_code == 404 and err.headers["x-request-id"] == "err-1"  # errors carry it too


def test_queue_depth_is_counted_per_priority(make_app_server: Any) -> None:
    """One worker held by a long job: the jobs behind it show in the gauge of their
    priority, and leave it when cancelled."""
    srv = make_app_server(workers=1)
    with srv.client() as c:
        blocker = c.post("/plan", params={"wait": 0}, json=LONG_JOB).json()["id"]
        wait_running(c, blocker)
        waiting = [
            c.post("/plan", params={"wait": 0}, json={**LONG_JOB, "seed": 100 + i, "priority": p}).json()["id"]
            for i, p in enumerate(["interactive", "interactive", "batch", "batch", "batch"])
        ]
        depth = _samples(c.get("/metrics").text)
        assert depth[("gridplan_queue_depth", (("priority", "interactive"),))] == 2
        assert depth[("gridplan_queue_depth", (("priority", "batch"),))] == 3
        for job_id in [blocker, *waiting]:
            c.delete(f"/jobs/{job_id}")
        depth = _samples(c.get("/metrics").text)
        assert depth[("gridplan_queue_depth", (("priority", "interactive"),))] == 0
        assert depth[("gridplan_queue_depth", (("priority", "batch"),))] == 0
