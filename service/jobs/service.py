"""The API process's job service: the rules of :mod:`.transitions`, applied through the
group-committing writer (the event loop never waits on the database), and reads on threads."""

from __future__ import annotations

import asyncio
import datetime as dt
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from sqlalchemy import Connection

from ..guards.idempotency import IdemKey
from ..maps.packing import PackedMap
from ..settings import Settings
from ..storage.models import utcnow
from ..storage.writer import Store
from . import repository as repo
from .records import JobRecord, outcome_fields
from .spec import Outcome
from .transitions import Accepted, Sweep, Transitions, worker_identity

__all__ = ["JobService"]

T = TypeVar("T")


class JobService:
    """Every write of a job in the API process, as an awaitable; ``known`` arguments (the
    job as this process last knew it) spare a read where the answer needs the whole row."""

    def __init__(self, settings: Settings, store: Store, worker_id: str | None = None) -> None:
        self.settings = settings
        self.store = store
        self.rules = Transitions(settings, worker_id or worker_identity("api"))

    @property
    def worker_id(self) -> str:
        return self.rules.worker_id

    def write(self, op: Callable[[Connection], T], *, deadline_s: float | None = None) -> asyncio.Future[T]:
        """``op(conn)`` in the writer's next transaction (a future resolved once committed)."""
        return self.store.writer.submit(op, deadline_s=deadline_s)

    async def _read(self, fn: Callable[..., T], *args: Any, **kw: Any) -> T:
        return await asyncio.to_thread(self.store.read, fn, *args, **kw)

    # writes ----------------------------------------------------------------------------

    def accept(
        self,
        recs: Sequence[JobRecord],
        new_map: PackedMap | None = None,
        *,
        idem: IdemKey | None = None,
        ref: str | None = None,
        replay: Callable[[Connection, str], list[JobRecord]] | None = None,
        extra: Callable[[Connection], object] | None = None,
    ) -> asyncio.Future[Accepted]:
        """Store new jobs durably in one transaction (see :meth:`Transitions.accept`);
        fails with :class:`~service.errors.StorageUnavailable` if the database cannot take
        them now. Ops commit in the order they were queued, so a write queued after this
        one (a job's outcome) lands after it."""
        return self.write(
            lambda conn: self.rules.accept(conn, recs, new_map, idem=idem, ref=ref, replay=replay, extra=extra),
            deadline_s=self.settings.db_write_timeout_s,
        )

    @staticmethod
    def finished_record(run: JobRecord, outcome: Outcome, now: dt.datetime | None = None) -> JobRecord:
        """The job as :meth:`finish` would leave it, for a job whose row is not written yet
        (``run``: as this process ran it, with its start, attempt and holder)."""
        return run.replace(**outcome_fields(outcome, now or utcnow()))

    def claim_known(self, rec: JobRecord, now: dt.datetime) -> asyncio.Future[bool]:
        return self.write(lambda conn: self.rules.claim_known(conn, rec, now))

    async def finish(self, job_id: str, outcome: Outcome, known: JobRecord | None = None,
                     run: JobRecord | None = None) -> JobRecord | None:
        """Store the outcome; the job as stored afterwards."""
        now = utcnow()

        def op(conn: Connection) -> JobRecord | None:
            written = self.rules.finish(conn, job_id, outcome, now, run)
            if written is not None and known is not None:
                return known.replace(**written)
            return repo.get(conn, job_id)

        return await self.write(op)

    async def fail(
        self, job_id: str, code: str, message: str, known: JobRecord | None = None, *, run: JobRecord | None = None
    ) -> JobRecord | None:
        now = utcnow()

        def op(conn: Connection) -> JobRecord | None:
            written = self.rules.fail(conn, job_id, code, message, now, run=run)
            if written is not None and known is not None:
                return known.replace(**written)
            return repo.get(conn, job_id)

        return await self.write(op)

    async def retry(self, run: JobRecord, why: str) -> tuple[bool, JobRecord | None]:
        """(queued again and still held here, the job as stored)."""

        def op(conn: Connection) -> tuple[bool, JobRecord | None]:
            return self.rules.retry(conn, run, why), repo.get(conn, run.id)

        return await self.write(op)

    async def cancel(self, job_id: str, run: JobRecord | None = None) -> tuple[bool, JobRecord | None]:
        return await self.write(
            lambda conn: self.rules.cancel(conn, job_id, run=run), deadline_s=self.settings.db_write_timeout_s
        )

    async def sweep(self) -> Sweep:
        return await self.write(self.rules.sweep)

    def sent(self, job_ids: Sequence[str]) -> asyncio.Future[None]:
        return self.write(lambda conn: self.rules.sent(conn, job_ids))

    def unsent(self, job_ids: Sequence[str]) -> asyncio.Future[None]:
        return self.write(lambda conn: repo.unsend(conn, job_ids))

    async def take_all(self) -> list[JobRecord]:
        return await self.write(self.rules.take_all)

    # reads -----------------------------------------------------------------------------

    async def get(self, job_id: str) -> JobRecord | None:
        return await self._read(repo.get, job_id)

    async def page(self, **filters: Any) -> tuple[list[JobRecord], int]:
        return await self._read(repo.list_jobs, **filters)

    async def finished(self, ids: Sequence[str]) -> list[JobRecord]:
        return await self._read(repo.get_many_finished, ids)

    async def count_queued(self) -> int:
        return await self._read(repo.count_queued)

    async def count_queued_by(self, owner: str) -> int:
        return await self._read(repo.count_queued_by, owner)
