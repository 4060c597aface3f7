"""Connection hygiene of ``gridplan serve`` on raw sockets: header and body timeouts extended
by a minimum data rate, idle keep-alive, bounded headers, the drain after an early answer,
and the connection cap (stalled connections evicted, probes answered past it, 503 for the rest).

Two module servers with short timeouts and a cap of 20 (see their fixtures); no API key,
loopback, so authentication is off and only the connection guard is under test.
"""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from tests.conftest import ServerProcess
from tests.support import LONG_JOB, read_answer

HOST = b"Host: 127.0.0.1\r\n"


@pytest.fixture(scope="module")
def quick(make_module_server: Any) -> ServerProcess:
    """Short timeouts: headers 1 s (at most 2 s), body 1 s, keep-alive 1 s; 500 bytes/s extend them."""
    return make_module_server(  # type: ignore[no-any-return]
        GRIDPLAN_WORKERS="1",
        GRIDPLAN_HEADER_TIMEOUT_S="1",
        GRIDPLAN_HEADER_TIMEOUT_MAX_S="2",
        GRIDPLAN_BODY_TIMEOUT_S="1",
        GRIDPLAN_MIN_DATA_RATE="500",
        GRIDPLAN_KEEP_ALIVE_S="1",
    ).start()


@pytest.fixture(scope="module")
def capped(make_module_server: Any) -> ServerProcess:
    """At most 20 connections (headroom 16), long timeouts, Retry-After 7."""
    return make_module_server(  # type: ignore[no-any-return]
        GRIDPLAN_WORKERS="1",
        GRIDPLAN_MAX_CONNECTIONS="20",
        GRIDPLAN_KEEP_ALIVE_S="60",
        GRIDPLAN_RETRY_AFTER_S="7",
    ).start()


def connect(srv: ServerProcess, timeout: float = 15.0) -> socket.socket:
    return socket.create_connection(("127.0.0.1", srv.port), timeout=timeout)


def closed(sock: socket.socket, within: float) -> bool:
    """Whether the server closes ``sock`` within ``within`` seconds (reading and dropping what it sends)."""
    sock.settimeout(within)
    try:
        while sock.recv(65536):
            pass
    except TimeoutError:
        return False
    except OSError:  # reset
        return True
    return True


def trickle(sock: socket.socket, data: bytes, every_s: float, until: float) -> float:
    """Send ``data`` a byte at a time every ``every_s`` until the server answers or closes; the seconds it took."""
    t0 = time.monotonic()
    sock.settimeout(every_s)
    for b in data:
        try:
            sock.sendall(bytes([b]))
            if sock.recv(1, socket.MSG_PEEK):
                break
        except TimeoutError:
            pass
        except OSError:
            break
        assert time.monotonic() - t0 < until, "still open"
    return time.monotonic() - t0


def status(answer: bytes) -> int:
    return int(answer.split(b" ", 2)[1])


def code(answer: bytes) -> str:
    return str(json.loads(answer.partition(b"\r\n\r\n")[2])["code"])


# ---- timeouts ---------------------------------------------------------------------------------------


def test_headers_trickled_a_byte_at_a_time_get_408(quick: ServerProcess) -> None:
    with connect(quick) as s:
        took = trickle(s, b"GET /healthz HTTP/1.1\r\n" + HOST + b"X-Pad: " + b"a" * 100 + b"\r\n\r\n", 0.25, 10)
        answer = read_answer(s)
        assert status(answer) == 408 and code(answer) == "request_timeout", answer[:300]
        assert b"connection: close" in answer.lower()
        assert 0.9 <= took < 4, took
        assert closed(s, 2)


def test_headers_at_the_minimum_rate_get_more_time_up_to_the_maximum(quick: ServerProcess) -> None:
    def send_at(rate_bytes_s: float, pad: int) -> tuple[float, bytes]:
        head = b"GET /healthz HTTP/1.1\r\n" + HOST + b"X-Pad: " + b"a" * pad + b"\r\n\r\n"
        with connect(quick) as s:
            t0 = time.monotonic()
            for i in range(0, len(head), 100):
                try:
                    s.sendall(head[i : i + 100])
                except OSError:
                    break
                time.sleep(100 / rate_bytes_s)
            return time.monotonic() - t0, read_answer(s)

    took, answer = send_at(1000, 1300)  # 1.4 s of headers at 1000 B/s: past 1 s, within 1 + 1400/500 s and 2 s
    assert took > 1.2 and status(answer) == 200, (took, answer[:200])
    took, answer = send_at(1000, 2600)  # 2.7 s of headers: past the 2 s maximum, whatever the rate
    assert status(answer) == 408 and code(answer) == "request_timeout", answer[:200]


