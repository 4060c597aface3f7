"""The job service: every transition of a job, and the one place its rules live.

A job goes ``queued -> running -> succeeded | failed | cancelled``; a running job whose
holder dies goes back to ``queued`` (retry) until ``max_attempts``, then fails
(give up). :class:`Transitions` holds the rules as functions of a transaction, so the
API (through its group-committing writer) and a Celery worker (through its own
``engine.begin()``) apply the same ones; :class:`JobService` is the API's async face.

Leases: a running job is held by ``worker_id`` until ``lease_expires_at``; the holder
renews it every ``lease_s / 3``; :meth:`Transitions.sweep` (run by the API and by every
worker, concurrently safe because each change is a conditional UPDATE) requeues jobs
whose lease ran out and hands over queued jobs that no backend holds.
"""

from __future__ import annotations

import asyncio
import datetime as dt
import logging
import os
import socket
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, TypeVar

from sqlalchemy import Connection

from ..guards import idempotency
from ..guards.idempotency import IdemKey
from ..maps.packing import PackedMap
from ..settings import Settings
from ..storage.models import JobStatus, utcnow
from . import repository as repo
from .records import JobRecord, failure_fields, outcome_fields
from .spec import Outcome

__all__ = ["JobService", "Priority", "Sweep", "Transitions", "worker_identity"]

log = logging.getLogger("gridplan.jobs")

T = TypeVar("T")
Priority = Literal["interactive", "batch"]


def worker_identity(role: str) -> str:
    """A holder id unique per process (host, pid and a random suffix: pids are reused)."""
    return f"{role}:{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


@dataclass
class Sweep:
    """What one sweep did: requeued and given-up job ids, and the jobs to hand over now."""

    requeued: list[str] = field(default_factory=list)
    given_up: list[str] = field(default_factory=list)
    dispatch: list[JobRecord] = field(default_factory=list)
    renewed: int = 0


def _run_fields(run: JobRecord, worker_id: str) -> dict[str, Any]:
    """What a claim would have written: when the job started, its attempt, its holder."""
    return {"started_at": run.started_at, "attempts": run.attempts, "worker_id": worker_id}


