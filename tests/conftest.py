"""Shared fixtures for the service tests, in two layers.

* In process (``app_server``, ``app_client``, ``make_app_server``): ``create_app(settings)``
  with the ``memory`` queue backend, served through ``httpx.ASGITransport``
  (:mod:`tests.support`): validation, the API's shape, auth, idempotency, bad input.
* A real ``gridplan serve`` on a free loopback port (``server``, ``client``,
  ``make_server``, ``make_module_server``): the same command users run, as a subprocess,
  where a process is the point (faults, durability, restarts, sockets, the browser).

Each server gets its own database: a temporary SQLite file by default, or a new database
on PostgreSQL (``GRIDPLAN_TEST_DATABASE_URL`` or the local one) where a test asks for it.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.support import InProcessServer

ROOT = Path(__file__).resolve().parent.parent
DB_ENV = "GRIDPLAN_TEST_DATABASE_URL"

# Defaults every test server gets: small and quick, overridable per server.
SERVER_ENV = {
    "GRIDPLAN_WORKERS": "2",
    "GRIDPLAN_KILL_GRACE_S": "2",
    "GRIDPLAN_MAX_TIMEOUT_S": "120",
    "GRIDPLAN_LOG_LEVEL": "warning",
}


# Limits of the shared server; tests/service/test_bad_input.py sizes its inputs from them.
SHARED_SERVER_LIMITS = {
    "GRIDPLAN_MAX_CELLS": "40000",
    "GRIDPLAN_MAX_BODY_BYTES": "1000000",
    "GRIDPLAN_MAX_WAIT_S": "60",
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


PG_DEFAULT = "postgresql+psycopg://postgres@127.0.0.1:5432/test"


def postgres_base_url() -> str:
    """The PostgreSQL server the tests use: ``GRIDPLAN_TEST_DATABASE_URL`` or the local one.
    Skips the test when it is unreachable, except under ``GRIDPLAN_REQUIRE_SERVICES=1`` (CI)."""
    base = os.environ.get(DB_ENV) or PG_DEFAULT
    from sqlalchemy import create_engine, text

    try:
        engine = create_engine(base)
        with engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        engine.dispose()
    except Exception as exc:  # noqa: BLE001 - any failure means "absent"
        reason = f"PostgreSQL at {base} is not reachable ({type(exc).__name__})"
        if os.environ.get("GRIDPLAN_REQUIRE_SERVICES") == "1":
            pytest.fail(f"GRIDPLAN_REQUIRE_SERVICES=1 but {reason}")
        pytest.skip(reason)
    return base


def fresh_database_url(directory: Path, backend: str | None = None) -> str:
    """An empty database for one server: a new SQLite file in ``directory`` by default;
    with ``GRIDPLAN_TEST_DATABASE_URL`` set or ``backend="postgresql"``, a new database
    on that PostgreSQL server."""
    base = os.environ.get(DB_ENV)
    if backend == "postgresql":
        base = postgres_base_url()
    elif backend == "sqlite" or not base:
        directory.mkdir(parents=True, exist_ok=True)
        return f"sqlite:///{directory / 'gridplan.db'}"
    import uuid

    from sqlalchemy.engine import make_url

    name = f"gridplan_test_{uuid.uuid4().hex[:12]}"
    _postgres_admin(base, f'CREATE DATABASE "{name}"')
    return make_url(base).set(database=name).render_as_string(hide_password=False)


def drop_postgres_database(url: str) -> None:
    """Drop a database :func:`fresh_database_url` made on PostgreSQL (connections and all)."""
    from sqlalchemy.engine import make_url

    _postgres_admin(postgres_base_url(), f'DROP DATABASE IF EXISTS "{make_url(url).database}" WITH (FORCE)')


def _postgres_admin(base: str, sql: str) -> None:
    """One statement outside a transaction (CREATE/DROP DATABASE) on the server of ``base``."""
    from sqlalchemy import create_engine, text

    engine = create_engine(base, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.execute(text(sql))
    engine.dispose()


class ServerProcess:
    """``python -m service serve`` in its own session (process group), logs to a file."""

    def __init__(self, database_url: str, log_path: Path, **env: str) -> None:
        self.database_url = database_url
        self.log_path = log_path
        self.env = {**SERVER_ENV, **env}
        self.port = free_port()
        self.base_url = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen[bytes] | None = None
        self._groups: list[int] = []

    def start(self, timeout: float = 180.0) -> ServerProcess:
        env = {
            **os.environ,
            **self.env,
            "GRIDPLAN_DATABASE_URL": self.database_url,
            "GRIDPLAN_PORT": str(self.port),
        }
        with open(self.log_path, "ab") as log:
            self.proc = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "service",
                    "serve",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    str(self.port),
                ],
                cwd=ROOT,
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        self._groups.append(self.proc.pid)
        self.wait_ready(timeout)
        return self

    def wait_ready(self, timeout: float) -> dict[str, Any]:
        """Wait for /readyz with every pool worker ready (so tests do not race warm-up)."""
        deadline = time.monotonic() + timeout
        last: Any = None
        while time.monotonic() < deadline:
            assert self.proc is not None
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}; log:\n{self.log()}")
            try:
                r = httpx.get(f"{self.base_url}/readyz", timeout=2)
                last = r.json()
                if r.status_code == 200 and last["pool"]["ready_workers"] == last["pool"]["size"]:
                    return last  # type: ignore[no-any-return]
            except httpx.HTTPError as exc:
                last = exc
            time.sleep(0.1)
        raise RuntimeError(f"server not ready after {timeout} s ({last!r}); log:\n{self.log()}")

    def kill(self) -> None:
        """SIGKILL the server process only (its pool is orphaned, as in a real crash)."""
        assert self.proc is not None
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)

    def stop(self) -> None:
        """End every process this server started (its process groups), gently then hard."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                pass
        for pgid in self._groups:
            try:
                os.killpg(pgid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if self.proc is not None:
            self.proc.wait(10)

    def client(self, **kw: Any) -> httpx.Client:
        return httpx.Client(base_url=self.base_url, timeout=kw.pop("timeout", 60), **kw)

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-5000:]
        except OSError:
            return ""


