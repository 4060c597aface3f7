"""Every transition of a job, as functions of the caller's transaction: the one place the rules live.

A job goes ``queued -> running -> succeeded | failed | cancelled``; a running job whose
holder dies goes back to ``queued`` (retry) until ``max_attempts``, then fails (give up).
The API (through its group-committing writer) and a Celery worker (through its own
``engine.begin()``) apply the same rules.

**Every active job is held under a lease that a dead process cannot keep.** From its
accept to its outcome a job is held by one process (``worker_id``) until
``lease_expires_at``, and its holder renews the lease every sweep:

* ``queued``, held by the API process that accepted it (in its pool's queue, or held back
  for fair shares): when that process dies, its lease runs out and any sweeper takes the
  job over;
* ``queued`` and sent to a broker (``dispatched_at`` set): a message that no worker
  claims within ``dispatch_timeout_s`` (lost with a worker that had prefetched it) is
  taken over and sent again; a duplicate is harmless, the claim is conditional;
* ``running``, held by the worker that claimed it: a dead worker's lease runs out and the
  job is queued again (its attempts counted);
* ``queued`` and held by nobody (a sweeper gave it up): any sweeper takes it.

Each change is a conditional UPDATE (:mod:`.repository`), so any number of processes may
race on one job: exactly one wins.
"""

from __future__ import annotations

import datetime as dt
import os
import socket
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import Connection

from ..guards import idempotency
from ..guards.idempotency import IdemKey
from ..maps.packing import PackedMap
from ..settings import Settings
from ..storage.models import utcnow
from . import repository as repo
from .records import JobRecord, JobStatus, Priority, failure_fields, outcome_fields
from .spec import Outcome

__all__ = ["Accepted", "Priority", "Sweep", "Transitions", "worker_identity"]

def worker_identity(role: str) -> str:
    """A holder id unique per process (host, pid and a random suffix: pids are reused)."""
    return f"{role}:{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


@dataclass
class Sweep:
    """What one sweep did: requeued, taken-over and given-up job ids, and the jobs to hand over now."""

    requeued: list[str] = field(default_factory=list)
    taken_over: list[str] = field(default_factory=list)
    given_up: list[str] = field(default_factory=list)
    dispatch: list[JobRecord] = field(default_factory=list)
    renewed: int = 0


@dataclass(frozen=True)
class Accepted:
    """The jobs an accept stored (held by this process), or an earlier request's (``replay``)."""

    records: list[JobRecord]
    replay: bool = False


def _run_fields(run: JobRecord) -> dict[str, Any]:
    """What a claim writes: when the job started, its attempt, its holder."""
    return {"started_at": run.started_at, "attempts": run.attempts, "worker_id": run.worker_id}