class Transitions:
    """The rules, each applied inside the caller's transaction ``conn``."""

    def __init__(self, settings: Settings, worker_id: str, *, in_process: bool = False) -> None:
        self.worker_id = worker_id
        self.in_process = in_process
        """The local pool: this process dispatched the job itself, so it may finish a job
        whose claim never reached the database (nobody else can hold it)."""
        self.lease = dt.timedelta(seconds=settings.lease_s)
        self.max_attempts = settings.max_attempts

    # accept --------------------------------------------------------------------------

    def accept(
        self,
        conn: Connection,
        rec: JobRecord,
        new_map: PackedMap | None = None,
        *,
        owner: str | None = None,
        priority: Priority = "interactive",
        idem: IdemKey | None = None,
    ) -> JobRecord:
        """Store a new ``queued`` job (and its map if new) in this transaction.

        ``owner`` (the API key name) and ``priority`` are stored: backends schedule on
        them (interactive first, keys in turn). With ``idem`` already taken by an earlier request, nothing is
        stored and that request's job is returned (its id differs from ``rec.id``).
        """
        if idem is not None:
            first = idempotency.claim(conn, idem, rec.id, rec.created_at)
            if first is not None:
                earlier = repo.get(conn, first)
                if earlier is not None:
                    return earlier
        if owner != rec.owner or priority != rec.priority:
            rec = rec.replace(owner=owner, priority=priority)
        if new_map is not None:
            repo.insert_map_ignore(conn, new_map)
        repo.insert_job(conn, rec)
        return rec

    # claim / heartbeat ---------------------------------------------------------------

    def claim(self, conn: Connection, job_id: str, now: dt.datetime | None = None) -> JobRecord | None:
        """queued -> running held by this worker; None when it must not run (unknown,
        running elsewhere, finished, or just given up after ``max_attempts`` runs)."""
        now = now or utcnow()
        rec = repo.get(conn, job_id)
        if rec is None or rec.status != JobStatus.QUEUED:
            return None
        if rec.attempts >= self.max_attempts:
            self.give_up(conn, rec, now, held=False)
            return None
        until = now + self.lease
        if not repo.claim(conn, job_id, self.worker_id, now, until):
            return None
        return rec.replace(
            status=JobStatus.RUNNING,
            started_at=now,
            attempts=rec.attempts + 1,
            worker_id=self.worker_id,
            lease_expires_at=until,
        )

    def claim_known(self, conn: Connection, rec: JobRecord, now: dt.datetime) -> bool:
        """Claim a job this process already holds in memory (local pool): no read first."""
        return repo.claim(conn, rec.id, self.worker_id, now, now + self.lease)

    def heartbeat(self, conn: Connection, job_id: str | None = None, now: dt.datetime | None = None) -> int:
        """Renew this worker's lease on one job (or all it holds); 0: the lease was lost."""
        return repo.renew(conn, self.worker_id, (now or utcnow()) + self.lease, job_id)

    # finish / fail / retry / cancel --------------------------------------------------

    def finish(
        self, conn: Connection, job_id: str, outcome: Outcome, now: dt.datetime | None = None,
        run: JobRecord | None = None,
    ) -> dict[str, Any] | None:
        """Write the outcome if this worker still holds the job (else someone else does,
        or it was cancelled: the late result is dropped, never written twice).

        ``run`` (the local pool) is the job as this process ran it: its start, attempt
        and holder are written with the outcome, since a short job's claim is never
        written on its own (see :mod:`service.queue.local`). Returns the fields written,
        or None if the result was dropped."""
        fields = outcome_fields(outcome, now or utcnow())
        if run is not None:
            fields.update(_run_fields(run, self.worker_id))
        return fields if repo.finish(conn, job_id, fields, self.worker_id, or_free=self.in_process) else None

    def fail(
        self, conn: Connection, job_id: str, code: str, message: str, now: dt.datetime | None = None, *, held: bool = True,
        run: JobRecord | None = None,
    ) -> dict[str, Any] | None:
        """Fail a job outside the planner (missing map, deadline overrun, …); ``run`` and the result as in :meth:`finish`."""
        fields = failure_fields(code, message, now or utcnow())
        if run is not None:
            fields.update(_run_fields(run, self.worker_id))
        return fields if repo.finish(conn, job_id, fields, self.worker_id if held else None, or_free=self.in_process) else None

    def retry(self, conn: Connection, rec: JobRecord, why: str, now: dt.datetime | None = None) -> bool:
        """This worker lost the job (its process died): back to ``queued`` and kept by
        this process (True), or failed ``worker_lost`` after ``max_attempts`` runs (False)."""
        now = now or utcnow()
        if rec.attempts >= self.max_attempts:
            msg = f"{why}; the job ran {rec.attempts} times (GRIDPLAN_MAX_ATTEMPTS), giving up"
            fields = failure_fields("worker_lost", msg, now)
            if self.in_process:  # its claim may not have been written (see finish)
                fields.update(_run_fields(rec, self.worker_id))
            repo.finish(conn, rec.id, fields, self.worker_id, or_free=self.in_process)
            return False
        return repo.requeue(
            conn, rec.id, self.worker_id, dispatched_at=now, or_free=self.in_process,
            attempts=rec.attempts if self.in_process else None,
        )

    def cancel(
        self, conn: Connection, job_id: str, now: dt.datetime | None = None, run: JobRecord | None = None
    ) -> tuple[bool, JobRecord | None]:
        """Cancel a queued or running job: (did this call cancel it, the job or None);
        ``run`` as in :meth:`finish` (a local run whose claim may not be written)."""
        extra = _run_fields(run, self.worker_id) if run is not None else None
        changed = repo.cancel(conn, job_id, now or utcnow(), extra)
        return changed, repo.get(conn, job_id)

    def give_up(self, conn: Connection, rec: JobRecord, now: dt.datetime, *, held: bool) -> None:
        """Fail a job that ran ``max_attempts`` times already as ``interrupted``."""
        msg = f"the job was interrupted {rec.attempts} times (workers or servers lost); giving up"
        if held:
            repo.release(conn, rec.id, now, failure_fields("interrupted", msg, now))
        else:
            repo.finish(conn, rec.id, failure_fields("interrupted", msg, now))

    # sweep ---------------------------------------------------------------------------

    def sweep(self, conn: Connection, now: dt.datetime | None = None, *, take: bool = True) -> Sweep:
        """Renew this process's leases, requeue (or give up) jobs whose lease expired,
        and, with ``take``, take over queued jobs nobody holds (returned to dispatch)."""
        now = now or utcnow()
        out = Sweep(renewed=self.heartbeat(conn, now=now))
        for rec in repo.expired(conn, now):
            if rec.attempts >= self.max_attempts:
                self.give_up(conn, rec, now, held=True)
                out.given_up.append(rec.id)
                continue
            back = {"status": JobStatus.QUEUED, "worker_id": None, "lease_expires_at": None, "dispatched_at": None}
            if repo.release(conn, rec.id, now, back):
                out.requeued.append(rec.id)
        if take:
            for rec in repo.undispatched(conn):
                if repo.take_undispatched(conn, rec.id, now):
                    out.dispatch.append(rec.replace(dispatched_at=now))
        return out


