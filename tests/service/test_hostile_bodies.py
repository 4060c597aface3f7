"""Request bodies that must neither stall the event loop nor take unbounded memory, over real HTTP.

* /healthz answers while a gzip bomb is being inflated and parsed (ordering: a probe started
  once the body is sent is answered before the body is), and neither the bomb nor a legal
  4096² gzip JSON map leaves a memory peak (the server's VmHWM; the old path peaked gigabytes
  higher); the legal map is stored exactly, and the same grid inline in a plan is accepted;
* a grid past GRIDPLAN_MAX_CELLS is refused as map_too_large as soon as it is seen: before
  it inflates past the byte limit, and before the client has sent the rest;
* RSS comes back after a refused bomb, and the cell limit sets the inflation limit.

Speed is the bench's business (``python -m bench.hostile_bodies``); nothing here times anything.
"""

from __future__ import annotations

import gzip
import json
import socket
import threading
import time
import zlib
from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
import pytest
from pydantic import ValidationError

from service.api.schemas import PlanRequest
from service.settings import legal_body_bytes
from tests.conftest import ServerProcess
from tests.support import assert_problem, job_count

GZ = {"Content-Type": "application/json", "Content-Encoding": "gzip"}


def zero_bomb(inflated: int, plan: bool = False) -> bytes:
    """``{"grid": [[0,0,...]]}`` (in a plan: ``{"map": {"grid": ...}}``) of ``inflated`` bytes, gzipped piece by piece."""
    comp = zlib.compressobj(9, zlib.DEFLATED, 16 + zlib.MAX_WBITS)
    out = [comp.compress(b'{"map": {"grid": [[' if plan else b'{"grid": [[')]
    piece = b"0," * (1 << 20)
    for _ in range(inflated // len(piece)):
        out.append(comp.compress(piece))
    out += [comp.compress(b"0]]}}" if plan else b"0]]}"), comp.flush()]
    return b"".join(out)


def status_kib(pid: int, field: str) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise AssertionError(f"no {field}")


def request_bytes(port: int, path: str, body: bytes, headers: dict[str, str]) -> bytes:
    head = f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Length: {len(body)}\r\nConnection: close\r\n"
    head += "".join(f"{k}: {v}\r\n" for k, v in headers.items())
    return head.encode() + b"\r\n" + body


def status_of(reply: bytes) -> int:
    return int(reply.split(b" ", 2)[1])


def send_and_probe(server: ServerProcess, path: str, body: bytes) -> tuple[bytes, list[tuple[float, int]], float]:
    """Send a whole request, then probe /healthz on another connection until its reply is in:
    (the reply, each probe's (answer time, status), the reply's time)."""
    probes: list[tuple[float, int]] = []
    done = threading.Event()
    sent = threading.Event()

    def probe() -> None:
        sent.wait(60)
        with httpx.Client(base_url=server.base_url, timeout=120) as c:
            while not done.is_set():
                r = c.get("/healthz")
                probes.append((time.monotonic(), r.status_code))

    t = threading.Thread(target=probe, daemon=True)
    t.start()
    with socket.create_connection(("127.0.0.1", server.port), timeout=300) as s:
        s.sendall(request_bytes(server.port, path, body, GZ))
        sent.set()
        reply = b""
        while chunk := s.recv(65536):
            reply += chunk
    answered = time.monotonic()
    done.set()
    t.join(120)
    return reply, probes, answered


@pytest.fixture(scope="module")
def big(make_module_server: Any) -> ServerProcess:
    """Default cell and body limits (4096² cells, the inflation limit they imply), one worker."""
    return make_module_server(GRIDPLAN_WORKERS="1").start()  # type: ignore[no-any-return]


@pytest.fixture
def bc(big: ServerProcess) -> Iterator[httpx.Client]:
    with big.client(timeout=300) as c:
        yield c


def test_healthz_answers_while_a_bomb_is_read(big: ServerProcess, bc: httpx.Client) -> None:
    bomb = zero_bomb(200 * 1024 * 1024)  # a fifth of a megabyte, under the old fixed limit of 256 MiB
    assert len(bomb) < 400_000
    assert big.proc is not None
    rss_before = status_kib(big.proc.pid, "VmRSS")
    peak_before = max(status_kib(big.proc.pid, "VmHWM"), rss_before)
    jobs = job_count(bc)
    reply, probes, answered = send_and_probe(big, "/maps", bomb)
    assert status_of(reply) == 413 and b'"code":"map_too_large"' in reply, reply[:400]
    assert probes and probes[0][1] == 200
    assert probes[0][0] < answered  # the first probe sent after the bomb was answered before it
    # no peak: the bomb was never inflated whole nor parsed into objects (the old path peaked at 7 GB)
    assert status_kib(big.proc.pid, "VmHWM") - peak_before < 400 * 1024
    assert status_kib(big.proc.pid, "VmRSS") - rss_before < 150 * 1024  # and what it took came back
    assert job_count(bc) == jobs and bc.get("/healthz").status_code == 200


def test_a_legal_4096_squared_gzip_map_is_accepted_and_healthz_answers_meanwhile(big: ServerProcess, bc: httpx.Client) -> None:
    rng = np.random.default_rng(4096)
    grid = rng.random((4096, 4096)) < 0.02
    grid[0, 0] = grid[-1, -1] = False
    rows = json.dumps(grid.astype(np.uint8).tolist())
    assert big.proc is not None
    peak_before = max(status_kib(big.proc.pid, "VmHWM"), status_kib(big.proc.pid, "VmRSS"))
    reply, probes, answered = send_and_probe(big, "/maps", gzip.compress(('{"grid": ' + rows + "}").encode(), 6))
    assert status_of(reply) in (200, 201), reply[:400]
    assert status_kib(big.proc.pid, "VmHWM") - peak_before < 400 * 1024  # lists of 16.7 M cells took 1 GB more
    info = json.loads(reply.split(b"\r\n\r\n", 1)[1])
    assert (info["width"], info["height"], info["blocked_cells"]) == (4096, 4096, int(grid.sum()))
    assert probes and probes[0][1] == 200 and probes[0][0] < answered
    stored = bc.get(f"/maps/{info['id']}").json()
    assert np.array_equal(np.asarray(stored["grid"], dtype=bool), grid)
    # the same grid inline in POST /plan, as booleans this time: the same map id
    bools = json.dumps(grid.tolist())
    plan = '{"map": {"grid": ' + bools + '}, "start": [0, 0], "goal": [4095, 4095], "algorithm": "astar"}'
    r = bc.post("/plan", params={"wait": 0}, content=gzip.compress(plan.encode(), 6), headers=GZ)
    assert r.status_code == 202, r.text[:400]
    assert r.json()["map_id"] == info["id"]


# ---- a server with a small cell limit -------------------------------------------------------------


@pytest.fixture(scope="module")
def small(make_module_server: Any) -> ServerProcess:
    return make_module_server(  # type: ignore[no-any-return]
        GRIDPLAN_MAX_CELLS="250000", GRIDPLAN_BODY_TIMEOUT_S="2", GRIDPLAN_WORKERS="1"
    ).start()


@pytest.fixture
def sc(small: ServerProcess) -> Iterator[httpx.Client]:
    with small.client() as c:
        yield c


def test_grid_past_the_cell_limit_is_refused_before_the_byte_limit(sc: httpx.Client) -> None:
    # 300 MiB inflated: past the 3.3 MB the cell limit allows and the old fixed 256 MiB; the cells decide first
    for route, body in (("/maps", zero_bomb(300 << 20)), ("/plan", zero_bomb(300 << 20, plan=True))):
        body_json = assert_problem(sc.post(route, content=body, headers=GZ), 413, "map_too_large")
        assert body_json["details"] == {"limit": 250000} and "250000" in body_json["detail"]
    # OccupancyGrid data too, and plain (not gzip) bodies
    data = b'{"format": "ros_occupancy_grid", "occupancy_grid": {"info": {"width": 1, "height": 1, "resolution": 1}, "data": ['
    data += b"0," * 300_000 + b"0]}}"
    assert_problem(sc.post("/maps", content=data, headers={"Content-Type": "application/json"}), 413, "map_too_large")
    assert sc.get("/healthz").status_code == 200


def test_grid_past_the_cell_limit_is_refused_before_the_body_ends(small: ServerProcess) -> None:
    # 300 000 cells sent, then nothing: the refusal comes from what arrived. A server that waited
    # for the whole body would answer 408 request_timeout instead.
    head = b'{"grid": [' + b",".join([b"[" + b",".join([b"0"] * 1000) + b"]"] * 300)
    with socket.create_connection(("127.0.0.1", small.port), timeout=60) as s:
        s.sendall(
            f"POST /maps HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: {len(head) + 10_000}\r\n\r\n".encode()
            + head
        )
        reply = b""
        while chunk := s.recv(65536):
            reply += chunk
            if b"\r\n\r\n" in reply and reply.endswith(b"}"):
                break
    assert status_of(reply) == 413 and b'"code":"map_too_large"' in reply, reply[:400]


def test_the_cell_limit_sets_the_inflation_limit(sc: httpx.Client) -> None:
    limit = legal_body_bytes(250000)
    grid = np.zeros((500, 500), dtype=bool)
    grid[1, 1:] = True
    compact = json.dumps({"grid": grid.tolist()}).encode()  # 7 bytes a cell: under the limit
    assert len(compact) < limit
    assert sc.post("/maps", content=gzip.compress(compact), headers=GZ).status_code in (200, 201)
    indented = json.dumps({"grid": grid.tolist()}, indent=8).encode()  # pretty-printed: past it
    assert len(indented) > limit
    body = assert_problem(sc.post("/maps", content=gzip.compress(indented), headers=GZ), 413, "body_too_large")
    assert str(limit) in body["detail"]


def test_other_fields_are_bounded(sc: httpx.Client) -> None:
    body = {"map": {"preset": "paper-env1"}, "algorithm": "astar", "params": {"x": [0] * 600_000}}
    raw = gzip.compress(json.dumps(body).encode())
    assert_problem(sc.post("/plan", content=raw, headers=GZ), 413, "body_too_large")


@pytest.mark.parametrize(
    ("grid", "where"),
    [
        ([[0, 1], [1, 0.5]], "map.grid.grid.1.1.bool"),
        ([[0, 1], [1, "1"]], "map.grid.grid.1.1.bool"),
        ([[0, 1], [1, 2]], "map.grid.grid.1.1.bool"),
        ([[0, 1], 7], "map.grid.grid.1"),
        ([[0, 1], []], "map.grid.grid.1"),
        ([], "map.grid.grid"),
    ],
)
def test_bad_cells_in_a_gzip_body_are_named(sc: httpx.Client, grid: Any, where: str) -> None:
    body = {"map": {"grid": grid}, "start": [0, 0], "goal": [1, 0], "algorithm": "astar"}
    try:  # what pydantic says of the lists (the old path): the same detail and errors, gzip or not
        PlanRequest.model_validate(body)
    except ValidationError as exc:
        first = exc.errors()[0]
        expected = {"detail": ".".join(str(p) for p in first["loc"]) + ": " + first["msg"],
                    "errors": [[str(p) if not isinstance(p, int) else p for p in e["loc"]] for e in exc.errors()]}
    assert expected["detail"].startswith(where + ":")
    for raw, headers in ((json.dumps(body).encode(), {"Content-Type": "application/json"}),
                         (gzip.compress(json.dumps(body).encode()), GZ)):
        problem = assert_problem(sc.post("/plan", content=raw, headers=headers), 422, "invalid_map")
        assert problem["detail"] == expected["detail"]
        assert [e["loc"][1:] for e in problem["errors"]] == expected["errors"]


def test_ragged_and_1e0_grids_keep_their_answers(sc: httpx.Client) -> None:
    ragged = b'{"grid": [[0, 1, 0], [1, 0]]}'
    problem = assert_problem(sc.post("/maps", content=gzip.compress(ragged), headers=GZ), 422, "invalid_map")
    assert problem["detail"] == "grid is not rectangular: row 1 has 2 cells, row 0 has 3"
    odd = b'{"grid": [[1e0, -0.0, 0.00], [true, 1.0, 0]]}'  # numbers pydantic takes as 0 and 1
    r = sc.post("/maps", content=odd, headers={"Content-Type": "application/json"})
    assert r.status_code in (200, 201) and r.json()["blocked_cells"] == 3, r.text