class Transitions:
    """The rules, each applied inside the caller's transaction ``conn``."""

    def __init__(self, settings: Settings, worker_id: str) -> None:
        self.worker_id = worker_id
        self.lease = dt.timedelta(seconds=settings.lease_s)
        self.dispatch_timeout = dt.timedelta(seconds=settings.dispatch_timeout)
        self.max_attempts = settings.max_attempts

    # accept --------------------------------------------------------------------------

    def hold(self, recs: Sequence[JobRecord], now: dt.datetime | None = None) -> list[JobRecord]:
        """New jobs as this process holds them from their accept on (its id, its lease)."""
        until = (now or utcnow()) + self.lease
        return [r.replace(worker_id=self.worker_id, lease_expires_at=until, dispatched_at=None) for r in recs]

    def accept(
        self,
        conn: Connection,
        recs: Sequence[JobRecord],
        new_map: PackedMap | None = None,
        *,
        idem: IdemKey | None = None,
        ref: str | None = None,
        replay: Callable[[Connection, str], list[JobRecord]] | None = None,
        extra: Callable[[Connection], object] | None = None,
        now: dt.datetime | None = None,
    ) -> Accepted:
        """Store new ``queued`` jobs (as :meth:`hold` made them), with their map if new and
        the ``extra`` rows they belong to (an experiment), all in this transaction.

        With ``idem`` already taken by an earlier request, nothing is stored: the earlier
        request's jobs come back (``replay(conn, its ref)``; by default its one job). ``ref``
        is what the key records for later replays (by default the first job's id)."""
        if idem is not None:
            first = idempotency.claim(conn, idem, ref or recs[0].id, now or utcnow())
            if first is not None:
                earlier = replay(conn, first) if replay is not None else [r for r in [repo.get(conn, first)] if r]
                if earlier:
                    return Accepted(earlier, replay=True)
        if new_map is not None:
            repo.insert_map_ignore(conn, new_map)
        if extra is not None:
            extra(conn)
        for rec in recs:
            repo.insert_job(conn, rec)
        return Accepted(list(recs))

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
        """Claim a job this process holds in memory and runs (the pool): no read first."""
        return repo.claim(conn, rec.id, self.worker_id, now, now + self.lease)

    def heartbeat(self, conn: Connection, job_id: str | None = None, now: dt.datetime | None = None) -> int:
        """Renew this process's lease on one job (or on every job it holds); 0: the lease was lost."""
        return repo.renew(conn, self.worker_id, (now or utcnow()) + self.lease, job_id)

    # finish / fail / retry / cancel --------------------------------------------------

    def finish(
        self, conn: Connection, job_id: str, outcome: Outcome, now: dt.datetime | None = None,
        run: JobRecord | None = None,
    ) -> dict[str, Any] | None:
        """Write the outcome if this process still holds the job (else someone else does,
        or it was cancelled: the late result is dropped, never written twice).

        ``run`` is the job as this process ran it when its claim may not be written yet
        (a short job in the pool): its start and attempt are written with the outcome.
        Returns the fields written, or None if the result was dropped."""
        fields = outcome_fields(outcome, now or utcnow())
        if run is not None:
            fields.update(_run_fields(run))
        return fields if repo.finish(conn, job_id, fields, self.worker_id) else None

    def fail(
        self, conn: Connection, job_id: str, code: str, message: str, now: dt.datetime | None = None, *,
        held: bool = True, run: JobRecord | None = None,
    ) -> dict[str, Any] | None:
        """Fail a job outside its kind's code (missing map, deadline overrun, …); ``run`` and the result as in :meth:`finish`."""
        fields = failure_fields(code, message, now or utcnow())
        if run is not None:
            fields.update(_run_fields(run))
        return fields if repo.finish(conn, job_id, fields, self.worker_id if held else None) else None

    def retry(self, conn: Connection, run: JobRecord, why: str, now: dt.datetime | None = None) -> bool:
        """The process running ``run`` for this holder died: back to ``queued``, still held
        here (True), or failed ``worker_lost`` after ``max_attempts`` runs (False)."""
        now = now or utcnow()
        if run.attempts >= self.max_attempts:
            msg = f"{why}; the job ran {run.attempts} times (GRIDPLAN_MAX_ATTEMPTS), giving up"
            fields = {**failure_fields("worker_lost", msg, now), **_run_fields(run)}
            repo.finish(conn, run.id, fields, self.worker_id)
            return False
        return repo.requeue(conn, run.id, self.worker_id, now + self.lease, run.attempts)

    def cancel(
        self, conn: Connection, job_id: str, now: dt.datetime | None = None, run: JobRecord | None = None
    ) -> tuple[bool, JobRecord | None]:
        """Cancel a queued or running job: (did this call cancel it, the job or None);
        ``run`` as in :meth:`finish`."""
        extra = _run_fields(run) if run is not None else None
        changed = repo.cancel(conn, job_id, now or utcnow(), extra)
        return changed, repo.get(conn, job_id)

    def give_up(self, conn: Connection, rec: JobRecord, now: dt.datetime, *, held: bool) -> None:
        """Fail a job that ran ``max_attempts`` times already as ``interrupted``."""
        msg = f"the job was interrupted {rec.attempts} times (workers or servers lost); giving up"
        if held:
            repo.release(conn, rec.id, now, failure_fields("interrupted", msg, now))
        else:
            repo.finish(conn, rec.id, failure_fields("interrupted", msg, now))

    # broker hand-overs ---------------------------------------------------------------

    def sent(self, conn: Connection, job_ids: Sequence[str], now: dt.datetime | None = None) -> None:
        """These queued jobs' messages went to the broker now (their unclaimed-after bound starts)."""
        repo.mark_sent(conn, job_ids, now or utcnow())

    # sweep and recovery --------------------------------------------------------------

    def sweep(self, conn: Connection, now: dt.datetime | None = None) -> Sweep:
        """Renew this process's leases; requeue (or give up) running jobs whose lease
        expired; take over queued jobs whose holder's lease expired, that nobody holds, or
        whose broker message went unclaimed too long. The taken jobs are returned to be
        handed to this process's backend (they are held by it now)."""
        now = now or utcnow()
        until = now + self.lease
        out = Sweep(renewed=self.heartbeat(conn, now=now))
        for rec in repo.expired(conn, now):
            if rec.status == JobStatus.RUNNING and rec.attempts >= self.max_attempts:
                self.give_up(conn, rec, now, held=True)
                out.given_up.append(rec.id)
                continue
            held = {"status": JobStatus.QUEUED, "worker_id": self.worker_id, "lease_expires_at": until, "dispatched_at": None}
            if repo.release(conn, rec.id, now, held):
                (out.requeued if rec.status == JobStatus.RUNNING else out.taken_over).append(rec.id)
                out.dispatch.append(rec.replace(status=JobStatus.QUEUED, worker_id=self.worker_id, lease_expires_at=until))
        for rec in repo.unheld(conn):
            if repo.take_unheld(conn, rec.id, self.worker_id, until):
                out.taken_over.append(rec.id)
                out.dispatch.append(rec.replace(worker_id=self.worker_id, lease_expires_at=until))
        for rec in repo.stale_sent(conn, now - self.dispatch_timeout):
            if repo.take_stale(conn, rec.id, self.worker_id, until, now - self.dispatch_timeout):
                out.taken_over.append(rec.id)
                out.dispatch.append(rec.replace(worker_id=self.worker_id, lease_expires_at=until, dispatched_at=None))
        return out

    def unhold(self, conn: Connection, job_ids: Sequence[str]) -> None:
        """Stop holding queued jobs this process cannot hand over (no broker): any sweeper takes them."""
        repo.unhold(conn, job_ids, self.worker_id)

    def take_all(self, conn: Connection, now: dt.datetime | None = None) -> list[JobRecord]:
        """Start-up recovery of a pool that owns its database (one server per database):
        every active job becomes ``queued`` and held by this process, oldest first; one
        that ran ``max_attempts`` times already fails ``interrupted``."""
        now = now or utcnow()
        until = now + self.lease
        out = []
        for rec in repo.active_jobs(conn):
            if rec.attempts >= self.max_attempts:
                self.give_up(conn, rec, now, held=False)
                continue
            held = {"status": JobStatus.QUEUED, "worker_id": self.worker_id, "lease_expires_at": until, "dispatched_at": None}
            if repo.finish(conn, rec.id, held):
                out.append(rec.replace(**held))
        return out