class JobService:
    """The API process's job service: transitions through the group-committing writer
    (the event loop never waits on the database), reads on worker threads."""

    def __init__(self, settings: Settings, store: Any, worker_id: str | None = None) -> None:
        self.settings = settings
        self.store = store
        self.rules = Transitions(settings, worker_id or worker_identity("api"), in_process=settings.queue == "local")

    @property
    def worker_id(self) -> str:
        return self.rules.worker_id

    def _write(self, op: Callable[[Connection], T], *, deadline_s: float | None = None) -> asyncio.Future[T]:
        return self.store.writer.submit(op, deadline_s=deadline_s)  # type: ignore[no-any-return]

    async def _read(self, fn: Callable[..., T], *args: Any, **kw: Any) -> T:
        return await asyncio.to_thread(self.store.read, fn, *args, **kw)

    # writes ----------------------------------------------------------------------------

    async def accept(
        self,
        rec: JobRecord,
        new_map: PackedMap | None = None,
        *,
        owner: str | None = None,
        priority: Priority = "interactive",
        idem: IdemKey | None = None,
    ) -> JobRecord:
        """Store a new job durably (the returned job is on disk); raises
        :class:`~service.errors.StorageUnavailable` if the database cannot take it now.
        A replayed ``idem`` returns the earlier job instead (compare the ids)."""
        return await self.accept_future(rec, new_map, owner=owner, priority=priority, idem=idem)

    def accept_future(
        self,
        rec: JobRecord,
        new_map: PackedMap | None = None,
        *,
        owner: str | None = None,
        priority: Priority = "interactive",
        idem: IdemKey | None = None,
    ) -> asyncio.Future[JobRecord]:
        """:meth:`accept`, queued now and awaited later: ops commit in the order they
        were queued, so a write queued after this one (the job's outcome) lands after it."""
        return self._write(
            lambda conn: self.rules.accept(conn, rec, new_map, owner=owner, priority=priority, idem=idem),
            deadline_s=self.settings.db_write_timeout_s,
        )

    async def accept_many(
        self, recs: Sequence[JobRecord], new_map: PackedMap | None = None, *, owner: str | None = None,
        priority: Priority = "batch",
    ) -> list[JobRecord]:
        """Store a batch of jobs (and their map if new) in ONE transaction: every job is
        stored or none is (``/scen``)."""

        def op(conn: Connection) -> list[JobRecord]:
            if new_map is not None:
                repo.insert_map_ignore(conn, new_map)
            return [self.rules.accept(conn, rec, None, owner=owner, priority=priority) for rec in recs]

        return await self._write(op, deadline_s=self.settings.db_write_timeout_s)

    def claim_known(self, rec: JobRecord, now: dt.datetime) -> asyncio.Future[bool]:
        return self._write(lambda conn: self.rules.claim_known(conn, rec, now))

    def _local_run(self, known: JobRecord | None) -> JobRecord | None:
        """``known`` if it is a run of this process's own pool (its claim may be unwritten:
        the transitions then write its start and attempt with the end), else None."""
        if self.rules.in_process and known is not None and known.status == JobStatus.RUNNING and known.started_at:
            return known
        return None

    async def finish(self, job_id: str, outcome: Outcome, known: JobRecord | None = None) -> JobRecord | None:
        """Store the outcome; the job as stored afterwards (``known`` spares a read)."""
        now = utcnow()
        run = self._local_run(known)

        def op(conn: Connection) -> JobRecord | None:
            written = self.rules.finish(conn, job_id, outcome, now, run)
            if written is not None and known is not None:
                return known.replace(**{**written, "worker_id": self.worker_id})
            return repo.get(conn, job_id)

        return await self._write(op)

    async def fail(
        self, job_id: str, code: str, message: str, known: JobRecord | None = None, *, held: bool = True
    ) -> JobRecord | None:
        now = utcnow()
        run = self._local_run(known)

        def op(conn: Connection) -> JobRecord | None:
            written = self.rules.fail(conn, job_id, code, message, now, held=held, run=run)
            if written is not None and known is not None:
                return known.replace(**written)
            return repo.get(conn, job_id)

        return await self._write(op)

    async def retry(self, rec: JobRecord, why: str) -> tuple[bool, JobRecord | None]:
        """(queued again for this process, the job as stored)."""

        def op(conn: Connection) -> tuple[bool, JobRecord | None]:
            return self.rules.retry(conn, rec, why), repo.get(conn, rec.id)

        return await self._write(op)

    async def cancel(self, job_id: str, known: JobRecord | None = None) -> tuple[bool, JobRecord | None]:
        run = self._local_run(known)
        return await self._write(
            lambda conn: self.rules.cancel(conn, job_id, run=run), deadline_s=self.settings.db_write_timeout_s
        )

    async def sweep(self, *, take: bool = True) -> Sweep:
        return await self._write(lambda conn: self.rules.sweep(conn, take=take))

    async def undispatch(self, job_ids: Sequence[str]) -> None:
        await self._write(lambda conn: repo.undispatch(conn, job_ids))

    async def take_all_active(self) -> list[JobRecord]:
        """Start-up recovery of a local pool (one server owns a local-mode database):
        every active job becomes queued and held by this process."""
        now = utcnow()

        def op(conn: Connection) -> list[JobRecord]:
            out = []
            for rec in repo.active_jobs(conn):
                if rec.status == JobStatus.RUNNING:
                    # a previous process of this server held it: take it back
                    if rec.attempts >= self.rules.max_attempts:
                        self.rules.give_up(conn, rec, now, held=False)
                        continue
                    back = {"status": JobStatus.QUEUED, "worker_id": None, "lease_expires_at": None, "dispatched_at": now}
                    repo.finish(conn, rec.id, back)
                    rec = rec.replace(status=JobStatus.QUEUED, worker_id=None, lease_expires_at=None)
                elif rec.attempts >= self.rules.max_attempts:
                    self.rules.give_up(conn, rec, now, held=False)
                    continue
                out.append(rec)
            return out

        return await self._write(op)

    # reads -----------------------------------------------------------------------------

    async def get(self, job_id: str) -> JobRecord | None:
        return await self._read(repo.get, job_id)

    async def list(self, **filters: Any) -> tuple[list[JobRecord], int]:
        return await self._read(repo.list_jobs, **filters)

    async def finished(self, ids: Sequence[str]) -> list[JobRecord]:
        return await self._read(repo.get_many_finished, ids)

    async def count_queued(self) -> int:
        return await self._read(repo.count_queued)

    async def count_queued_by(self, owner: str) -> int:
        return await self._read(repo.count_queued_by, owner)

    async def read_active(self) -> list[JobRecord]:
        return await self._read(repo.active_jobs)
