"""Every SQL statement on ``jobs`` (and ``maps``): functions of a connection, run inside the
caller's transaction (the API's group-committing writer, or a worker's own ``engine.begin()``).

Every state change is a conditional ``UPDATE … WHERE status = …`` (and, for a held job,
``AND worker_id = …``), so any number of processes may race on one job: exactly one
wins, the others see ``rowcount == 0``. No rule lives here; :mod:`.service` decides.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from sqlalchemy import Connection, and_, bindparam, func, insert, or_, select, update
from sqlalchemy.dialects.postgresql import insert as pg_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert

from ..maps.packing import Frame, PackedMap
from ..storage.models import JobRow, MapRow, table_of, utcnow
from .records import ACTIVE, JobRecord, JobStatus

__all__ = [
    "active_jobs",
    "cancel",
    "claim",
    "count_queued",
    "count_queued_by",
    "counts_by_status",
    "expired",
    "finish",
    "get",
    "get_many_finished",
    "insert_job",
    "insert_map_ignore",
    "list_jobs",
    "map_created_at",
    "mark_sent",
    "of_experiment",
    "packed_map",
    "packed_of_row",
    "queued_by_priority",
    "release",
    "renew",
    "requeue",
    "stale_sent",
    "status_of",
    "take_stale",
    "take_unheld",
    "unheld",
    "unhold",
    "unsend",
]

JOBS = table_of(JobRow)
MAPS = table_of(MapRow)

# Built once: executing them with parameters hits SQLAlchemy's compiled cache.
_IS_ACTIVE = or_(JOBS.c.status == JobStatus.QUEUED, JOBS.c.status == JobStatus.RUNNING)  # not IN: no expansion
_INSERT_JOB = insert(JOBS)
_SELECT_JOB = select(JOBS).where(JOBS.c.id == bindparam("_id"))
_CLAIM = (
    update(JOBS)
    .where(JOBS.c.id == bindparam("_id"), JOBS.c.status == JobStatus.QUEUED)
    .values(
        status=JobStatus.RUNNING,
        started_at=bindparam("_now"),
        attempts=JOBS.c.attempts + 1,
        worker_id=bindparam("_worker"),
        lease_expires_at=bindparam("_until"),
    )
)
_UPDATE_ACTIVE = update(JOBS).where(JOBS.c.id == bindparam("_id"), _IS_ACTIVE)
_UPDATE_HELD = update(JOBS).where(JOBS.c.id == bindparam("_id"), _IS_ACTIVE, JOBS.c.worker_id == bindparam("_worker"))
_RENEW_ALL = (
    update(JOBS)
    .where(JOBS.c.worker_id == bindparam("_worker"), _IS_ACTIVE)
    .values(lease_expires_at=bindparam("_until"))
)
_RELEASE_EXPIRED = update(JOBS).where(
    JOBS.c.id == bindparam("_id"),
    _IS_ACTIVE,
    JOBS.c.lease_expires_at < bindparam("_now"),
)
_TAKE_UNHELD = (
    update(JOBS)
    .where(
        JOBS.c.id == bindparam("_id"),
        JOBS.c.status == JobStatus.QUEUED,
        JOBS.c.worker_id.is_(None),
        JOBS.c.dispatched_at.is_(None),
    )
    .values(worker_id=bindparam("_worker"), lease_expires_at=bindparam("_until"))
)
_TAKE_STALE = (
    update(JOBS)
    .where(
        JOBS.c.id == bindparam("_id"),
        JOBS.c.status == JobStatus.QUEUED,
        JOBS.c.dispatched_at < bindparam("_cutoff"),
    )
    .values(worker_id=bindparam("_worker"), lease_expires_at=bindparam("_until"), dispatched_at=None)
)


def _record(row: Mapping[Any, Any] | None) -> JobRecord | None:
    return None if row is None else JobRecord.from_mapping(row)


def insert_map_ignore(
    conn: Connection, pm: PackedMap, *, parent_id: str | None = None, change: dict[str, Any] | None = None
) -> bool:
    """Insert a map unless its id exists; True if this call created it. A version made by
    PATCH names its ``parent_id`` and ``change``; a map already stored keeps its own."""
    values = {
        "id": pm.id,
        "width": pm.width,
        "height": pm.height,
        "blocked_cells": pm.blocked_cells,
        "cells": pm.cells,
        "created_at": utcnow(),
        **_frame_columns(pm),
        "parent_id": parent_id,
        "change": change,
    }
    name = conn.dialect.name
    if name == "postgresql":  # psycopg reports rowcount -1 here: ask for the inserted row instead
        pg = pg_insert(MAPS).values(**values).on_conflict_do_nothing(index_elements=["id"])
        return conn.execute(pg.returning(MAPS.c.id)).first() is not None
    if name == "sqlite":
        lite = sqlite_insert(MAPS).values(**values).on_conflict_do_nothing(index_elements=["id"])
        return bool(conn.execute(lite).rowcount)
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


def packed_of_row(row: Mapping[Any, Any]) -> PackedMap:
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


def map_created_at(conn: Connection, map_id: str) -> dt.datetime:
    created: dt.datetime = conn.execute(select(MAPS.c.created_at).where(MAPS.c.id == map_id)).scalar_one()
    return created


def packed_map(conn: Connection, map_id: str) -> tuple[PackedMap, dt.datetime] | None:
    row = conn.execute(select(MAPS).where(MAPS.c.id == map_id)).mappings().first()
    if row is None:
        return None
    return packed_of_row(row), row["created_at"]


# -- jobs: writes -------------------------------------------------------------------------


def insert_job(conn: Connection, rec: JobRecord) -> None:
    conn.execute(_INSERT_JOB, rec.as_row())


def claim(conn: Connection, job_id: str, worker: str, now: dt.datetime, until: dt.datetime) -> bool:
    """queued -> running, held by ``worker`` until ``until``; False if not queued."""
    res = conn.execute(_CLAIM, {"_id": job_id, "_now": now, "_worker": worker, "_until": until})
    return res.rowcount == 1


def finish(conn: Connection, job_id: str, fields: Mapping[str, Any], worker: str | None = None) -> bool:
    """Write final fields if the job is still active (and, with ``worker``, held by it)."""
    if worker is None:
        res = conn.execute(_UPDATE_ACTIVE, {"_id": job_id, **fields})
    else:
        res = conn.execute(_UPDATE_HELD, {"_id": job_id, "_worker": worker, **fields})
    return res.rowcount == 1


def requeue(conn: Connection, job_id: str, worker: str, until: dt.datetime, attempts: int) -> bool:
    """A job ``worker`` held back to ``queued``, still held by it (it runs the job again);
    ``attempts`` records the runs so far (a local run's claim may never have been written)."""
    values = {
        "_id": job_id,
        "_worker": worker,
        "status": JobStatus.QUEUED,
        "lease_expires_at": until,
        "dispatched_at": None,
        "attempts": attempts,
    }
    return conn.execute(_UPDATE_HELD, values).rowcount == 1


def renew(conn: Connection, worker: str, until: dt.datetime, job_id: str | None = None) -> int:
    """Extend the leases ``worker`` holds (one job, or every active job it holds); how many rows."""
    if job_id is None:
        return int(conn.execute(_RENEW_ALL, {"_worker": worker, "_until": until}).rowcount)
    res = conn.execute(_UPDATE_HELD, {"_id": job_id, "_worker": worker, "lease_expires_at": until})
    return int(res.rowcount)


def release(conn: Connection, job_id: str, now: dt.datetime, fields: Mapping[str, Any]) -> bool:
    """Apply ``fields`` to an active job whose lease expired before ``now`` (sweeper)."""
    return conn.execute(_RELEASE_EXPIRED, {"_id": job_id, "_now": now, **fields}).rowcount == 1


def take_unheld(conn: Connection, job_id: str, worker: str, until: dt.datetime) -> bool:
    """Hold a queued job nobody holds or sent; False if another process took it."""
    return conn.execute(_TAKE_UNHELD, {"_id": job_id, "_worker": worker, "_until": until}).rowcount == 1


def take_stale(conn: Connection, job_id: str, worker: str, until: dt.datetime, cutoff: dt.datetime) -> bool:
    """Hold a queued job whose message went to a broker before ``cutoff`` and was never
    claimed (lost with a worker that had prefetched it); False if claimed or taken meanwhile."""
    params = {"_id": job_id, "_worker": worker, "_until": until, "_cutoff": cutoff}
    return conn.execute(_TAKE_STALE, params).rowcount == 1


def mark_sent(conn: Connection, job_ids: Sequence[str], now: dt.datetime) -> None:
    """Queued jobs whose message went to the broker now (the clock of :func:`take_stale`)."""
    conn.execute(
        update(JOBS).where(JOBS.c.id.in_(list(job_ids)), JOBS.c.status == JobStatus.QUEUED).values(dispatched_at=now)
    )


def unhold(conn: Connection, job_ids: Sequence[str], worker: str) -> None:
    """Give up holding queued jobs (a sweeper that could not send them): any sweeper takes them."""
    conn.execute(
        update(JOBS)
        .where(JOBS.c.id.in_(list(job_ids)), JOBS.c.status == JobStatus.QUEUED, JOBS.c.worker_id == worker)
        .values(worker_id=None, lease_expires_at=None, dispatched_at=None)
    )


def unsend(conn: Connection, job_ids: Sequence[str]) -> None:
    """Queued jobs whose message never reached the broker: not sent (their holder keeps them)."""
    conn.execute(
        update(JOBS).where(JOBS.c.id.in_(list(job_ids)), JOBS.c.status == JobStatus.QUEUED).values(dispatched_at=None)
    )


def cancel(conn: Connection, job_id: str, now: dt.datetime, extra: Mapping[str, Any] | None = None) -> bool:
    """Cancel an active job; ``extra``: more fields to write with it (a local run's start)."""
    fields = {
        "status": JobStatus.CANCELLED,
        "finished_at": now,
        "error_code": "cancelled",
        "error_message": "cancelled by request",
        "lease_expires_at": None,
        **(extra or {}),
    }
    return finish(conn, job_id, fields)


# -- jobs: reads --------------------------------------------------------------------------


def get(conn: Connection, job_id: str) -> JobRecord | None:
    return _record(conn.execute(_SELECT_JOB, {"_id": job_id}).mappings().first())


def status_of(conn: Connection, job_id: str) -> tuple[str, str | None] | None:
    row = conn.execute(select(JOBS.c.status, JOBS.c.worker_id).where(JOBS.c.id == job_id)).first()
    return None if row is None else (row[0], row[1])


def get_many_finished(conn: Connection, ids: Sequence[str]) -> list[JobRecord]:
    rows = conn.execute(select(JOBS).where(JOBS.c.id.in_(list(ids)), ~_IS_ACTIVE)).mappings().all()
    return [JobRecord.from_mapping(r) for r in rows]


def expired(conn: Connection, now: dt.datetime, limit: int = 200) -> list[JobRecord]:
    """Active jobs whose holder stopped renewing (oldest lease first)."""
    rows = (
        conn.execute(
            select(JOBS)
            .where(_IS_ACTIVE, JOBS.c.worker_id.is_not(None), JOBS.c.lease_expires_at < now)
            .order_by(JOBS.c.lease_expires_at)
            .limit(limit)
        )
        .mappings()
        .all()
    )
    return [JobRecord.from_mapping(r) for r in rows]


def unheld(conn: Connection, limit: int = 500) -> list[JobRecord]:
    """Queued jobs nobody holds and nobody sent (oldest first)."""
    rows = (
        conn.execute(
            select(JOBS)
            .where(JOBS.c.status == JobStatus.QUEUED, JOBS.c.worker_id.is_(None), JOBS.c.dispatched_at.is_(None))
            .order_by(JOBS.c.created_at, JOBS.c.id)
            .limit(limit)
        )
        .mappings()
        .all()
    )
    return [JobRecord.from_mapping(r) for r in rows]


def stale_sent(conn: Connection, cutoff: dt.datetime, limit: int = 500) -> list[JobRecord]:
    """Queued jobs sent to a broker before ``cutoff`` and still not claimed (oldest first)."""
    rows = (
        conn.execute(
            select(JOBS)
            .where(JOBS.c.status == JobStatus.QUEUED, JOBS.c.dispatched_at < cutoff)
            .order_by(JOBS.c.dispatched_at, JOBS.c.id)
            .limit(limit)
        )
        .mappings()
        .all()
    )
    return [JobRecord.from_mapping(r) for r in rows]


def of_experiment(conn: Connection, experiment_id: str) -> list[JobRecord]:
    """The jobs of one experiment."""
    rows = conn.execute(select(JOBS).where(JOBS.c.experiment_id == experiment_id)).mappings().all()
    return [JobRecord.from_mapping(r) for r in rows]


def active_jobs(conn: Connection) -> list[JobRecord]:
    rows = (
        conn.execute(select(JOBS).where(JOBS.c.status.in_(ACTIVE)).order_by(JOBS.c.created_at, JOBS.c.id))
        .mappings()
        .all()
    )
    return [JobRecord.from_mapping(r) for r in rows]


def count_queued(conn: Connection) -> int:
    q = select(func.count()).select_from(JOBS).where(JOBS.c.status == JobStatus.QUEUED)
    return int(conn.execute(q).scalar_one())


def count_queued_by(conn: Connection, owner: str) -> int:
    """Queued jobs of one key (per-key quota)."""
    q = select(func.count()).select_from(JOBS).where(JOBS.c.owner == owner, JOBS.c.status == JobStatus.QUEUED)
    return int(conn.execute(q).scalar_one())


def list_jobs(
    conn: Connection,
    *,
    status: Sequence[str] = (),
    algorithm: str | None = None,
    map_id: str | None = None,
    preset: str | None = None,
    owner: str | None = None,
    limit: int = 50,
    offset: int = 0,
) -> tuple[list[JobRecord], int]:
    """Newest first; ``(page, total matching)``; ``owner``: only that key's jobs."""
    conds = []
    if owner is not None:
        conds.append(JOBS.c.owner == owner)
    if status:
        conds.append(JOBS.c.status.in_(list(status)))
    if algorithm:
        conds.append(JOBS.c.algorithm == algorithm)
    if map_id:
        conds.append(JOBS.c.map_id == map_id)
    if preset:
        conds.append(JOBS.c.preset == preset)
    where = and_(*conds) if conds else None
    count = select(func.count()).select_from(JOBS)
    page = select(JOBS).order_by(JOBS.c.created_at.desc(), JOBS.c.id.desc()).limit(limit).offset(offset)
    if where is not None:
        count, page = count.where(where), page.where(where)
    total = conn.execute(count).scalar_one()
    rows = conn.execute(page).mappings().all()
    return [JobRecord.from_mapping(r) for r in rows], int(total)


def queued_by_priority(conn: Connection) -> dict[str, int]:
    """Queued jobs per priority over the whole table (for /metrics with a shared queue)."""
    q = select(JOBS.c.priority, func.count()).where(JOBS.c.status == JobStatus.QUEUED).group_by(JOBS.c.priority)
    return {str(r[0]): int(r[1]) for r in conn.execute(q).all()}


def counts_by_status(conn: Connection) -> list[tuple[str, str, int]]:
    """(status, algorithm, jobs) over the whole table (for /metrics)."""
    q = select(JOBS.c.status, JOBS.c.algorithm, func.count()).group_by(JOBS.c.status, JOBS.c.algorithm)
    return [(r[0], r[1], int(r[2])) for r in conn.execute(q).all()]
