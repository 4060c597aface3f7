"""What the tests share: grids from text, polling on observable state, problem+json checks,
and the service run in process.

:class:`InProcessServer` is ``create_app(settings)`` with its lifespan running on an event
loop in a background thread, and ``httpx.Client``s whose transport hands each request to
``httpx.ASGITransport`` on that loop: the real app, a real database, no sockets and no
child processes (the ``memory`` queue backend plans in threads). Tests where a process
is the point (faults, durability, restarts, Celery, the browser) use real servers
(``tests/conftest.py``).
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import itertools
import math
import socket
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future
from contextlib import AbstractAsyncContextManager, contextmanager
from typing import Any, TypeVar

import httpx
import numpy as np

T = TypeVar("T")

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
"""MGA* for about 3 s on an idle machine (longer under load)."""

BLOCKER: dict[str, Any] = {**LONG_JOB, "variant": "paper"}
"""LONG_JOB in the paper's variant: about 9 s on an idle machine, for a test that queues much
behind one busy worker before it cancels this job."""


APP_TABLES = {"maps", "jobs", "experiments", "api_keys", "idempotency_keys", "map_layers"}
"""The tables a migrated database holds (besides ``alembic_version``)."""


def table_names(url: str) -> set[str]:
    """The tables of the database at ``url``, ``alembic_version`` left out."""
    from sqlalchemy import create_engine, inspect

    engine = create_engine(url)
    try:
        return set(inspect(engine).get_table_names()) - {"alembic_version"}
    finally:
        engine.dispose()


def grid_of(rows: list[str]) -> np.ndarray:
    """A bool grid from text rows: ``#`` (or ``1``) blocked, anything else free; row 0 first."""
    return np.array([[c in "#1" for c in r] for r in rows], dtype=bool)


