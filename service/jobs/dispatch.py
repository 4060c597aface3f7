"""Between the job service and a queue backend: reservations, hand-overs, waiters, the sweeper.

Everything here is the same for every backend; a backend only moves jobs to workers and
reports what they did (:mod:`service.queue.base`). A job is handed over once it is
accepted (or while its accept commits), waited on by the request that made it, written
when it ends, and retried or given up when its worker dies. The sweeper renews this
process's leases every ``sweep_interval_s`` and hands over the jobs it takes over
(:meth:`.transitions.Transitions.sweep`).

A job of this process's own workers has its claim (``running``, attempt, holder) written
only once it has run ``CLAIM_AFTER_S``; a shorter job's start and attempt are written with
its outcome. A job of a few milliseconds thus costs two writes (accept, finish), not
three, while ``GET /jobs/{id}`` of a longer job says ``running`` within that moment; and
one write when its request waits for it (below).

A request that waits for its job anyway may have the accept itself deferred
(:meth:`Dispatcher.hand_over_deferred`, for a backend whose workers take jobs from memory):
the job runs at once, and if it ends within ``DEFER_S`` its row is written once, finished
(one write, one commit); otherwise the ``queued`` row is written then, and before anything
else is written of it (a claim, a failure, a retry, a cancel) or the answer leaves. Either
way nothing is acknowledged before it is stored: a crash in between loses a job nobody
was told of, as a crash before its accept would.
"""

from __future__ import annotations

import asyncio
import logging
from collections import OrderedDict
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass
from typing import Any, Self

from ..errors import QueueFull, StorageUnavailable
from ..guards import idempotency
from ..maps.packing import PackedMap
from ..queue.base import Handover, QueueBackend, QueueStatus
from ..settings import Settings
from ..storage.models import utcnow
from .records import JobRecord, JobStatus
from .service import JobService
from .spec import Outcome

__all__ = ["CLAIM_AFTER_S", "Dispatcher", "Reservation"]

log = logging.getLogger("gridplan.queue")

CLAIM_AFTER_S = 0.2
"""A job still running after this long has its claim written (see the module docstring)."""
DEFER_S = CLAIM_AFTER_S
"""The longest a waited-for job's accept is deferred (see the module docstring): at most the
claim's delay, so a claim never finds its row unwritten."""
RECENT_FINISHED = 4096
"""Finished jobs remembered for late waiters (a few hundred bytes each)."""


class Reservation:
    """Places in the bounded queue, held while the job rows are being written."""

    def __init__(self, owner: Dispatcher, n: int = 1) -> None:
        self._owner: Dispatcher | None = owner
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


@dataclass
class _Deferred:
    """A job handed over before its row was written (see :meth:`Dispatcher.hand_over_deferred`)."""

    rec: JobRecord
    store: Callable[[JobRecord], asyncio.Future[Any]]
    """Queues the write of the job's row (as given: queued, or finished) with its accept's other rows."""
    stored: asyncio.Future[Any]
    """What the admission awaits: the accept's result once that write committed."""
    timer: asyncio.TimerHandle | None = None


@dataclass
class _Run:
    """A job running on a worker of this process, as it would be stored once claimed."""

    rec: JobRecord
    claim: asyncio.TimerHandle | None = None
    claimed: bool = False


