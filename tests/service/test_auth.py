"""API keys over real HTTP: `gridplan keys`, 401s, GRIDPLAN_AUTH modes, per-key isolation.

Keys are made with the real CLI against the server's database; the server runs in the
default ``auto`` mode, which requires a key once one exists.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
import requests

from service.guards.keys import plausible
from tests.conftest import ROOT, ServerProcess, free_port, fresh_database_url
from tests.support import LONG_JOB, assert_problem, gridplan_cli, read_answer, until

# A* on a 3x4 grid: (0,0) to (3,2) around the wall; no corner cutting, so 3 + 2 = 5 cells.
PLAN = {"map": {"grid": [[0, 0, 0, 0], [0, 1, 1, 0], [0, 0, 0, 0]]}, "start": [0, 0], "goal": [3, 2], "algorithm": "astar"}


gridplan = gridplan_cli  # the key commands, in process (other modules import it from here)


def bearer(key: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


@pytest.fixture(scope="module")
def keyed(make_module_server: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A server whose database holds the keys alice, bob and root (admin)."""
    url = fresh_database_url(tmp_path_factory.mktemp("keyed"))
    keys = {name: gridplan(url, "keys", "create", name, *extra).stdout for name, extra in
            (("alice", ()), ("bob", ()), ("root", ("--admin",)))}
    # failed-authentication budget out of the way: these tests fail on purpose (tested on its own below)
    srv = make_module_server(database_url=url, GRIDPLAN_AUTH_FAILURE_BURST="100000").start()
    return {"srv": srv, "url": url, "keys": keys}


def test_keys_create_prints_the_key_alone_and_stores_only_its_hash(keyed: dict[str, Any]) -> None:
    for raw in keyed["keys"].values():
        assert raw.endswith("\n") and raw.count("\n") == 1, raw
        assert raw.startswith("gpk_") and len(raw.strip()) == 50 and plausible(raw.strip())
    listing = gridplan(keyed["url"], "keys", "list").stdout
    assert [ln.split("\t")[0] for ln in listing.splitlines()] == ["alice", "bob", "root"]
    assert "admin" in listing.splitlines()[2]
    if keyed["url"].startswith("sqlite"):
        path = Path(keyed["url"].removeprefix("sqlite:///"))
        data = b"".join(p.read_bytes() for p in path.parent.glob(path.name + "*"))
        for raw in keyed["keys"].values():
            key = raw.strip()
            assert key.encode() not in data
            assert hashlib.sha256(key.encode()).hexdigest().encode() in data


def test_missing_bad_or_misspelt_key_is_401(keyed: dict[str, Any]) -> None:
    alice = keyed["keys"]["alice"].strip()
    with keyed["srv"].client() as c:
        for headers in ({}, bearer("gp_not-a-key"), {"Authorization": f"Basic {alice}"}, {"Authorization": "Bearer"}):
            for method, path in (("GET", "/jobs"), ("POST", "/plan"), ("GET", "/algorithms"), ("GET", "/maps/presets")):
                r = c.request(method, path, headers=headers, json=PLAN if method == "POST" else None)
                assert_problem(r, 401, "unauthorized")
                assert r.headers["www-authenticate"].lower().startswith("bearer")
        assert c.get("/jobs", params={"limit": 1}, headers=bearer(alice)).status_code == 200


def test_probes_docs_viewer_and_metrics_need_no_key(keyed: dict[str, Any]) -> None:
    with keyed["srv"].client() as c:
        for path in ("/healthz", "/readyz", "/docs", "/redoc", "/openapi.json", "/", "/metrics"):
            assert c.get(path).status_code == 200, path
        spec = c.get("/openapi.json").json()
        schemes = spec["components"]["securitySchemes"]
        assert any(s.get("type") == "http" and s.get("scheme") == "bearer" for s in schemes.values())


