"""The job database: reads on any thread, writes group-committed by one writer.

All writes go through :class:`Writer`: operations queued while a transaction runs are
committed together in the next one, so under load many jobs share one commit and
SQLite always has a single writer. Each operation is a function of a connection, run
in order, so ``mark_running`` always lands before the same job's ``finish``.
"""

from __future__ import annotations

import asyncio
import datetime as dt
import logging
import queue
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import numpy as np
from sqlalchemy import (
    Connection,
    Engine,
    bindparam,
    func,
    insert,
    or_,
    select,
    text,
    update,
)

from .maps import Frame, PackedMap
from .models import ACTIVE, JobRow, JobStatus, MapRow, utcnow

__all__ = ["Store", "Writer"]

log = logging.getLogger("gridplan.store")

T = TypeVar("T")
Op = Callable[[Connection], Any]
JOBS = JobRow.__table__
MAPS = MapRow.__table__
_STOP = object()

# Hot-path statements, built once: executing them with parameters hits SQLAlchemy's
# compiled cache (a statement with literal values would be rebuilt for every job).
_IS_ACTIVE = or_(JOBS.c.status == JobStatus.QUEUED, JOBS.c.status == JobStatus.RUNNING)  # not IN: no per-run expansion
_INSERT_JOB = insert(JOBS)
_MARK_RUNNING = (
    update(JOBS)
    .where(JOBS.c.id == bindparam("_id"), _IS_ACTIVE)
    .values(
        status=JobStatus.RUNNING,
        started_at=bindparam("_started"),
        attempts=JOBS.c.attempts + 1,
    )
)
_UPDATE_ACTIVE = update(JOBS).where(JOBS.c.id == bindparam("_id"), _IS_ACTIVE)
_SELECT_JOB = select(JOBS).where(JOBS.c.id == bindparam("_id"))


class Writer:
    """Group commit: operations queued while a transaction runs share the next one.

    ``threaded=False`` (SQLite without fsync per commit) runs each batch on the event
    loop itself, at the end of the loop iteration that queued it: a commit costs about
    0.1 ms there, less than the two thread switches it would otherwise take on a busy
    2-core machine. ``threaded=True`` (a networked database, or fsync per commit)
    runs batches in one dedicated thread so the loop never waits on I/O.
    """

    def __init__(self, engine: Engine, *, threaded: bool) -> None:
        self._engine = engine
        self.threaded = threaded
        self._q: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="gridplan-db-writer", daemon=True)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._batch: list[tuple[Op, asyncio.Future[Any]]] = []
        self._scheduled = False

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        if self.threaded:
            self._thread.start()

    def stop(self) -> None:
        if self._batch:
            self._flush()
        if self._thread.is_alive():
            self._q.put(_STOP)
            self._thread.join(timeout=10)

    def submit(self, op: Callable[[Connection], T]) -> asyncio.Future[T]:
        """Queue ``op``; the future resolves (on the loop) once its transaction committed."""
        assert self._loop is not None, "writer not started"
        fut: asyncio.Future[T] = self._loop.create_future()
        if self.threaded:
            self._q.put((op, fut))
        else:
            self._batch.append((op, fut))
            if not self._scheduled:
                self._scheduled = True
                self._loop.call_soon(self._flush)
        return fut

    def _flush(self) -> None:
        batch, self._batch, self._scheduled = self._batch, [], False
        _resolve(self._execute(batch))

    def _run(self) -> None:
        stopping = False
        while not stopping:
            item = self._q.get()
            if item is _STOP:
                break
            batch = [item]
            while True:
                try:
                    nxt = self._q.get_nowait()
                except queue.Empty:
                    break
                if nxt is _STOP:
                    stopping = True
                    break
                batch.append(nxt)
            results = self._execute(batch)
            assert self._loop is not None
            try:
                self._loop.call_soon_threadsafe(_resolve, results)
            except RuntimeError:  # the loop is closed (shutdown)
                pass

    def _execute(
        self, batch: list[tuple[Op, asyncio.Future[Any]]]
    ) -> list[tuple[asyncio.Future[Any], Any, BaseException | None]]:
        """Run a batch in one transaction; if it fails, each operation in its own."""
        try:
            with self._engine.begin() as conn:
                return [(fut, op(conn), None) for op, fut in batch]
        except Exception:  # noqa: BLE001 - the error goes to the operation's future
            if len(batch) == 1:
                return [(batch[0][1], None, _exc())]
        results: list[tuple[asyncio.Future[Any], Any, BaseException | None]] = []
        for op, fut in batch:
            try:
                with self._engine.begin() as conn:
                    results.append((fut, op(conn), None))
            except Exception:  # noqa: BLE001 - the error goes to the operation's future
                results.append((fut, None, _exc()))
        return results