def ros_occupancy(grid: np.ndarray, resolution: float, origin: tuple[float, float, float]) -> dict[str, Any]:
    """A request's ``map`` as a ``nav_msgs/OccupancyGrid`` JSON (blocked 100, free 0) with its origin pose."""
    yaw = origin[2]
    pose = {"position": {"x": origin[0], "y": origin[1], "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}}
    info = {"width": int(grid.shape[1]), "height": int(grid.shape[0]), "resolution": resolution, "origin": pose}
    return {"format": "ros_occupancy_grid", "occupancy_grid": {"info": info, "data": (np.asarray(grid).reshape(-1) * 100).astype(int).tolist()}}


def polyline_length(path: list[list[float]]) -> float:
    return sum(math.dist(a, b) for a, b in itertools.pairwise(path))


def until(probe: Callable[[], T | None], timeout: float = 30.0, every: float = 0.05, what: str = "the condition") -> T:
    """Poll ``probe`` until it returns something other than None (or False); its value."""
    deadline = time.monotonic() + timeout
    while True:
        got = probe()
        if got is not None and got is not False:
            return got
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} did not hold within {timeout} s")
        time.sleep(every)


def wait_terminal(client: httpx.Client, job_id: str, timeout: float = 60.0, **kw: Any) -> dict[str, Any]:
    """Poll GET /jobs/{id} until the job is terminal (``kw``: e.g. ``headers``)."""

    def probe() -> dict[str, Any] | None:
        job: dict[str, Any] = client.get(f"/jobs/{job_id}", **kw).json()
        return job if job["status"] in TERMINAL else None

    return until(probe, timeout, what=f"job {job_id} finishing")


def wait_status(client: httpx.Client, job_id: str, status: str, timeout: float = 30.0, **kw: Any) -> dict[str, Any]:
    """Poll GET /jobs/{id} until the job says ``status``."""

    def probe() -> dict[str, Any] | None:
        job: dict[str, Any] = client.get(f"/jobs/{job_id}", **kw).json()
        return job if job["status"] == status else None

    return until(probe, timeout, what=f"job {job_id} being {status}")


def wait_running(client: httpx.Client, job_id: str, timeout: float = 30.0) -> dict[str, Any]:
    """Poll until the job is running on a pool worker; returns /readyz's worker entry for it."""

    def probe() -> dict[str, Any] | None:
        pool = client.get("/readyz").json()["pool"]
        return next((w for w in pool["workers"] if w["job_id"] == job_id), None)

    return until(probe, timeout, what=f"job {job_id} running on a worker")


def job_count(client: httpx.Client, **kw: Any) -> int:
    return int(client.get("/jobs", params={"limit": 1}, **kw).json()["total"])


def assert_problem(resp: httpx.Response, status: int, code: str) -> dict[str, Any]:
    """An RFC 9457 body with our ``code``."""
    assert resp.status_code == status, (resp.status_code, resp.text[:500])
    assert resp.headers["content-type"].startswith(PROBLEM_JSON), resp.headers["content-type"]
    body: dict[str, Any] = resp.json()
    assert body["code"] == code, body
    assert body["status"] == status
    assert isinstance(body["title"], str) and isinstance(body["detail"], str) and body["detail"]
    return body


# -- the service in process ----------------------------------------------------------------


class _LoopTransport(httpx.BaseTransport):
    """A blocking transport that runs each request through ``ASGITransport`` on the app's loop."""

    def __init__(self, app: Any, loop: asyncio.AbstractEventLoop) -> None:
        self._asgi = httpx.ASGITransport(app=app, client=("127.0.0.1", 50000))
        self._loop = loop

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        body = request.read()  # multipart and JSON bodies alike, as bytes

        async def send() -> tuple[int, list[tuple[bytes, bytes]], bytes]:
            req = httpx.Request(request.method, request.url, headers=request.headers, content=body)
            resp = await self._asgi.handle_async_request(req)
            content = await resp.aread()
            return resp.status_code, resp.headers.raw, content

        status, headers, content = asyncio.run_coroutine_threadsafe(send(), self._loop).result()
        return httpx.Response(status, headers=headers, content=content, request=request)


class InProcessServer:
    """``create_app(settings)`` in this process, its lifespan on a loop in a thread."""

    base_url = "http://127.0.0.1:8000"

    def __init__(self, settings: Any) -> None:
        from service.app import create_app

        self.settings = settings
        self.database_url = settings.database_url
        self.app = create_app(settings)
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="in-process-app", daemon=True)
        self._lifespan: AbstractAsyncContextManager[Any] | None = None

    def start(self) -> InProcessServer:
        self._thread.start()
        self._lifespan = self.app.router.lifespan_context(self.app)
        self.call(self._lifespan.__aenter__())
        return self

    def stop(self) -> None:
        if self._lifespan is not None:
            self.call(self._lifespan.__aexit__(None, None, None))
            self._lifespan = None
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(10)

    def call(self, coro: Any, timeout: float = 120.0) -> Any:
        """Run a coroutine on the app's loop (e.g. to reach ``app.state`` safely)."""
        fut: Future[Any] = asyncio.run_coroutine_threadsafe(coro, self._loop)
        return fut.result(timeout)

    @property
    def state(self) -> Any:
        return self.app.state.gridplan

    def transport(self) -> httpx.BaseTransport:
        """An httpx transport into this app (for ``service.client.Client`` too)."""
        return _LoopTransport(self.app, self._loop)

    def client(self, **kw: Any) -> httpx.Client:
        return httpx.Client(base_url=self.base_url, transport=self.transport(), timeout=kw.pop("timeout", 60), **kw)


@contextmanager
def in_process(settings: Any) -> Iterator[InProcessServer]:
    srv = InProcessServer(settings).start()
    try:
        yield srv
    finally:
        srv.stop()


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


def gridplan_cli(url: str, *args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    """``gridplan ARGS`` on the database ``url``, run in this process (``service.cli.main``):
    what a shell would print and return, without a new interpreter per key (``test_cli.py``
    runs the real executable)."""
    from service.cli import main

    argv = [args[0], "--url", url, *args[1:]] if args and args[0] in ("keys", "db") else list(args)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse refusals
            code = exc.code if isinstance(exc.code, int) else 2
    done = subprocess.CompletedProcess(["gridplan", *argv], code, out.getvalue(), err.getvalue())
    if check:
        done.check_returncode()
    return done