class Dispatcher:
    """The job service's side of the queue seam (it implements :class:`~service.queue.base.Events`)."""

    def __init__(
        self,
        settings: Settings,
        jobs: JobService,
        backend: QueueBackend,
        find_map: Callable[[str], PackedMap | None],
        metrics: Any = None,
    ) -> None:
        self.settings = settings
        self.jobs = jobs
        self.backend = backend
        self._find_map = find_map
        self.metrics = metrics
        """:class:`~service.metrics.Metrics` (None in tests that build a dispatcher alone)."""
        self._reserved = 0
        self._waiters: dict[str, asyncio.Future[JobRecord]] = {}
        self._known: dict[str, JobRecord] = {}
        """The last known state of each active job handed over here (spares a read at its end)."""
        self._runs: dict[str, _Run] = {}
        self._uncommitted: set[str] = set()
        """Jobs handed over while their accept commits, or before it is written (not in the database yet)."""
        self._deferred: dict[str, _Deferred] = {}
        """Jobs handed over whose row is not queued for writing yet."""
        self._wait_from: dict[str, float] = {}
        """When a deferred job's request began waiting (its :meth:`wait` counts from there)."""
        self._finished: OrderedDict[str, JobRecord] = OrderedDict()
        self._tasks: set[asyncio.Task[Any]] = set()
        self._sweeper: asyncio.Task[None] | None = None
        self._stopping = False
        self._purge = idempotency.PurgeClock(settings.idempotency_purge_s)

    # -- lifecycle -------------------------------------------------------------------------

    async def start(self) -> None:
        await self.backend.start(self)
        self._sweeper = asyncio.create_task(self._sweep_loop(), name="gridplan-sweeper")

    async def stop(self) -> None:
        self._stopping = True
        for job_id in list(self._deferred):  # stored before the writer stops
            self._store_deferred(job_id)
        if self._sweeper is not None:
            self._sweeper.cancel()
            try:
                await self._sweeper
            except asyncio.CancelledError:
                pass
        await self.backend.stop()
        if self._tasks:  # outcomes being stored
            await asyncio.wait(list(self._tasks), timeout=5)

    # -- for the admission path ------------------------------------------------------------

    def status(self) -> QueueStatus:
        return self.backend.status()

    def fits(self, n: int = 1) -> bool:
        """Would ``n`` more jobs fit now (a cheap check before validating a request)?"""
        return self.backend.status().depth + self._reserved + n <= self.settings.queue_limit

    def reserve(self, n: int = 1) -> Reservation:
        """``n`` places in the queue at once (all or none), or ``queue_full`` (503 with
        Retry-After). No await between the check and the count: racing batches cannot
        both pass it."""
        if not self.fits(n):
            what = "the job queue is full" if n == 1 else f"a batch of {n} jobs does not fit in the queue"
            raise QueueFull(f"{what} ({self.settings.queue_limit} jobs may wait); retry later", retry_after_s=self.settings.retry_after())
        return Reservation(self, n)

    def hand_over(self, rec: JobRecord, packed: PackedMap | None, committed: asyncio.Future[Any] | None = None) -> None:
        """Give an accepted job to the backend; its waiter exists before any outcome can arrive."""
        self._waiters.setdefault(rec.id, asyncio.get_running_loop().create_future())
        self._known[rec.id] = rec
        if committed is not None and not committed.done():
            self._uncommitted.add(rec.id)
            committed.add_done_callback(lambda _: self._uncommitted.discard(rec.id))
        self.backend.submit(Handover(rec, packed, committed))

    def hand_over_deferred(
        self,
        rec: JobRecord,
        packed: PackedMap,
        store: Callable[[JobRecord], asyncio.Future[Any]],
        defer_s: float,
    ) -> asyncio.Future[Any]:
        """Give a job to the backend before its row is written (a backend whose workers take
        jobs from memory, for a request that waits for the job anyway). ``store(rec)`` queues
        the write of its row: finished, if its outcome comes within ``defer_s`` (one write for
        the whole job); else queued, at ``defer_s`` or as soon as anything else is to be
        written of it. The future resolves with what ``store``'s write gave once committed
        (after the finished job was made known here), or fails with it."""
        loop = asyncio.get_running_loop()
        d = _Deferred(rec, store, loop.create_future())
        self._deferred[rec.id] = d
        self._uncommitted.add(rec.id)
        self._wait_from[rec.id] = loop.time()
        d.timer = loop.call_later(defer_s, self._store_deferred, rec.id)
        self.hand_over(rec, packed)
        return d.stored

    def _store_deferred(self, job_id: str, final: JobRecord | None = None) -> None:
        """Queue the write of a deferred job's row now (``final``: the job finished), once;
        a write queued after this call lands after it."""
        d = self._deferred.pop(job_id, None)
        if d is None:
            return
        if d.timer is not None:
            d.timer.cancel()
        write = d.store(final if final is not None else d.rec)

        def committed(f: asyncio.Future[Any]) -> None:
            self._uncommitted.discard(job_id)
            if d.stored.done():
                return
            if f.cancelled():
                d.stored.cancel()
            elif f.exception() is not None:
                d.stored.set_exception(f.exception())  # type: ignore[arg-type]
            else:
                if final is not None:
                    self._completed(job_id, final)
                d.stored.set_result(f.result())

        write.add_done_callback(committed)

    def withdraw(self, job_id: str) -> None:
        """Forget a job handed over before its accept committed, when that commit failed."""
        d = self._deferred.pop(job_id, None)
        if d is not None and d.timer is not None:
            d.timer.cancel()
        self._uncommitted.discard(job_id)
        self._wait_from.pop(job_id, None)
        self.backend.cancel(job_id)
        self._forget_run(job_id)
        self._known.pop(job_id, None)
        fut = self._waiters.pop(job_id, None)
        if fut is not None and not fut.done():
            fut.cancel()

    async def wait(self, job_id: str, timeout: float) -> JobRecord | None:
        """The finished job within ``timeout`` seconds, else None (the job goes on). A job
        this process does not wait on (a retry of another request's) is polled in the database."""
        fut = self._waiters.get(job_id)
        began = self._wait_from.pop(job_id, None)
        if began is not None:  # the admission waited for it already (a deferred accept)
            timeout = max(0.0, timeout - (asyncio.get_running_loop().time() - began))
        if fut is not None:
            try:
                return await asyncio.wait_for(asyncio.shield(fut), timeout)
            except TimeoutError:
                return None
        done = self._finished.get(job_id)
        if done is not None:
            return done
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while True:
            rec = await self.jobs.get(job_id)
            if rec is not None and not rec.active:
                return rec
            left = deadline - loop.time()
            if left <= 0:
                return None
            await asyncio.sleep(min(0.05, left))

    async def cancel(self, job_id: str) -> tuple[bool, JobRecord | None]:
        """Cancel a queued or running job: it says ``cancelled`` at once (durable), then
        the backend stops the work. Returns (cancelled now, job or None)."""
        self._store_deferred(job_id)  # its row first
        run = self._runs.get(job_id)
        changed, rec = await self.jobs.cancel(job_id, run.rec if run is not None else None)
        if changed:
            self.backend.cancel(job_id)
            self._forget_run(job_id)
            self._completed(job_id, rec)
        return changed, rec

    def unclaimed_running(self, owner: str) -> int:
        """``owner``'s jobs running here whose claim is not written yet (the database still says ``queued``)."""
        return sum(
            1 for job_id, run in self._runs.items()
            if not run.claimed and run.rec.owner == owner and job_id not in self._uncommitted
        )

    def unstored_queued(self, owner: str) -> int:
        """``owner``'s jobs handed over here, not stored yet and not started (queued, though
        the database does not count them yet)."""
        return sum(
            1 for job_id in self._uncommitted
            if job_id not in self._runs and (rec := self._known.get(job_id)) is not None and rec.owner == owner
        )

    # -- events from the backend -----------------------------------------------------------

    async def prepare(
        self, packed: PackedMap, wait_s: float, parent: str | None = None, cells: tuple[int, int, int, int] | None = None
    ) -> bool:
        """Let an idle worker of the backend prepare a new map version made from ``parent`` (a
        hint; see QueueBackend.prepare) and wait up to ``wait_s`` for it: True if it is prepared.
        ``cells``: the box ``(x0, y0, x1, y1)`` of the cells that differ from ``parent``."""
        fut = self.backend.prepare(packed, parent, cells)
        if fut is None:
            return False
        try:
            await asyncio.wait_for(asyncio.shield(fut), wait_s)
        except TimeoutError:
            return False
        return True

    def find_map(self, map_id: str) -> PackedMap | None:
        return self._find_map(map_id)

    def started(self, job_id: str) -> None:
        known = self._known.get(job_id)
        if known is None:
            return
        run = _Run(known.replace(status=JobStatus.RUNNING, started_at=utcnow(), attempts=known.attempts + 1,
                                 worker_id=self.jobs.worker_id))
        self._known[job_id] = run.rec
        self._forget_run(job_id)
        self._runs[job_id] = run
        run.claim = asyncio.get_running_loop().call_later(CLAIM_AFTER_S, self._claim, job_id, run)

    def _claim(self, job_id: str, run: _Run) -> None:
        if self._runs.get(job_id) is run and run.rec.started_at is not None:
            self._store_deferred(job_id)  # its row first
            write = self.jobs.claim_known(run.rec, run.rec.started_at)

            def committed(f: asyncio.Future[bool]) -> None:  # from now on the database says running
                if not f.cancelled() and f.exception() is None:
                    run.claimed = True

            write.add_done_callback(committed)
            _log_failure(write)

    def _forget_run(self, job_id: str) -> _Run | None:
        run = self._runs.pop(job_id, None)
        if run is not None and run.claim is not None:
            run.claim.cancel()
        return run

    async def finished(self, job_id: str, outcome: Outcome) -> None:
        if job_id not in self._known:  # ended already (cancelled, or failed at its deadline)
            return
        run = self._forget_run(job_id)
        if job_id in self._deferred:  # not written yet: its one write is the finished job
            known = run.rec if run is not None else self._known[job_id]
            self._store_deferred(job_id, self.jobs.finished_record(known, outcome))
            return
        rec = await self._until_stored(
            lambda: self.jobs.finish(job_id, outcome, self._known.get(job_id), run.rec if run else None), job_id
        )
        self._completed(job_id, rec)

    async def failed(self, job_id: str, code: str, message: str) -> None:
        if job_id not in self._known:
            return
        self._store_deferred(job_id)  # its row first
        run = self._forget_run(job_id)
        rec = await self._until_stored(
            lambda: self.jobs.fail(job_id, code, message, self._known.get(job_id), run=run.rec if run else None), job_id
        )
        self._completed(job_id, rec)

    async def lost(self, job_id: str, why: str) -> JobRecord | None:
        """Its worker died: the job as queued again (run it first), or None (it failed, or was cancelled)."""
        self._store_deferred(job_id)  # its row first
        run = self._forget_run(job_id)
        known = run.rec if run is not None else self._known.get(job_id)
        if known is None:
            return None
        log.error("the worker running job %s (attempt %d) died: %s", job_id, known.attempts, why)
        try:
            again, stored = await self.jobs.retry(known, why)
        except Exception:
            log.exception("could not requeue job %s (it runs again when its lease is taken over)", job_id)
            return None
        if not again or stored is None or stored.status != JobStatus.QUEUED:
            self._completed(job_id, stored)
            return None
        if self.metrics is not None:
            self.metrics.retries.inc()
        self._known[job_id] = stored
        return stored

    def ended(self, recs: Sequence[JobRecord]) -> None:
        for rec in recs:
            self._completed(rec.id, rec)

    def waiting(self) -> list[str]:
        return list(self._waiters)

    def sent(self, job_ids: Sequence[str]) -> None:
        _log_failure(self.jobs.sent(job_ids))

    def unsent(self, job_ids: Sequence[str]) -> None:
        _log_failure(self.jobs.unsent(job_ids))

    async def recover_all(self) -> list[Handover]:
        """Every active job of this database, now queued and held by this process (for a
        backend that owns its database), with a waiter each."""
        try:
            recs = await self.jobs.take_all()
        except StorageUnavailable:  # their leases lapse; the sweeper takes them over once writes work
            log.error("start-up recovery skipped: the database cannot take writes (the sweeper takes the jobs over later)")
            return []
        loop = asyncio.get_running_loop()
        for rec in recs:
            self._waiters.setdefault(rec.id, loop.create_future())
            self._known[rec.id] = rec
        if recs:
            log.info("recovery: %d job(s) queued again", len(recs))
        return [Handover(rec, None) for rec in recs]

    async def count_queued(self) -> int:
        return await self.jobs.count_queued()

    async def finished_of(self, job_ids: Sequence[str]) -> list[JobRecord]:
        return await self.jobs.finished(job_ids)

    # -- the sweeper -----------------------------------------------------------------------

    async def _sweep_loop(self) -> None:
        while not self._stopping:
            try:
                await self.sweep_once()
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # noqa: BLE001 - logged once by the writer; try again later
                log.debug("sweep failed: %r", exc)
            await asyncio.sleep(self.settings.sweep_interval_s)

    async def sweep_once(self) -> None:
        s = await self.jobs.sweep()
        if s.requeued or s.given_up or s.taken_over:
            log.warning(
                "sweeper: %d expired lease(s) requeued, %d job(s) taken over, %d given up",
                len(s.requeued), len(s.taken_over), len(s.given_up),
            )
            if self.metrics is not None:
                self.metrics.lease_expiries.inc(len(s.requeued) + len(s.given_up))
                self.metrics.retries.inc(len(s.requeued))
                self.metrics.given_up.inc(len(s.given_up))
        for rec in s.dispatch:
            if rec.id not in self._runs:  # one running here whose lease lapsed (a stalled loop) goes on as it is
                self.hand_over(rec, None)
        if self._purge.due():
            await self._purge_idempotency()

    async def _purge_idempotency(self) -> None:
        """Housekeeping after the sweep proper (a failure here never delays a job)."""
        try:
            dropped = await self.jobs.write(idempotency.purge)
        except Exception as exc:  # noqa: BLE001 - next time
            log.warning("idempotency purge failed: %r", exc)
            return
        if dropped:
            log.info("sweeper: %d expired Idempotency-Key record(s) dropped", dropped)

    # -- helpers ---------------------------------------------------------------------------

    async def _until_stored(self, write: Callable[[], Awaitable[JobRecord | None]], job_id: str) -> JobRecord | None:
        """A final write, retried while the database cannot take it (a lock, a full
        disk): the result exists only here until then. Gives up only at shutdown (the
        job is still active in the database and runs again under a new holder)."""
        delay = 0.5
        while True:
            try:
                return await write()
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
        self._wait_from.pop(job_id, None)
        self._known.pop(job_id, None)
        self._forget_run(job_id)
        if self.metrics is not None:
            self.metrics.job_finished(rec)
        self._finished[job_id] = rec
        while len(self._finished) > RECENT_FINISHED:
            self._finished.popitem(last=False)
        fut = self._waiters.pop(job_id, None)
        if fut is not None and not fut.done():
            fut.set_result(rec)


def _log_failure(fut: asyncio.Future[Any]) -> None:
    def done(f: asyncio.Future[Any]) -> None:
        if not f.cancelled() and f.exception() is not None:
            log.error("database write failed: %r", f.exception())

    fut.add_done_callback(done)
