"""Every SQL statement on ``experiments``; an experiment's jobs are read through the jobs repository."""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import Connection, select, update
from sqlalchemy import insert as sql_insert

from ..jobs import repository as jobs_repo
from ..jobs.records import JobRecord
from ..storage.models import ExperimentRow, table_of

__all__ = ["insert", "load", "mark_cancelled"]

EXPERIMENTS = table_of(ExperimentRow)


def insert(
    conn: Connection,
    exp_id: str,
    definition: dict[str, Any],
    map_id: str,
    total_jobs: int,
    now: dt.datetime,
    owner: str | None,
) -> None:
    conn.execute(
        sql_insert(EXPERIMENTS).values(
            id=exp_id,
            definition=definition,
            map_id=map_id,
            total_jobs=total_jobs,
            created_at=now,
            cancelled_at=None,
            owner=owner,
        )
    )


def load(conn: Connection, exp_id: str) -> tuple[dict[str, Any], list[JobRecord]] | None:
    """The experiment's row (as the fields of ``ExperimentData``) and its jobs."""
    row = conn.execute(select(EXPERIMENTS).where(EXPERIMENTS.c.id == exp_id)).mappings().first()
    if row is None:
        return None
    fields = {k: row[k] for k in ("id", "definition", "map_id", "total_jobs", "created_at", "cancelled_at", "owner")}
    return fields, jobs_repo.of_experiment(conn, exp_id)


def mark_cancelled(conn: Connection, exp_id: str, now: dt.datetime) -> bool:
    """Mark the experiment cancelled; False if it was already."""
    res = conn.execute(
        update(EXPERIMENTS)
        .where(EXPERIMENTS.c.id == exp_id, EXPERIMENTS.c.cancelled_at.is_(None))
        .values(cancelled_at=now)
    )
    return res.rowcount == 1