def test_two_keys_cannot_see_picture_list_or_cancel_each_others_jobs(keyed: dict[str, Any]) -> None:
    k = {n: bearer(v.strip()) for n, v in keyed["keys"].items()}
    with keyed["srv"].client() as c:
        mine = c.post("/plan", json=PLAN, headers=k["alice"])
        assert mine.status_code == 200, mine.text
        job = mine.json()
        assert job["status"] == "succeeded" and job["result"]["length"] == pytest.approx(5.0)
        long = c.post("/plan", params={"wait": 0}, json=LONG_JOB, headers=k["alice"]).json()
        for jid in (job["id"], long["id"]):
            for path in (f"/jobs/{jid}", f"/jobs/{jid}/image.svg", f"/jobs/{jid}/image.png", f"/jobs/{jid}/convergence.svg"):
                assert_problem(c.get(path, headers=k["bob"]), 404, "not_found")
                assert c.get(path, headers=k["alice"]).status_code == 200, path
                assert c.get(path, headers=k["root"]).status_code == 200, path
            assert_problem(c.delete(f"/jobs/{jid}", headers=k["bob"]), 404, "not_found")
        # bob's DELETE did nothing: alice's long job is still active, and only alice (or admin) stops it
        assert c.get(f"/jobs/{long['id']}", headers=k["alice"]).json()["status"] in ("queued", "running")
        ids = {n: {j["id"] for j in c.get("/jobs", params={"limit": 500}, headers=h).json()["items"]} for n, h in k.items()}
        assert {job["id"], long["id"]} <= ids["alice"] and {job["id"], long["id"]} <= ids["root"]
        assert not ids["bob"] & ids["alice"]
        assert c.get("/jobs", params={"limit": 1}, headers=k["bob"]).json()["total"] == len(ids["bob"])
        r = c.delete(f"/jobs/{long['id']}", headers=k["alice"])
        assert r.status_code == 200 and r.json()["status"] == "cancelled"
        bobs = c.post("/plan", json=PLAN, headers=k["bob"]).json()
        assert_problem(c.get(f"/jobs/{bobs['id']}", headers=k["alice"]), 404, "not_found")
        assert c.get(f"/jobs/{bobs['id']}", headers=k["root"]).json()["status"] == "succeeded"
        # maps are shared: bob may plan on the map alice's job stored
        assert c.post("/plan", json={**PLAN, "map": {"id": job["map_id"]}}, headers=k["bob"]).status_code == 200


def test_a_revoked_key_is_refused_within_a_second_or_so(keyed: dict[str, Any]) -> None:
    extra = gridplan(keyed["url"], "keys", "create", "temp").stdout.strip()
    with keyed["srv"].client() as c:
        # a new key works within a second or so too (the live-key set is read again at most once a second)
        until(lambda: c.get("/jobs", params={"limit": 1}, headers=bearer(extra)).status_code == 200, timeout=5)
        gridplan(keyed["url"], "keys", "revoke", "temp")
        deadline = time.monotonic() + 30  # the contract is ~1 s; the bound only catches "never"
        while c.get("/jobs", params={"limit": 1}, headers=bearer(extra)).status_code != 401:
            assert time.monotonic() < deadline, "a revoked key still works"
            time.sleep(0.1)
    assert gridplan(keyed["url"], "keys", "revoke", "temp", check=False).returncode == 1
    assert gridplan(keyed["url"], "keys", "create", "temp", check=False).returncode == 2  # names stay taken


def test_auth_required_without_keys_refuses_and_off_with_keys_serves(make_server: Any, keyed: dict[str, Any]) -> None:
    strict = make_server(GRIDPLAN_AUTH="required").start()
    with strict.client() as c:
        assert_problem(c.get("/jobs"), 401, "unauthorized")
        assert c.get("/healthz").status_code == 200
    open_ = make_server(GRIDPLAN_AUTH="off", GRIDPLAN_WORKERS="1").start()
    gridplan(open_.database_url, "keys", "create", "someone")
    with open_.client() as c:
        assert c.get("/jobs").status_code == 200
        assert c.post("/plan", json=PLAN).json()["status"] == "succeeded"


def test_serve_on_a_public_address_without_a_key_refuses_to_start(tmp_path: Path) -> None:
    url = fresh_database_url(tmp_path, "sqlite")
    env = {**os.environ, "GRIDPLAN_DATABASE_URL": url}
    env.pop("GRIDPLAN_AUTH", None)
    r = subprocess.run(
        [sys.executable, "-m", "service", "serve", "--host", "0.0.0.0", "--port", str(free_port())],
        check=False, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120,
    )
    assert r.returncode == 2 and "GRIDPLAN_AUTH=off" in r.stderr, r.stderr[-2000:]