@pytest.fixture(scope="session", params=["sqlite", "postgresql"])
def server(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerProcess]:
    """One shared server per database backend for the API tests (small size limits, so
    the bad-input tests stay small): every test using it runs on SQLite and PostgreSQL."""
    d = tmp_path_factory.mktemp(f"server-{request.param}")
    srv = ServerProcess(fresh_database_url(d, request.param), d / "server.log", **SHARED_SERVER_LIMITS).start()
    yield srv
    srv.stop()


@pytest.fixture(scope="session")
def client(server: ServerProcess) -> Iterator[httpx.Client]:
    with server.client() as c:
        yield c


IN_PROCESS_SETTINGS: dict[str, Any] = {
    "queue": "memory",
    "workers": 2,
    "kill_grace_s": 2.0,
    "max_timeout_s": 120.0,
    "log_level": "warning",
    "max_cells": 40000,
    "max_body_bytes": 1_000_000,
    "max_wait_s": 60.0,
}
"""The in-process servers' settings (the limits of the shared real server, so bad-input tests size alike)."""


def in_process_server(database_url: str, **overrides: Any) -> InProcessServer:
    """A migrated database and the app on it, started (stop it with ``.stop()``)."""
    from service.settings import Settings
    from service.storage import migrate

    migrate.upgrade(database_url)
    return InProcessServer(Settings(database_url=database_url, **{**IN_PROCESS_SETTINGS, **overrides})).start()


@pytest.fixture(scope="session", params=["sqlite", "postgresql"])
def app_server(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[InProcessServer]:
    """One shared in-process server per database backend: every test using it runs on both."""
    srv = in_process_server(fresh_database_url(tmp_path_factory.mktemp(f"app-{request.param}"), request.param))
    yield srv
    srv.stop()


@pytest.fixture(scope="session")
def app_client(app_server: InProcessServer) -> Iterator[httpx.Client]:
    with app_server.client() as c:
        yield c


def _keeping(new: Callable[..., Any], directory: Path) -> Iterator[Callable[..., Any]]:
    """A factory fixture's body: ``make(database_url=None, **settings)`` returns
    ``new(directory, k, database_url, **settings)`` (``k`` counts the servers made so far);
    every server it made is stopped after the test (or module)."""
    started: list[Any] = []

    def make(database_url: str | None = None, **settings: Any) -> Any:
        srv = new(directory, len(started), database_url, **settings)
        started.append(srv)
        return srv

    yield make
    for srv in started:
        srv.stop()


def _app_server_in(directory: Path, k: int, database_url: str | None, **overrides: Any) -> InProcessServer:
    return in_process_server(database_url or fresh_database_url(directory / f"app{k}"), **overrides)


def _server_in(directory: Path, k: int, database_url: str | None, **env: str) -> ServerProcess:
    return ServerProcess(database_url or fresh_database_url(directory), directory / f"server{k}.log", **env)


@pytest.fixture
def make_app_server(tmp_path: Path) -> Iterator[Any]:
    """Factory for a dedicated in-process server (its own settings, e.g. auth or limits); stopped after the test."""
    yield from _keeping(_app_server_in, tmp_path)


@pytest.fixture(scope="module")
def make_module_app_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """The same factory for in-process servers shared by one test module."""
    yield from _keeping(_app_server_in, tmp_path_factory.mktemp("module-app"))


@pytest.fixture
def make_server(tmp_path: Path) -> Iterator[Any]:
    """Factory for a dedicated server (tests that kill or reconfigure it); all stopped after the test."""
    yield from _keeping(_server_in, tmp_path)


@pytest.fixture(scope="module")
def make_module_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """The same factory for servers shared by one test module; stopped after the module."""
    yield from _keeping(_server_in, tmp_path_factory.mktemp("module-server"))