def _exc() -> BaseException:
    import sys

    exc = sys.exc_info()[1]
    log.error("database write failed: %r", exc)
    assert exc is not None
    return exc


def _resolve(
    results: list[tuple[asyncio.Future[Any], Any, BaseException | None]],
) -> None:
    for fut, value, exc in results:
        if fut.done():
            continue
        if exc is not None:
            fut.set_exception(exc)
        else:
            fut.set_result(value)


def _insert_map_ignore(conn: Connection, pm: PackedMap) -> bool:
    """Insert a map unless its id exists; True if this call created it."""
    values = {
        "id": pm.id,
        "width": pm.width,
        "height": pm.height,
        "blocked_cells": pm.blocked_cells,
        "cells": pm.cells,
        "created_at": utcnow(),
        **_frame_columns(pm),
    }
    name = conn.dialect.name
    if name in ("sqlite", "postgresql"):
        if name == "sqlite":
            from sqlalchemy.dialects.sqlite import insert as dialect_insert
        else:
            from sqlalchemy.dialects.postgresql import insert as dialect_insert
        stmt = dialect_insert(MAPS).values(**values).on_conflict_do_nothing(index_elements=["id"])
        if name == "postgresql":  # psycopg reports rowcount -1 here: ask for the inserted row instead
            return conn.execute(stmt.returning(MAPS.c.id)).first() is not None
        res = conn.execute(stmt)
        return bool(res.rowcount)
    if conn.execute(select(MAPS.c.id).where(MAPS.c.id == pm.id)).first() is not None:
        return False
    conn.execute(insert(MAPS).values(**values))
    return True


def _frame_columns(pm: PackedMap) -> dict[str, Any]:
    """The map row's frame, unknown-cell and source columns (issue 8)."""
    f = pm.frame
    return {
        "resolution": None if f is None else f.resolution,
        "origin_x": None if f is None else f.origin[0],
        "origin_y": None if f is None else f.origin[1],
        "origin_yaw": None if f is None else f.origin[2],
        "unknown_cells": pm.unknown,
        "source": pm.source,
    }


def packed_of_row(row: Mapping[str, Any]) -> PackedMap:
    """A map row back to its :class:`PackedMap` (old rows: no frame, every cell known)."""
    res = row.get("resolution")
    frame = None if res is None else Frame(res, (row["origin_x"], row["origin_y"], row["origin_yaw"]))
    unknown = row.get("unknown_cells")
    n_unknown = 0
    if unknown is not None:
        unknown = bytes(unknown)
        n_unknown = int(np.unpackbits(np.frombuffer(unknown, dtype=np.uint8), count=row["width"] * row["height"]).sum())
    return PackedMap(
        row["id"],
        row["width"],
        row["height"],
        bytes(row["cells"]),
        row["blocked_cells"],
        frame,
        unknown,
        n_unknown,
        row.get("source"),
    )


def _job_row(conn: Connection, job_id: str) -> dict[str, Any] | None:
    row = conn.execute(_SELECT_JOB, {"_id": job_id}).mappings().first()
    return dict(row) if row is not None else None