def test_serve_on_a_public_address_with_auth_off_starts(tmp_path: Path) -> None:
    srv = ServerProcess(fresh_database_url(tmp_path, "sqlite"), tmp_path / "public.log", GRIDPLAN_AUTH="off", GRIDPLAN_WORKERS="1")
    port = srv.port
    env = {**os.environ, **srv.env, "GRIDPLAN_DATABASE_URL": srv.database_url}
    proc = subprocess.Popen(
        [sys.executable, "-m", "service", "serve", "--host", "0.0.0.0", "--port", str(port)],
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )
    srv.proc = proc
    srv._groups.append(proc.pid)
    try:
        srv.wait_ready(180)
        assert httpx.get(f"http://127.0.0.1:{port}/jobs", timeout=10).status_code == 200
    finally:
        srv.stop()


QUICK_EXPERIMENT = {"map": {"preset": "paper-env1"}, "configurations": [{"algorithm": "astar"}], "runs": 2}
LONG_EXPERIMENT = {
    "map": {"preset": "paper-env1"},
    "configurations": [{"algorithm": "mga", "params": LONG_JOB["params"]}],
    "runs": 2,
    "timeout_s": 90,
}


def test_two_keys_cannot_see_export_or_cancel_each_others_experiments(keyed: dict[str, Any]) -> None:
    from sqlalchemy import create_engine, text

    k = {n: bearer(v.strip()) for n, v in keyed["keys"].items()}
    with keyed["srv"].client() as c:
        quick = c.post("/experiments", json=QUICK_EXPERIMENT, headers=k["alice"])
        assert quick.status_code == 202, quick.text
        long = c.post("/experiments", json=LONG_EXPERIMENT, headers=k["alice"]).json()
        for e in (quick.json(), long):
            for path in (f"/experiments/{e['id']}", f"/experiments/{e['id']}.csv", f"/experiments/{e['id']}/ompl.log"):
                assert_problem(c.get(path, headers=k["bob"]), 404, "not_found")
                assert c.get(path, headers=k["alice"]).status_code == 200, path
                assert c.get(path, headers=k["root"]).status_code == 200, path
            # its jobs are alice's too
            assert c.get(f"/jobs/{e['optimum']['job_id']}", headers=k["alice"]).status_code == 200
            assert_problem(c.get(f"/jobs/{e['optimum']['job_id']}", headers=k["bob"]), 404, "not_found")
        # bob's DELETE is 404 and does nothing; alice's own cancels
        assert_problem(c.delete(f"/experiments/{long['id']}", headers=k["bob"]), 404, "not_found")
        assert c.get(f"/experiments/{long['id']}", headers=k["alice"]).json()["status"] in ("queued", "running")
        r = c.delete(f"/experiments/{long['id']}", headers=k["alice"])
        assert r.status_code == 200 and r.json()["status"] == "cancelled"
        # and the other way round: bob's experiment is hidden from alice, not from root
        bobs = c.post("/experiments", json=QUICK_EXPERIMENT, headers=k["bob"]).json()
        assert_problem(c.get(f"/experiments/{bobs['id']}", headers=k["alice"]), 404, "not_found")
        assert_problem(c.delete(f"/experiments/{bobs['id']}", headers=k["alice"]), 404, "not_found")
        assert c.get(f"/experiments/{bobs['id']}", headers=k["root"]).status_code == 200
    engine = create_engine(keyed["url"])
    with engine.connect() as conn:
        owners = dict(conn.execute(text("SELECT id, owner FROM experiments")).all())
    engine.dispose()
    assert owners[quick.json()["id"]] == "alice" and owners[bobs["id"]] == "bob"


def test_with_auth_off_an_experiment_has_no_owner(make_server: Any) -> None:
    from sqlalchemy import create_engine, text

    srv = make_server(GRIDPLAN_AUTH="off", GRIDPLAN_WORKERS="1").start()
    with srv.client() as c:
        e = c.post("/experiments", json=QUICK_EXPERIMENT)
        assert e.status_code == 202, e.text
        assert c.get(f"/experiments/{e.json()['id']}").status_code == 200
    engine = create_engine(srv.database_url)
    with engine.connect() as conn:
        assert conn.execute(text("SELECT owner FROM experiments")).all() == [(None,)]
    engine.dispose()


