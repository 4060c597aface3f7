"""The database: reads on any thread, writes group-committed by one writer thread.

All writes go through :class:`Writer`, one thread with its own connection: operations
queued while a transaction runs are committed together in the next one, so under load
many jobs share one commit (and one fsync), SQLite always has a single writer, and the
event loop never waits on the database: it only awaits a future.

A write that cannot start within its deadline, or whose transaction fails because the
database is locked, read-only, full or gone, fails with
:class:`~service.errors.StorageUnavailable` (503 with Retry-After); the writer records
it so ``/readyz`` says not ready until a write succeeds again.
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime as dt
import logging
import queue
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from sqlalchemy import Connection, Engine, text
from sqlalchemy.exc import DBAPIError, OperationalError

from ..errors import StorageUnavailable
from ..jobs import repository as repo
from ..jobs.records import JobRecord
from ..maps.packing import PackedMap

__all__ = ["Store", "Writer"]

log = logging.getLogger("gridplan.store")

T = TypeVar("T")
Op = Callable[[Connection], Any]
_STOP = object()
LINGER_S = 0.0005
"""How long the writer waits for more ops once it sees load (like PostgreSQL's
``commit_delay``, taken only when the previous commit was shared)."""
MAX_BATCH = 256


class _Item:
    __slots__ = ("deadline", "fut", "op")

    def __init__(self, op: Op, fut: asyncio.Future[Any], deadline: float | None) -> None:
        self.op, self.fut, self.deadline = op, fut, deadline


class Writer:
    """Group commit in one thread: what queued up while a transaction ran shares the next.

    ``on_commit`` (tests, metrics) is called in the writer thread after every commit
    with the batch size and the seconds the transaction took.
    """

    def __init__(
        self, engine: Engine, *, retry_after_s: int = 1, health_window_s: float = 10.0, linger_s: float = LINGER_S
    ) -> None:
        self._engine = engine
        self._conn: Connection | None = None
        self.linger_s = linger_s
        self._last_batch = 0
        self.retry_after_s = retry_after_s
        self.health_window_s = health_window_s
        self._q: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="gridplan-db-writer", daemon=True)
        self._loop: asyncio.AbstractEventLoop | None = None
        self.on_commit: Callable[[int, float], None] | None = None
        self.last_ok: float = time.monotonic()
        self.last_error: float | None = None
        self.last_error_text: str | None = None
        self.commits = 0

    @property
    def healthy(self) -> bool:
        """False from a failed storage write until a commit succeeded and no write failed
        for ``health_window_s`` (a read-only transaction may commit on an unwritable
        database; the sweeper's writes, every few seconds, keep this fresh)."""
        if self.last_error is None:
            return True
        return self.last_ok > self.last_error and time.monotonic() - self.last_error > self.health_window_s

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._thread.start()

    def stop(self) -> None:
        if self._thread.is_alive():
            self._q.put(_STOP)
            self._thread.join(timeout=10)

    def submit(self, op: Callable[[Connection], T], *, deadline_s: float | None = None) -> asyncio.Future[T]:
        """Queue ``op``; the future resolves on the loop once its transaction committed.
        With ``deadline_s``, an op not started by then fails with StorageUnavailable."""
        assert self._loop is not None, "writer not started"
        fut: asyncio.Future[T] = self._loop.create_future()
        deadline = None if deadline_s is None else time.monotonic() + deadline_s
        self._q.put(_Item(op, fut, deadline))
        return fut

    def _run(self) -> None:
        stopping = False
        while not stopping:
            item = self._q.get()
            if item is _STOP:
                break
            batch = [item]
            stopping = self._drain(batch)
            if not stopping and self._last_batch > 1 and len(batch) < MAX_BATCH and self.linger_s > 0:
                # under load (the last commit was shared): wait a moment for the ops that
                # are on their way, so one commit (and one thread hand-off) serves more of them
                time.sleep(self.linger_s)
                stopping = self._drain(batch)
            self._last_batch = len(batch)
            results = self._execute(batch)
            assert self._loop is not None
            try:
                self._loop.call_soon_threadsafe(_resolve, results)
            except RuntimeError:  # the loop is closed (shutdown)
                pass
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def _drain(self, batch: list[Any]) -> bool:
        """Move what is queued into ``batch`` (up to MAX_BATCH); True if a stop was queued."""
        while len(batch) < MAX_BATCH:
            try:
                nxt = self._q.get_nowait()
            except queue.Empty:
                return False
            if nxt is _STOP:
                return True
            batch.append(nxt)
        return False

    def _connection(self) -> Connection:
        """The writer's own connection, held across batches (a pool checkout and its
        reset cost about 0.1 ms a transaction); reopened after a storage failure."""
        if self._conn is None or self._conn.closed or self._conn.invalidated:
            self._conn = self._engine.connect()
        return self._conn

    def _drop_connection(self) -> None:
        conn, self._conn = self._conn, None
        if conn is not None:
            with contextlib.suppress(Exception):  # it is being thrown away
                conn.invalidate()
                conn.close()

    def _transaction(self, ops: list[Op]) -> list[Any]:
        """Run ``ops`` in one transaction on the writer's connection; commit or roll back."""
        conn = self._connection()
        try:
            with conn.begin():
                return [op(conn) for op in ops]
        except (OperationalError, DBAPIError) as exc:
            if _is_storage_error(exc):
                self._drop_connection()
            raise

    def _unavailable(self, why: str) -> StorageUnavailable:
        return StorageUnavailable(f"the job database cannot take writes now ({why}); retry later", retry_after_s=self.retry_after_s)

    def _execute(self, batch: list[_Item]) -> list[tuple[asyncio.Future[Any], Any, BaseException | None]]:
        """Run a batch in one transaction; a failing op alone is retried on its own, a
        storage failure fails the whole batch at once (no per-op wait on a lock)."""
        now = time.monotonic()
        results: list[tuple[asyncio.Future[Any], Any, BaseException | None]] = []
        live = []
        for it in batch:
            if it.deadline is not None and now > it.deadline:
                results.append((it.fut, None, self._unavailable("a write waited too long")))
            else:
                live.append(it)
        if not live:
            return results
        try:
            t0 = time.perf_counter()
            values = self._transaction([it.op for it in live])
            self._committed(len(live), time.perf_counter() - t0)
            return results + [(it.fut, v, None) for it, v in zip(live, values, strict=True)]
        except (OperationalError, DBAPIError) as exc:
            if _is_storage_error(exc) or len(live) == 1:
                err = self._storage_failed(exc) if _is_storage_error(exc) else exc
                return results + [(it.fut, None, err) for it in live]
        except Exception as exc:  # noqa: BLE001 - the error goes to the operation's future
            if len(live) == 1:
                log.error("database write failed: %r", exc)
                return results + [(live[0].fut, None, exc)]
        for it in live:  # a bad op (e.g. a duplicate id) fails alone
            try:
                t0 = time.perf_counter()
                (value,) = self._transaction([it.op])
                self._committed(1, time.perf_counter() - t0)
                results.append((it.fut, value, None))
            except Exception as exc:  # noqa: BLE001
                log.error("database write failed: %r", exc)
                results.append((it.fut, None, self._storage_failed(exc) if _is_storage_error(exc) else exc))
        return results

    def _committed(self, n: int, seconds: float) -> None:
        self.last_ok = time.monotonic()
        self.commits += 1
        if self.on_commit is not None:
            self.on_commit(n, seconds)

    def _storage_failed(self, exc: BaseException) -> StorageUnavailable:
        first = self.healthy
        self.last_error = time.monotonic()
        self.last_error_text = str(exc).splitlines()[0][:200]
        if first:
            log.error("database writes failing: %s", self.last_error_text)
        return self._unavailable(self.last_error_text)


def _is_storage_error(exc: BaseException) -> bool:
    """Locked, read-only, disk full, connection lost: not the op's fault."""
    if isinstance(exc, OperationalError):
        return True
    if isinstance(exc, DBAPIError) and exc.connection_invalidated:
        return True
    return isinstance(exc, StorageUnavailable)


def _resolve(results: list[tuple[asyncio.Future[Any], Any, BaseException | None]]) -> None:
    for fut, value, exc in results:
        if fut.done():
            continue
        if exc is not None:
            fut.set_exception(exc)
        else:
            fut.set_result(value)


class Store:
    """The engine, its writer, and blocking reads (call those from a thread)."""

    def __init__(self, engine: Engine, *, retry_after_s: int = 1, health_window_s: float = 10.0) -> None:
        self.engine = engine
        self.writer = Writer(engine, retry_after_s=retry_after_s, health_window_s=health_window_s)

    def read(self, fn: Callable[..., T], *args: Any, **kw: Any) -> T:
        """``fn(conn, *args)`` on a fresh read connection."""
        with self.engine.connect() as conn:
            return fn(conn, *args, **kw)

    # maps (writes through the writer) ---------------------------------------------------

    def insert_map(self, pm: PackedMap, *, deadline_s: float | None = None) -> asyncio.Future[tuple[bool, dt.datetime]]:
        """Store a map unless stored: (created by this call, its creation time)."""

        def op(conn: Connection) -> tuple[bool, dt.datetime]:
            return repo.insert_map_ignore(conn, pm), repo.map_created_at(conn, pm.id)

        return self.writer.submit(op, deadline_s=deadline_s)

    # reads ----------------------------------------------------------------------------

    def ping(self) -> bool:
        with self.engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        return True

    def get_record(self, job_id: str) -> JobRecord | None:
        return self.read(repo.get, job_id)

    def get_job(self, job_id: str) -> dict[str, Any] | None:
        """The job as a column mapping (for code that renders rows, e.g. pictures)."""
        rec = self.get_record(job_id)
        return None if rec is None else rec.as_row()

    def get_map(self, map_id: str) -> tuple[PackedMap, dt.datetime] | None:
        """A stored map and its creation time."""
        return self.read(repo.packed_map, map_id)

    def find_map(self, map_id: str) -> PackedMap | None:
        found = self.get_map(map_id)
        return None if found is None else found[0]


def job_row(rec: JobRecord | Mapping[str, Any]) -> Mapping[str, Any]:
    """What the API schema reads (``schemas.Job.from_row``)."""
    return rec.as_row() if isinstance(rec, JobRecord) else rec