class Store:
    """Repository of maps and jobs over one engine (see the module docstring)."""

    def __init__(self, engine: Engine, *, threaded_writes: bool | None = None) -> None:
        self.engine = engine
        if threaded_writes is None:
            threaded_writes = engine.dialect.name != "sqlite"
        self.writer = Writer(engine, threaded=threaded_writes)

    # -- writes (group-committed; call from the event loop) ---------------------------

    def insert_job(self, values: Mapping[str, Any], new_map: PackedMap | None = None) -> asyncio.Future[None]:
        def op(conn: Connection) -> None:
            if new_map is not None:
                _insert_map_ignore(conn, new_map)
            conn.execute(_INSERT_JOB, dict(values))

        return self.writer.submit(op)

    def insert_map(self, pm: PackedMap) -> asyncio.Future[tuple[bool, dt.datetime]]:
        """Store a map unless stored: (created by this call, its creation time)."""

        def op(conn: Connection) -> tuple[bool, dt.datetime]:
            created = _insert_map_ignore(conn, pm)
            return created, conn.execute(select(MAPS.c.created_at).where(MAPS.c.id == pm.id)).scalar_one()

        return self.writer.submit(op)

    def mark_running(self, job_id: str, started_at: dt.datetime) -> asyncio.Future[None]:
        def op(conn: Connection) -> None:
            conn.execute(_MARK_RUNNING, {"_id": job_id, "_started": started_at})

        return self.writer.submit(op)

    def finish(
        self,
        job_id: str,
        fields: Mapping[str, Any],
        known: Mapping[str, Any] | None = None,
    ) -> asyncio.Future[dict[str, Any] | None]:
        """Write a terminal state unless the job already has one; resolves to the stored row.

        Idempotent: a second finish (a redelivery, a cancel that raced the result)
        neither writes twice nor regresses a finished job. ``known`` is the row as the
        caller last saw it: when the update applies, the result is that row with the
        new fields (no read back); otherwise the row is read from the database.
        """

        def op(conn: Connection) -> dict[str, Any] | None:
            res = conn.execute(_UPDATE_ACTIVE, {"_id": job_id, **fields})
            if res.rowcount == 1 and known is not None:
                return {**known, **fields}
            return _job_row(conn, job_id)

        return self.writer.submit(op)

    def cancel(self, job_id: str, now: dt.datetime) -> asyncio.Future[tuple[bool, dict[str, Any] | None]]:
        """Cancel a queued or running job: (did this call cancel it, the row or None)."""

        def op(conn: Connection) -> tuple[bool, dict[str, Any] | None]:
            fields = {
                "status": JobStatus.CANCELLED,
                "finished_at": now,
                "error_code": "cancelled",
                "error_message": "cancelled by request",
            }
            res = conn.execute(_UPDATE_ACTIVE, {"_id": job_id, **fields})
            return bool(res.rowcount), _job_row(conn, job_id)

        return self.writer.submit(op)

    # -- reads (blocking; call from a thread) --------------------------------------------

    def ping(self) -> bool:
        with self.engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        return True

    def get_job(self, job_id: str) -> dict[str, Any] | None:
        with self.engine.connect() as conn:
            return _job_row(conn, job_id)

    def list_jobs(
        self,
        *,
        status: Sequence[str] = (),
        algorithm: str | None = None,
        map_id: str | None = None,
        preset: str | None = None,
        limit: int = 50,
        offset: int = 0,
    ) -> tuple[list[dict[str, Any]], int]:
        """Newest first; ``(page, total matching)``."""
        conds = []
        if status:
            conds.append(JOBS.c.status.in_(list(status)))
        if algorithm:
            conds.append(JOBS.c.algorithm == algorithm)
        if map_id:
            conds.append(JOBS.c.map_id == map_id)
        if preset:
            conds.append(JOBS.c.preset == preset)
        with self.engine.connect() as conn:
            total = conn.execute(select(func.count()).select_from(JOBS).where(*conds)).scalar_one()
            rows = (
                conn.execute(
                    select(JOBS)
                    .where(*conds)
                    .order_by(JOBS.c.created_at.desc(), JOBS.c.id.desc())
                    .limit(limit)
                    .offset(offset)
                )
                .mappings()
                .all()
            )
        return [dict(r) for r in rows], int(total)

    def active_jobs(self) -> list[dict[str, Any]]:
        """Jobs left queued or running (oldest first): what start-up recovery runs again."""
        with self.engine.connect() as conn:
            rows = (
                conn.execute(select(JOBS).where(JOBS.c.status.in_(ACTIVE)).order_by(JOBS.c.created_at, JOBS.c.id))
                .mappings()
                .all()
            )
        return [dict(r) for r in rows]

    def get_map(self, map_id: str) -> tuple[PackedMap, dt.datetime] | None:
        """A stored map and its creation time."""
        with self.engine.connect() as conn:
            row = conn.execute(select(MAPS).where(MAPS.c.id == map_id)).mappings().first()
        if row is None:
            return None
        return packed_of_row(row), row["created_at"]

    def find_map(self, map_id: str) -> PackedMap | None:
        found = self.get_map(map_id)
        return None if found is None else found[0]
