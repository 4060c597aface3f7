"""Helpers shared by the service tests (plain functions; fixtures live in tests/conftest.py)."""

from __future__ import annotations

import itertools
import math
import socket
import time
from typing import Any

import httpx

TERMINAL = {"succeeded", "failed", "cancelled"}
PROBLEM_JSON = "application/problem+json"

# A job that runs for many seconds unless stopped: MGA* with a large population and
# many generations (it polls its termination between generations).
LONG_JOB: dict[str, Any] = {
    "map": {"preset": "paper-env1"},
    "algorithm": "mga",
    "params": {"iterations": 1000, "population": 2000, "max_population": 20000},
    "timeout_s": 90,
    "seed": 7,
}


def polyline_length(path: list[list[float]]) -> float:
    return sum(math.dist(a, b) for a, b in itertools.pairwise(path))


def wait_terminal(client: httpx.Client, job_id: str, timeout: float = 60.0) -> dict[str, Any]:
    """Poll GET /jobs/{id} until the job is terminal."""
    deadline = time.monotonic() + timeout
    while True:
        job = client.get(f"/jobs/{job_id}").json()
        if job["status"] in TERMINAL:
            return job  # type: ignore[no-any-return]
        if time.monotonic() > deadline:
            raise AssertionError(f"job {job_id} still {job['status']} after {timeout} s")
        time.sleep(0.05)


def wait_running(client: httpx.Client, job_id: str, timeout: float = 30.0) -> dict[str, Any]:
    """Poll until the job is running on a worker; returns /readyz's worker entry for it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pool = client.get("/readyz").json()["pool"]
        for w in pool["workers"]:
            if w["job_id"] == job_id:
                return w  # type: ignore[no-any-return]
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} never ran")


def job_count(client: httpx.Client) -> int:
    return int(client.get("/jobs", params={"limit": 1}).json()["total"])


def assert_problem(resp: httpx.Response, status: int, code: str) -> dict[str, Any]:
    """An RFC 9457 body with our ``code``."""
    assert resp.status_code == status, (resp.status_code, resp.text[:500])
    assert resp.headers["content-type"].startswith(PROBLEM_JSON), resp.headers["content-type"]
    body = resp.json()
    assert body["code"] == code, body
    assert body["status"] == status
    assert isinstance(body["title"], str) and isinstance(body["detail"], str) and body["detail"]
    return body  # type: ignore[no-any-return]


def read_answer(sock: socket.socket) -> bytes:
    """One HTTP/1.1 answer (head and its Content-Length body) off a raw socket."""
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = sock.recv(65536)
        assert chunk, f"closed after {data[:300]!r}"
        data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    length = int(next(ln.split(b":")[1] for ln in head.split(b"\r\n") if ln.lower().startswith(b"content-length")))
    while len(body) < length:
        chunk = sock.recv(65536)
        assert chunk, "closed inside the body"
        body += chunk
    return head + b"\r\n\r\n" + body