def test_a_silent_connection_and_an_idle_keep_alive_are_closed(quick: ServerProcess) -> None:
    with connect(quick) as s:
        t0 = time.monotonic()
        assert closed(s, 5) and 0.9 <= time.monotonic() - t0 < 4  # nothing sent: closed without a word
    with connect(quick) as s:
        s.sendall(b"GET /healthz HTTP/1.1\r\n" + HOST + b"\r\n")
        assert status(read_answer(s)) == 200
        s.sendall(b"GET /healthz HTTP/1.1\r\n" + HOST + b"\r\n")  # keep-alive works
        assert status(read_answer(s)) == 200
        t0 = time.monotonic()
        assert closed(s, 5) and 0.9 <= time.monotonic() - t0 < 4  # then idle for GRIDPLAN_KEEP_ALIVE_S


@pytest.mark.parametrize("pieces", [1, 10], ids=["one-write", "in-pieces"])
def test_headers_over_64_kib_get_431(quick: ServerProcess, pieces: int) -> None:
    head = b"GET /healthz HTTP/1.1\r\n" + HOST + b"X-Big: " + b"a" * 70_000 + b"\r\n\r\n"
    step = len(head) // pieces + 1
    with connect(quick) as s:
        for i in range(0, len(head), step):  # in pieces, the server sees them before the headers end
            try:
                s.sendall(head[i : i + step])
            except OSError:
                break
            time.sleep(0.05 if pieces > 1 else 0)
        answer = read_answer(s)
    assert status(answer) == 431 and code(answer) == "headers_too_large", answer[:200]


def test_a_body_trickle_gets_408_and_a_slow_honest_body_does_not(quick: ServerProcess) -> None:
    with connect(quick) as s:
        s.sendall(b"POST /maps HTTP/1.1\r\n" + HOST + b"Content-Type: application/json\r\nContent-Length: 1000\r\n\r\n")
        took = trickle(s, b'{"grid": [[0, 1]]' + b" " * 983, 0.3, 10)
        answer = read_answer(s)
    assert status(answer) == 408 and code(answer) == "request_timeout"
    assert 0.9 <= took < 4, took
    # 3 s of body at 1000 B/s: three times the 1 s body timeout, yet within 1 s + 1 s per 500 bytes
    body = b'{"grid": [[0, 1], [1, 0]]}' + b" " * 2974
    with connect(quick) as s:
        s.sendall(b"POST /maps HTTP/1.1\r\n" + HOST + b"Content-Type: application/json\r\nContent-Length: %d\r\n\r\n" % len(body))
        t0 = time.monotonic()
        for i in range(0, len(body), 100):
            s.sendall(body[i : i + 100])
            time.sleep(0.1)
        answer = read_answer(s)
        assert time.monotonic() - t0 > 2.5
    assert status(answer) in (200, 201), answer[:300]


def test_a_body_left_over_after_an_early_answer_is_drained_within_bounds(quick: ServerProcess) -> None:
    head = b"POST /no/such/route HTTP/1.1\r\n" + HOST + b"Content-Length: 100000\r\n\r\n"
    with connect(quick) as s:  # sent in full: discarded, and the connection serves the next request
        s.sendall(head + b"x" * 1000)
        assert status(read_answer(s)) == 404
        s.sendall(b"x" * 99_000 + b"GET /healthz HTTP/1.1\r\n" + HOST + b"\r\n")
        assert status(read_answer(s)) == 200
    with connect(quick) as s:  # trickled: closed once the body timeout (1 s) and its data rate are spent
        s.sendall(head + b"x")
        assert status(read_answer(s)) == 404
        took = trickle(s, b"x" * 1000, 0.3, 15)
        assert 0.9 <= took < 5, took


# ---- the connection cap ----------------------------------------------------------------------------


@pytest.fixture
def sockets() -> Iterator[list[socket.socket]]:
    opened: list[socket.socket] = []
    yield opened
    for s in opened:
        s.close()


