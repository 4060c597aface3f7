"""What every queue backend does the same way: reserving, waiting, cancelling, sweeping.

The database is the source of truth and :class:`~service.jobs.JobService` owns every
state change; a backend only moves job ids (and, locally, map cells) to workers and
reports what its workers did through the service.
"""

from __future__ import annotations

import abc
import asyncio
import logging
from collections import OrderedDict
from collections.abc import Callable
from typing import Any, Self

from ..errors import QueueFull, StorageUnavailable
from ..guards import idempotency
from ..jobs import JobRecord, JobService
from ..jobs.spec import Outcome
from ..maps.packing import PackedMap
from ..settings import Settings

__all__ = ["JobQueue", "Reservation"]

log = logging.getLogger("gridplan.queue")


RECENT_FINISHED = 4096
"""Finished jobs remembered for late waiters (a few hundred bytes each)."""


class Reservation:
    """Places in the bounded queue, held while the job rows are being written."""

    def __init__(self, owner: JobQueue, n: int = 1) -> None:
        self._owner: JobQueue | None = owner
        self._n = n
        owner._reserved += n

    def release(self) -> None:
        if self._owner is not None:
            self._owner._reserved -= self._n
            self._owner = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


class JobQueue(abc.ABC):
    """A backend: ``submit`` accepted jobs, report outcomes through the job service."""

    name = "abstract"
    takes_unhanded = True
    """Whether this backend's sweeper takes over queued jobs no backend holds."""
    sends_cells = False
    """Whether the backend ships map cells with the job (the local pool) or only its id."""
    dispatches_before_commit = False
    """Whether a job may be handed over while its accept commits (the local pool: its
    workers get the job from memory and report to this process; a Celery worker reads
    the job from the database, so it must be there first)."""

    def __init__(
        self,
        settings: Settings,
        jobs: JobService,
        find_map: Callable[[str], PackedMap | None],
    ) -> None:
        self.settings = settings
        self.jobs = jobs
        self.find_map = find_map
        self._reserved = 0
        self._waiters: dict[str, asyncio.Future[JobRecord]] = {}
        self._known: dict[str, JobRecord] = {}
        """The last known state of each active job submitted here (spares a read at finish)."""
        self._uncommitted: set[str] = set()
        """Jobs handed over while their accept commits (not counted as this process's own yet)."""
        self._finished: OrderedDict[str, JobRecord] = OrderedDict()
        """The last jobs this process finished, for a waiter that comes after the end."""
        self._sweeper: asyncio.Task[None] | None = None
        self.metrics: Any = None
        """:class:`~service.metrics.Metrics`, set by the app (None in tests that build a queue alone)."""
        self._stopping = False
        self._purge = idempotency.PurgeClock(settings.idempotency_purge_s)

    # -- backend-specific ----------------------------------------------------------------

    @abc.abstractmethod
    async def start(self) -> None: ...

    @abc.abstractmethod
    async def stop(self) -> None: ...

    @abc.abstractmethod
    def depth(self) -> int:
        """Jobs accepted but not yet handed to a worker."""

    def unclaimed_running(self, owner: str) -> int:
        """``owner``'s jobs running here whose claim is not written yet (the database
        still says ``queued``); only the local pool has such jobs."""
        return 0

    def depths(self) -> dict[str, int] | None:
        """Waiting jobs per priority, if this process knows them all (the local pool);
        None: the queue is shared (Celery), /metrics counts queued jobs in the database."""
        return None

    @abc.abstractmethod
    def _enqueue(self, rec: JobRecord, packed: PackedMap | None) -> None:
        """Hand an accepted (already stored) job to the workers."""

    @abc.abstractmethod
    def _stop_job(self, job_id: str) -> None:
        """Make sure a cancelled job stops: drop it if waiting, stop it if running."""

    @abc.abstractmethod
    def health(self) -> dict[str, Any]:
        """``{"ready": bool, ...}`` for /readyz."""

    @abc.abstractmethod
    async def recover(self) -> int:
        """At start-up: take back the jobs this deployment left active."""

    def can_take(self) -> bool:
        """Whether the sweeper should take over unhanded jobs now."""
        return self.takes_unhanded

    # -- shared behaviour ----------------------------------------------------------------

    def reserve(self, n: int = 1) -> Reservation:
        """``n`` places in the queue at once (all or none), or ``queue_full`` (503 with
        Retry-After). No await between the check and the count: racing batches cannot
        both pass it."""
        if not self.fits(n):
            what = "the job queue is full" if n == 1 else f"a batch of {n} jobs does not fit in the queue"
            raise QueueFull(
                f"{what} ({self.settings.queue_limit} jobs may wait); retry later",
                retry_after_s=self.settings.retry_after(),
            )
        return Reservation(self, n)

    def fits(self, n: int = 1) -> bool:
        """Would ``n`` more jobs fit now (a cheap check before validating a request)?"""
        return self.depth() + self._reserved + n <= self.settings.queue_limit

    def submit(
        self, rec: JobRecord, packed: PackedMap | None, reservation: Reservation | None = None, *, stored: bool = True
    ) -> None:
        """Queue a job (``stored=False``: its accept is still committing; call
        :meth:`stored` or :meth:`withdraw` after); waiters are registered before any
        outcome can arrive."""
        if not stored:
            self._uncommitted.add(rec.id)
        loop = asyncio.get_running_loop()
        self._waiters.setdefault(rec.id, loop.create_future())
        self._known[rec.id] = rec
        try:
            self._enqueue(rec, packed)
        finally:
            if reservation is not None:
                reservation.release()

    def stored(self, job_id: str) -> None:
        """A job submitted with ``stored=False`` is now in the database."""
        self._uncommitted.discard(job_id)

    def withdraw(self, job_id: str) -> None:
        """Forget a job handed over before its accept committed, when that commit failed
        (only backends with ``dispatches_before_commit``): stop it, wake no one."""
        self._uncommitted.discard(job_id)
        self._stop_job(job_id)
        self._known.pop(job_id, None)
        fut = self._waiters.pop(job_id, None)
        if fut is not None and not fut.done():
            fut.cancel()

    async def wait(self, job_id: str, timeout: float) -> JobRecord | None:
        """The finished job within ``timeout`` seconds, else None (the job goes on)."""
        fut = self._waiters.get(job_id)
        if fut is None:  # finished before anyone waited (a fast job, planned while it was accepted)
            return self._finished.get(job_id)
        try:
            return await asyncio.wait_for(asyncio.shield(fut), timeout)
        except TimeoutError:
            return None

    async def cancel(self, job_id: str) -> tuple[bool, JobRecord | None]:
        """Cancel a queued or running job: the job says ``cancelled`` at once (durable),
        then the backend stops the work. Returns (cancelled now, job or None)."""
        changed, rec = await self.jobs.cancel(job_id, self._known.get(job_id))
        if changed:
            self._stop_job(job_id)
            self._completed(job_id, rec)
        return changed, rec

    def start_sweeper(self) -> None:
        self._sweeper = asyncio.create_task(self._sweep_loop(), name="gridplan-sweeper")

    async def stop_sweeper(self) -> None:
        self._stopping = True
        if self._sweeper is not None:
            self._sweeper.cancel()
            try:
                await self._sweeper
            except asyncio.CancelledError:
                pass

    async def _sweep_loop(self) -> None:
        """Renew this process's leases, requeue expired ones, take over unhanded jobs."""
        while not self._stopping:
            await asyncio.sleep(self.settings.sweep_interval_s)
            try:
                await self.sweep_once()
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # noqa: BLE001 - logged once by the writer; try again later
                log.debug("sweep failed: %r", exc)

    async def sweep_once(self) -> None:
        s = await self.jobs.sweep(take=self.can_take())
        if s.requeued or s.given_up:
            log.warning("sweeper: %d expired lease(s) requeued, %d given up", len(s.requeued), len(s.given_up))
            if self.metrics is not None:
                self.metrics.lease_expiries.inc(len(s.requeued) + len(s.given_up))
                self.metrics.retries.inc(len(s.requeued))
                self.metrics.given_up.inc(len(s.given_up))
        for rec in s.dispatch:
            packed = None
            if self.sends_cells:
                packed = await asyncio.to_thread(self.find_map, rec.map_id)
                if packed is None:
                    await self._fail(rec.id, "internal_error", f"the job's map {rec.map_id} is missing", held=False)
                    continue
            self.submit(rec, packed)
        if self._purge.due():
            await self._purge_idempotency()

    async def _purge_idempotency(self) -> None:
        """Housekeeping after the sweep proper (a failure here never delays a job)."""
        try:
            dropped = await self.jobs.store.writer.submit(idempotency.purge)
        except Exception as exc:  # noqa: BLE001 - next time
            log.warning("idempotency purge failed: %r", exc)
            return
        if dropped:
            log.info("sweeper: %d expired Idempotency-Key record(s) dropped", dropped)

    async def _finish(self, job_id: str, outcome: Outcome) -> None:
        rec = await self._until_stored(lambda: self.jobs.finish(job_id, outcome, self._known.get(job_id)), job_id)
        self._completed(job_id, rec)

    async def _fail(self, job_id: str, code: str, message: str, *, held: bool = True) -> None:
        rec = await self._until_stored(
            lambda: self.jobs.fail(job_id, code, message, self._known.get(job_id), held=held), job_id
        )
        self._completed(job_id, rec)

    async def _until_stored(self, write: Callable[[], Any], job_id: str) -> JobRecord | None:
        """A final write, retried while the database cannot take it (a lock, a full
        disk): the result exists only here until then. Gives up only at shutdown (the
        job is still active in the database and runs again at the next start)."""
        delay = 0.5
        while True:
            try:
                return await write()  # type: ignore[no-any-return]
            except StorageUnavailable:
                if self._stopping:
                    return None
            except Exception:
                log.exception("could not store the end of job %s", job_id)
                return None
            await asyncio.sleep(delay)
            delay = min(5.0, delay * 2)

    def _completed(self, job_id: str, rec: JobRecord | None) -> None:
        if rec is None or rec.active:
            return
        self._known.pop(job_id, None)
        if self.metrics is not None:
            self.metrics.job_finished(rec)
        self._finished[job_id] = rec
        while len(self._finished) > RECENT_FINISHED:
            self._finished.popitem(last=False)
        fut = self._waiters.pop(job_id, None)
        if fut is not None and not fut.done():
            fut.set_result(rec)
