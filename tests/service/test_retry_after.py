"""Every 429 and 503 sends ``Retry-After`` from ``GRIDPLAN_RETRY_AFTER_S`` (at least): /scen's
``queue_full`` (it sent 5 whatever the setting), a key's rate, the failed-auth budget.
(``too_many_connections`` is in test_connections.py, ``queue_full`` of POST /plan in
test_durability.py.)"""

from __future__ import annotations

from typing import Any

import httpx
import pytest

from tests.conftest import ServerProcess, fresh_database_url
from tests.support import assert_problem

from .test_auth import bearer, gridplan

MAP = "type octile\nheight 1\nwidth 4\nmap\n....\n"
SCEN = "version 1\n0\tm.map\t4\t1\t0\t0\t3\t0\t3\n0\tm.map\t4\t1\t1\t0\t3\t0\t2\n"  # two lines


@pytest.fixture(scope="module")
def slow_retry(make_module_server: Any, tmp_path_factory: pytest.TempPathFactory) -> tuple[ServerProcess, str]:
    url = fresh_database_url(tmp_path_factory.mktemp("retry"), "sqlite")
    key = gridplan(url, "keys", "create", "alice", "--rate", "1").stdout.strip()
    srv = make_module_server(
        database_url=url,
        GRIDPLAN_WORKERS="1",
        GRIDPLAN_RETRY_AFTER_S="7",
        GRIDPLAN_QUEUE_LIMIT="1",
        GRIDPLAN_AUTH_FAILURE_BURST="2",
    ).start()
    return srv, key


def test_scen_queue_full_sends_the_setting(slow_retry: tuple[ServerProcess, str]) -> None:
    srv, key = slow_retry
    with srv.client() as c:
        r = c.post("/scen", files={"map": ("m.map", MAP), "scen": ("m.scen", SCEN)}, headers=bearer(key))
    body = assert_problem(r, 503, "queue_full")  # two lines, one place
    assert r.headers["retry-after"] == "7" and body["retry_after_s"] == 7


def test_a_keys_rate_sends_at_least_the_setting(slow_retry: tuple[ServerProcess, str]) -> None:
    srv, key = slow_retry
    with srv.client() as c:
        plan = {"map": {"preset": "paper-env1"}, "algorithm": "astar"}
        answers = [c.post("/plan", json=plan, headers=bearer(key)) for _ in range(3)]
    limited = [r for r in answers if r.status_code == 429]
    assert limited, [r.status_code for r in answers]  # one a second
    assert_problem(limited[0], 429, "rate_limited")
    assert limited[0].headers["retry-after"] == "7"  # the bucket refills within 1 s; the setting says 7


def test_the_failed_auth_budget_sends_at_least_the_setting(slow_retry: tuple[ServerProcess, str]) -> None:
    srv, _ = slow_retry
    other = httpx.HTTPTransport(local_address="127.0.0.3")  # an address of its own, not the other tests'
    with httpx.Client(base_url=srv.base_url, transport=other, timeout=30) as c:
        for _ in range(2):
            assert_problem(c.get("/jobs", headers=bearer("gpk_guess")), 401, "unauthorized")
        r = c.get("/jobs", headers=bearer("gpk_guess"))
    assert_problem(r, 429, "rate_limited")
    assert r.headers["retry-after"] == "7"