# ---- the check runs on the headers, before any body is read -------------------------------------------------


def _exchange(port: int, request: bytes, timeout: float = 10.0) -> bytes:
    """Send ``request`` and read one answer (its head and Content-Length body) off a raw socket."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as s:
        s.sendall(request)
        return read_answer(s)


def test_refused_from_the_headers_before_any_body_arrives(keyed: dict[str, Any]) -> None:
    """Headers that announce 10 MB, and not one byte of it: the 401 comes at once. (Checked
    after the body, as a FastAPI dependency did, it would wait for the body until the 408.)"""
    port = keyed["srv"].port
    for auth_line in (b"", b"Authorization: Bearer gp_" + b"x" * 43 + b"\r\n", b"Authorization: Bearer gpk_nope\r\n"):
        for extra in (b"Content-Type: application/json\r\n", b"Content-Type: application/json\r\nContent-Encoding: gzip\r\n"):
            head = b"POST /plan HTTP/1.1\r\nHost: 127.0.0.1\r\n" + auth_line + extra + b"Content-Length: 10000000\r\n\r\n"
            t0 = time.monotonic()
            answer = _exchange(port, head)
            assert answer.startswith(b"HTTP/1.1 401 "), answer[:200]
            assert b"www-authenticate: Bearer" in answer and b'"code":"unauthorized"' in answer
            assert time.monotonic() - t0 < 5  # the body timeout is 30 s
    # Expect: 100-continue: no 100, the 401, and the connection closes (the client has sent nothing)
    head = b"POST /maps HTTP/1.1\r\nHost: 127.0.0.1\r\nExpect: 100-continue\r\nContent-Length: 5000\r\n\r\n"
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(head)
        answer = read_answer(s)
        assert answer.startswith(b"HTTP/1.1 401 ") and b"connection: close" in answer.lower()
        assert s.recv(100) == b""


def test_a_client_still_sending_gets_its_401_and_keeps_its_connection(keyed: dict[str, Any]) -> None:
    alice = keyed["keys"]["alice"].strip()
    big = b'{"map": {"preset": "paper-env1"}, "pad": "' + b"x" * 8_000_000 + b'"}'
    # ordinary clients that write their whole body before reading see the 401, not a reset
    r = requests.post(f"{keyed['srv'].base_url}/plan", data=big, headers={"Authorization": "Bearer gpk_wrong"}, timeout=60)
    assert r.status_code == 401 and r.json()["code"] == "unauthorized"
    with keyed["srv"].client() as c:
        assert_problem(c.post("/maps", content=big, headers={"content-type": "application/json"}), 401, "unauthorized")
        assert c.get("/jobs", params={"limit": 1}, headers=bearer(alice)).status_code == 200
    # on the wire: the answer comes while the body is still on its way, and the connection serves the next request
    head = b"POST /plan HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: %d\r\n\r\n" % len(big)
    with socket.create_connection(("127.0.0.1", keyed["srv"].port), timeout=30) as s:
        s.sendall(head + big[:1000])
        assert read_answer(s).startswith(b"HTTP/1.1 401 ")
        s.sendall(big[1000:])
        s.sendall(f"GET /jobs?limit=1 HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {alice}\r\n\r\n".encode())
        assert read_answer(s).startswith(b"HTTP/1.1 200 ")


def test_a_key_made_before_the_checksum_still_works(keyed: dict[str, Any]) -> None:
    from sqlalchemy import create_engine, insert

    from service.guards.keys import KEYS, hash_key
    from service.storage.models import utcnow

    old = "gp_" + secrets.token_urlsafe(32)  # what `gridplan keys create` printed before
    engine = create_engine(keyed["url"])
    with engine.begin() as conn:
        conn.execute(insert(KEYS).values(name="veteran", key_hash=hash_key(old), admin=False, created_at=utcnow()))
    engine.dispose()
    with keyed["srv"].client() as c:
        deadline = time.monotonic() + 30  # the live keys are re-read within a second
        while (r := c.get("/jobs", params={"limit": 1}, headers=bearer(old))).status_code != 200:
            assert r.status_code == 401 and time.monotonic() < deadline, r.text
            time.sleep(0.1)
        assert_problem(c.get("/jobs", headers=bearer(old[:-1] + ("A" if old[-1] != "A" else "B"))), 401, "unauthorized")


def test_every_keyed_operation_is_refused_without_a_key(keyed: dict[str, Any]) -> None:
    with keyed["srv"].client() as c:
        spec = c.get("/openapi.json").json()
        public = set()
        for path, ops in spec["paths"].items():
            url = path.replace("{job_id}", "x").replace("{exp_id}", "x").replace("{map_id}", "x").replace("{name}", "x")
            for method, op in ops.items():
                r = c.request(method.upper(), url)
                if op.get("security"):
                    assert_problem(r, 401, "unauthorized")
                else:
                    public.add(path)
                    assert r.status_code != 401, (method, path)
        assert public == {"/healthz", "/readyz", "/metrics"}
        assert_problem(c.get("/no/such/route"), 401, "unauthorized")  # fail closed: no route, still a key


def test_failed_authentications_are_limited_per_address(make_server: Any, tmp_path: Path) -> None:
    url = fresh_database_url(tmp_path, "sqlite")
    key = gridplan(url, "keys", "create", "alice").stdout.strip()
    srv = make_server(
        database_url=url, GRIDPLAN_AUTH_FAILURE_BURST="3", GRIDPLAN_AUTH_FAILURE_RATE="0.5", GRIDPLAN_RETRY_AFTER_S="1"
    ).start()
    with srv.client() as c:
        for _ in range(3):
            assert_problem(c.get("/jobs", headers=bearer("gpk_guess")), 401, "unauthorized")
        r = c.get("/jobs", headers=bearer("gpk_guess"))
        assert_problem(r, 429, "rate_limited")
        assert int(r.headers["retry-after"]) == 2  # one failure back every 2 s
        assert_problem(c.get("/jobs", headers=bearer(key)), 429, "rate_limited")  # the address is limited, key or not
        assert c.get("/healthz").status_code == 200  # what needs no key is not limited
    other = httpx.Client(base_url=srv.base_url, transport=httpx.HTTPTransport(local_address="127.0.0.2"), timeout=30)
    with other:  # another address (127.0.0.2 is loopback too): unaffected
        assert other.get("/jobs", params={"limit": 1}, headers=bearer(key)).status_code == 200
        assert_problem(other.get("/jobs", headers=bearer("gpk_guess")), 401, "unauthorized")
    time.sleep(2.2)
    with srv.client() as c:
        assert c.get("/jobs", params={"limit": 1}, headers=bearer(key)).status_code == 200


def test_a_key_may_have_so_many_requests_in_progress(make_server: Any, tmp_path: Path) -> None:
    url = fresh_database_url(tmp_path, "sqlite")
    alice, bob = (gridplan(url, "keys", "create", n).stdout.strip() for n in ("alice", "bob"))
    srv = make_server(database_url=url, GRIDPLAN_KEY_MAX_REQUESTS="2", GRIDPLAN_WORKERS="1").start()
    head = (
        f"POST /maps HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {alice}\r\n"
        "Content-Type: application/json\r\nContent-Length: 1000\r\n\r\n{"
    ).encode()
    slow = [socket.create_connection(("127.0.0.1", srv.port), timeout=30) for _ in range(2)]
    try:
        for s in slow:  # two of alice's requests in progress: bodies on their way
            s.sendall(head)
        time.sleep(0.5)
        with srv.client() as c:
            r = c.get("/jobs", params={"limit": 1}, headers=bearer(alice))
            assert_problem(r, 429, "rate_limited")
            assert "in progress" in r.json()["detail"] and int(r.headers["retry-after"]) >= 1
            assert c.get("/jobs", params={"limit": 1}, headers=bearer(bob)).status_code == 200  # another key: unaffected
    finally:
        for s in slow:
            s.close()
    with srv.client() as c:
        deadline = time.monotonic() + 10
        while c.get("/jobs", params={"limit": 1}, headers=bearer(alice)).status_code != 200:  # freed as they end
            assert time.monotonic() < deadline, "alice's slots never came back"
            time.sleep(0.1)