def test_stalled_connections_past_the_cap_are_evicted_oldest_first(capped: ServerProcess, sockets: list[socket.socket]) -> None:
    idle = []
    for _ in range(5):  # keep-alive connections that have done a request and wait
        s = connect(capped)
        s.sendall(b"GET /healthz HTTP/1.1\r\n" + HOST + b"\r\n")
        assert status(read_answer(s)) == 200
        idle.append(s)
    sockets.extend(idle)
    stalled = []
    for _ in range(4):  # four waves of 15, each stuck in its request line: three times what the cap leaves
        for _ in range(15):
            s = connect(capped)
            s.sendall(b"GET /heal")
            stalled.append(s)
        time.sleep(0.7)  # the wave is stalled (STALL_S): the next one evicts it, not the idle connections
    sockets.extend(stalled)
    with httpx.Client(base_url=capped.base_url, timeout=10) as c:
        assert c.get("/healthz").status_code == 200
        assert c.get("/jobs", params={"limit": 1}).status_code == 200
    alive = [not closed(s, 0.05) for s in stalled]
    assert sum(alive) <= 15, sum(alive)  # at most the cap less the idle five
    assert not any(alive[:30]) and all(alive[-10:]), alive  # the oldest went, the newest are kept
    for s in idle:  # stalled ones went first: the idle keep-alive connections are still served
        s.sendall(b"GET /healthz HTTP/1.1\r\n" + HOST + b"\r\n")
        assert status(read_answer(s)) == 200


def test_slow_bodies_past_the_cap_are_evicted_and_honest_uploads_are_not(
    capped: ServerProcess, sockets: list[socket.socket]
) -> None:
    body = b'{"grid": [[0, 1], [1, 1]]}' + b" " * 3974
    honest = connect(capped)  # 4000 bytes at 1000 B/s: within the minimum rate
    honest.sendall(b"POST /maps HTTP/1.1\r\n" + HOST + b"Content-Type: application/json\r\nContent-Length: %d\r\n\r\n" % len(body))
    sockets.append(honest)
    trickles = []
    for _ in range(19):  # the other slots: bodies that brought one byte and then nothing
        s = connect(capped)
        s.sendall(b"POST /maps HTTP/1.1\r\n" + HOST + b"Content-Type: application/json\r\nContent-Length: 1000\r\n\r\n{")
        trickles.append(s)
    sockets.extend(trickles)
    answers, kept = [], []
    try:
        for i in range(0, len(body), 100):
            honest.sendall(body[i : i + 100])
            time.sleep(0.1)
            if i % 400 == 0 and i >= 800:  # newcomers past the cap while the upload goes on; they stay
                kept.append(c := httpx.Client(base_url=capped.base_url, timeout=10))
                answers.append(c.get("/jobs", params={"limit": 1}).status_code)
        assert answers and set(answers) == {200}, answers  # each evicted a trickle, not a 503
        assert status(read_answer(honest)) in (200, 201)  # the honest upload was never the one to go
        assert sum(closed(s, 0.05) for s in trickles) == len(answers)
    finally:
        for c in kept:
            c.close()


def test_past_the_cap_probes_answer_and_the_rest_get_503(capped: ServerProcess, sockets: list[socket.socket]) -> None:
    plan = json.dumps({**LONG_JOB, "seed": 99}).encode()
    head = b"POST /plan?wait=20 HTTP/1.1\r\n" + HOST + b"Content-Type: application/json\r\nContent-Length: %d\r\n\r\n" % len(plan)
    for _ in range(20):  # every slot in a request that keeps up: waiting for a long plan
        s = connect(capped)
        s.sendall(head + plan)
        sockets.append(s)
    time.sleep(1.0)
    try:
        with httpx.Client(base_url=capped.base_url, timeout=10) as c:
            assert c.get("/healthz").status_code == 200
            assert c.get("/readyz").status_code == 200
        with httpx.Client(base_url=capped.base_url, timeout=10) as c:
            r = c.get("/jobs", params={"limit": 1})
            assert r.status_code == 503 and r.json()["code"] == "too_many_connections", r.text
            assert r.headers["retry-after"] == "7" and r.headers["connection"] == "close"
    finally:
        for s in sockets:
            s.close()
        sockets.clear()
    deadline = time.monotonic() + 10
    while True:  # the slots come back as the server sees the closes
        with httpx.Client(base_url=capped.base_url, timeout=10) as c:
            if (r := c.get("/jobs", params={"status": ["queued", "running"], "limit": 500})).status_code == 200:
                for job in r.json()["items"]:
                    c.delete(f"/jobs/{job['id']}")
                break
        assert time.monotonic() < deadline, "no slot came back"
        time.sleep(0.1)
