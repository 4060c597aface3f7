"""The ``celery`` backend: the API stores a job and enqueues its id; ``gridplan worker``
processes on any machine claim it in the database, run it by its kind, and write the
outcome back.

Recovery does not rest on the broker: every active job is held under a lease in its row
(:mod:`service.jobs.transitions`). A claimed job's worker renews its lease; a job the API
holds back for fair shares is held under the API process's lease; a message sent but
never claimed (lost with a worker that had prefetched it) is taken over once it has
waited ``dispatch_timeout_s``. The sweepers in every API process and every worker take
over what a dead process held and send it again. A message may therefore arrive twice:
the claim is a conditional ``UPDATE … WHERE status = 'queued'`` and the result write one
``… WHERE worker_id = me``, so a job runs to at most one stored result.

Fair shares: the API does not hand every accepted job to the broker at once (a FIFO
there would run one key's thousand batch jobs before another key's first). Per priority
it keeps at most ``celery_in_flight_limit`` jobs sent and not finished; the rest wait
in a :class:`~service.queue.fair.FairQueue` (keys in turn, FIFO per key), the same
order as the local pool, and are sent as jobs finish.

Why these Celery settings: JSON only (a message is a job id, never a pickle); late
acknowledgement and a prefetch of one (a message held by a dead worker also comes back
through the broker, harmlessly); a time limit per task from the deadline rule of
:mod:`.base`; a node name unique per process.
"""

from __future__ import annotations

import asyncio
import logging
import os
import queue
import threading
import time
import uuid
from collections.abc import Callable
from typing import Any, ClassVar

from celery import Celery
from celery.exceptions import SoftTimeLimitExceeded
from celery.signals import worker_process_init, worker_ready, worker_shutdown
from sqlalchemy import Engine

from ..guards import idempotency
from ..jobs import kinds
from ..jobs import repository as repo
from ..jobs.records import TERMINAL, JobRecord
from ..jobs.transitions import Transitions, worker_identity
from ..runner.problems import LayerGone, costmap_ids
from ..runner.process import prepare_map
from ..settings import Settings
from ..storage import layers as layer_sql
from ..storage.lineage import version_of
from .base import Events, Handover, QueueBackend, QueueStatus, kill_after_s, overrun_message
from .fair import LANES, FairQueue

__all__ = ["TASK_NAME", "CeleryQueue", "WorkerRuntime", "make_celery", "worker_app", "worker_argv"]

log = logging.getLogger("gridplan.celery")

TASK_NAME = "gridplan.run_job"
QUEUE_NAME = "gridplan"
BATCH_QUEUE_NAME = "gridplan.batch"
"""Batch jobs wait here; workers read QUEUE_NAME first (``queue_order_strategy=priority``)."""


def make_celery(settings: Settings) -> Celery:
    """The Celery app shared by the API (producer) and ``gridplan worker`` (consumer)."""
    app = Celery("gridplan", broker=settings.broker_url, set_as_current=False)
    app.conf.update(
        task_serializer="json",
        accept_content=["json"],
        result_serializer="json",
        task_ignore_result=True,
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_default_queue=QUEUE_NAME,
        broker_transport_options={
            "visibility_timeout": settings.visibility_timeout_s,
            "unacked_restore_interval": max(1, min(10, int(settings.visibility_timeout_s / 5))),
            "unacked_restore_throttle": 1,
            "socket_connect_timeout": 2,
            "socket_timeout": 5,
            "queue_order_strategy": "priority",  # interactive (listed first in --queues) before batch
        },
        broker_connection_retry_on_startup=True,
        broker_connection_timeout=2,
        worker_hijack_root_logger=False,
        worker_send_task_events=False,
        task_send_sent_event=False,
    )
    return app


def send_job(app: Celery, settings: Settings, job_id: str, timeout_s: float, priority: str = "interactive") -> None:
    """One message: the job id, with the deadline rule's time limit (soft: the task fails
    the job ``deadline_exceeded``; hard, a grace later: its process is killed). Batch jobs
    go to their own queue, which workers read only when the first is empty."""
    soft = kill_after_s(timeout_s, settings)
    app.send_task(
        TASK_NAME,
        args=[job_id],
        queue=BATCH_QUEUE_NAME if priority == "batch" else QUEUE_NAME,
        soft_time_limit=soft,
        time_limit=soft + settings.kill_grace_s,
        retry=True,
        retry_policy={"max_retries": 1, "interval_start": 0.2, "interval_step": 0.2},
    )


def worker_argv(settings: Settings, concurrency: int | None = None) -> list[str]:
    """The ``celery worker`` arguments ``gridplan worker`` runs (node name unique per process)."""
    return [
        "worker",
        f"--loglevel={settings.log_level.upper()}",
        f"--concurrency={concurrency or settings.workers}",
        "--pool=prefork",
        f"--queues={QUEUE_NAME},{BATCH_QUEUE_NAME}",
        f"--hostname=gridplan-{os.getpid()}-{uuid.uuid4().hex[:6]}@%h",
        "--without-gossip",
        "--without-mingle",
        "--without-heartbeat",
    ]


# -- worker side -----------------------------------------------------------------------


class WorkerRuntime:
    """What one worker process keeps: an engine and its holder id (made after the
    fork), warm problems, and a thread renewing the lease of the job it runs."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self._engine: Engine | None = None
        self._problems: Any = None
        self._rules: Transitions | None = None
        self._beat: threading.Thread | None = None
        self._lost = threading.Event()
        self._running: str | None = None

    @property
    def engine(self) -> Engine:
        if self._engine is None:
            from ..storage.engine import make_engine

            self._engine = make_engine(
                self.settings.database_url,
                sqlite_synchronous=self.settings.sqlite_synchronous,
                busy_timeout_s=self.settings.db_busy_timeout_s,
            )
        return self._engine

    def forget_engine(self) -> None:
        """In a forked child: drop (without closing) connections inherited from the parent."""
        if self._engine is not None:
            self._engine.dispose(close=False)
            self._engine = None

    @property
    def rules(self) -> Transitions:
        if self._rules is None:
            self._rules = Transitions(self.settings, worker_identity("celery"))
        return self._rules

    @property
    def problems(self) -> Any:
        if self._problems is None:
            from ..runner.problems import ProblemCache

            self._problems = ProblemCache(self.settings.map_cache_size, self.settings.map_cache_mb)
        return self._problems

    def tx(self, fn: Callable[..., Any], *args: Any, **kw: Any) -> Any:
        """``fn(conn, …)`` in one committed transaction."""
        with self.engine.begin() as conn:
            return fn(conn, *args, **kw)

    def _heartbeat(self) -> None:
        every = self.settings.lease_s / 3
        while True:
            time.sleep(every)
            job_id = self._running
            if job_id is None:
                continue
            try:
                if self.tx(self.rules.heartbeat, job_id) == 0 and self._running == job_id:
                    log.warning("lost the lease on job %s (requeued or cancelled elsewhere): stopping it", job_id)
                    self._lost.set()
            except Exception as exc:  # noqa: BLE001 - the database is down: keep trying, the lease may lapse
                log.warning("lease renewal of job %s failed: %r", job_id, exc)

    def _start_heartbeat(self) -> None:
        if self._beat is None or not self._beat.is_alive():
            self._beat = threading.Thread(target=self._heartbeat, name="gridplan-lease", daemon=True)
            self._beat.start()

    def packed_map(self, map_id: str) -> tuple[int, int, bytes] | None:
        found = self.tx(repo.packed_map, map_id)
        if found is None:
            return None
        pm = found[0]
        return pm.width, pm.height, pm.cells

    def _prepare_version(self, map_id: str, packed: tuple[int, int, bytes]) -> None:
        """A map this worker meets for the first time: when it is a version (``PATCH``) of a map this
        worker holds, its mesh is repaired from the parent's, as a pool worker does on the API's hint
        (a Celery worker gets no hint: it does so on the version's first job instead)."""
        found = self.tx(version_of, map_id)
        parent = None if found is None else found[1]
        if parent is not None and self.problems.holds(parent):
            prepare_map(self.problems, map_id, packed, parent)

    def cancel_check(self, job_id: str) -> Callable[[], bool]:
        """True once this worker lost the job: cancelled, finished or taken elsewhere."""
        every = self.settings.cancel_poll_s
        next_poll = time.monotonic() + every
        stopped = False

        def cancelled() -> bool:
            nonlocal next_poll, stopped
            if stopped or self._lost.is_set():
                stopped = True
                return True
            now = time.monotonic()
            if now < next_poll:
                return False
            next_poll = now + every
            try:
                found = self.tx(repo.status_of, job_id)
            except Exception:  # noqa: BLE001 - a database hiccup must not stop the search
                return False
            stopped = found is None or found[0] in TERMINAL or found[1] != self.rules.worker_id
            return stopped

        return cancelled

    def run(self, job_id: str) -> str:
        """Claim, run by its kind, write back; returns what happened (for the worker's log)."""
        self._start_heartbeat()
        rec: JobRecord | None = self.tx(self.rules.claim, job_id)
        if rec is None:
            return "skipped"
        self._lost.clear()
        self._running = job_id
        spec = rec.spec
        try:
            packed = self.packed_map(spec.map_id)  # a few kB; the grid itself stays cached
            if packed is None:
                self.tx(self.rules.fail, job_id, "internal_error", f"map {spec.map_id} is missing")
                return "failed"
            if not self.problems.holds(spec.map_id):
                self._prepare_version(spec.map_id, packed)
            self.problems.add_or_touch(spec.map_id, packed)
            for layer_id in costmap_ids(spec.inputs):  # read once per worker, then kept with the maps
                blob = None if self.problems.holds_costmap(layer_id) else (self.tx(layer_sql.costmap_blob, layer_id) or b"")
                self.problems.add_or_touch_costmap(layer_id, blob, packed[0], packed[1])
            outcome = kinds.run(spec, kinds.RunContext(self.problems, self.cancel_check(job_id)))
        except SoftTimeLimitExceeded:
            self.tx(self.rules.fail, job_id, "deadline_exceeded", overrun_message(spec.timeout_s, self.settings))
            return "failed"
        except LayerGone as exc:
            self.tx(self.rules.fail, job_id, "not_found", str(exc))
            return "failed"
        finally:
            self._running = None
        if self.tx(self.rules.finish, job_id, outcome) is None:
            log.warning("job %s ended %s, but this worker no longer held it (cancelled or requeued)", job_id, outcome.status)
        return outcome.status


class WorkerSweeper:
    """The sweeper of one ``gridplan worker`` (its main process): requeues expired
    leases and re-sends queued jobs that never reached the broker."""

    def __init__(self, app: Celery, settings: Settings) -> None:
        self.app, self.settings = app, settings
        self.runtime = WorkerRuntime(settings)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gridplan-sweeper", daemon=True)
        self._purge = idempotency.PurgeClock(settings.idempotency_purge_s)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()

    def _run(self) -> None:
        while not self._stop.wait(self.settings.sweep_interval_s):
            try:
                s = self.runtime.tx(self.runtime.rules.sweep)
            except Exception as exc:  # noqa: BLE001 - try again next round
                log.warning("sweep failed: %r", exc)
                continue
            if s.requeued or s.given_up:
                log.warning("sweeper: %d expired lease(s) requeued, %d given up", len(s.requeued), len(s.given_up))
            sent, failed = [], []
            for rec in s.dispatch:
                try:
                    send_job(self.app, self.settings, rec.id, rec.timeout_s, rec.priority)
                    sent.append(rec.id)
                except Exception:  # noqa: BLE001 - the broker is down: let any sweeper hand it over later
                    failed.append(rec.id)
            try:
                if sent:
                    self.runtime.tx(self.runtime.rules.sent, sent)
                if failed:
                    self.runtime.tx(self.runtime.rules.unhold, failed)
            except Exception as exc:  # noqa: BLE001 - their leases lapse and another sweeper takes them
                log.warning("sweeper: could not record %d hand-over(s): %r", len(sent) + len(failed), exc)
            if self._purge.due():
                try:
                    self.runtime.tx(idempotency.purge)
                except Exception as exc:  # noqa: BLE001 - housekeeping: next time
                    log.warning("idempotency purge failed: %r", exc)


def worker_app(settings: Settings) -> Celery:
    """The Celery app with the planning task registered (what ``gridplan worker`` runs)."""
    app = make_celery(settings)
    runtime = WorkerRuntime(settings)
    sweeper = WorkerSweeper(app, settings)

    @app.task(name=TASK_NAME, bind=True, acks_late=True, reject_on_worker_lost=True)
    def run_job(self: Any, job_id: str) -> str:
        return runtime.run(job_id)

    @worker_process_init.connect(weak=False)
    def _warm(**_: Any) -> None:
        sweeper.runtime.forget_engine()  # the parent's connections are not this child's
        if settings.warmup:
            from ..runner.process import warm_up

            warm_up()

    @worker_ready.connect(weak=False)
    def _sweep(**_: Any) -> None:
        sweeper.start()

    @worker_shutdown.connect(weak=False)
    def _unsweep(**_: Any) -> None:
        sweeper.stop()

    return app


# -- API side --------------------------------------------------------------------------


class CeleryQueue(QueueBackend):
    """Producer side: ids go to the broker from a sender thread (an unreachable broker
    never blocks the event loop); outcomes are learnt by polling the waited-on rows."""

    name: ClassVar[str] = "celery"
    poll_s = 0.05

    def __init__(self, settings: Settings) -> None:
        super().__init__(settings)
        self.app = make_celery(settings)
        self._queued = 0
        self._broker_ok = False
        self._stopping = False
        self._task: asyncio.Task[None] | None = None
        self._outbox: queue.SimpleQueue[tuple[str, float, str] | None] = queue.SimpleQueue()
        self._held: FairQueue[JobRecord] = FairQueue()
        """Accepted jobs not sent yet, in fair order."""
        self._flying: dict[str, set[str]] = {lane: set() for lane in LANES}
        """Per priority: jobs sent to the broker and not seen finished."""
        self._records: dict[str, JobRecord] = {}
        """Every job held or in flight here (to hold it again if its send fails)."""
        self.in_flight_limit = settings.celery_in_flight_limit
        self._sender = threading.Thread(target=self._send_loop, name="gridplan-broker-sender", daemon=True)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._events: Events | None = None

    @property
    def events(self) -> Events:
        assert self._events is not None, "the backend is not started"
        return self._events

    async def start(self, events: Events) -> None:
        self._loop = asyncio.get_running_loop()
        self._events = events
        self._broker_ok = await asyncio.to_thread(self._ping_broker)
        self._queued = await events.count_queued()
        self._sender.start()
        self._task = asyncio.create_task(self._watch())

    async def stop(self) -> None:
        self._stopping = True
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except asyncio.CancelledError:
                pass
        self._outbox.put(None)
        await asyncio.to_thread(self._sender.join, 5)
        self.app.close()

    def submit(self, job: Handover) -> None:
        """Hold the job until it is stored (a worker reads it from the database), then send
        it in fair order."""
        if job.committed is not None and not job.committed.done():

            def stored(f: asyncio.Future[Any]) -> None:
                if not f.cancelled() and f.exception() is None:
                    self._hold(job.rec)

            job.committed.add_done_callback(stored)
            return
        self._hold(job.rec)

    def _hold(self, rec: JobRecord) -> None:
        if self._stopping:
            return
        self._queued += 1
        lane = "batch" if rec.priority == "batch" else "interactive"
        self._records[rec.id] = rec
        if rec.id in self._flying[lane]:  # sent before and handed over again (taken over): send it now
            self._outbox.put((rec.id, rec.timeout_s, lane))
            return
        self._held.push(rec.id, rec, owner=rec.owner, priority=lane)
        self._refill()

    def cancel(self, job_id: str) -> None:
        """A held job is dropped; a sent one is left to its worker (the row says
        cancelled: it skips or stops it)."""
        self._held.remove(job_id)
        self._landed(job_id)
        self._refill()

    def status(self) -> QueueStatus:
        details = {
            "backend": self.name,
            "ready": self._broker_ok and not self._stopping,
            "broker": self._broker_ok,
            "queued": self._queued,
            "held": len(self._held),
            "in_flight": {lane: len(f) for lane, f in self._flying.items()},
            "in_flight_limit": self.in_flight_limit,
            # workers run elsewhere; the API cannot count them
            "size": 0,
            "ready_workers": 0,
            "busy": None,
            "workers": [],
        }
        return QueueStatus(bool(details["ready"]), self._queued, None, details)

    def _refill(self) -> None:
        """Send held jobs while a priority has room in flight (and the broker answers:
        while it does not, they stay held here rather than fail one by one)."""
        if not self._broker_ok:
            return
        for lane in LANES:
            flying = self._flying[lane]
            while len(flying) < self.in_flight_limit:
                got = self._held.pop(lane)
                if got is None:
                    break
                job_id, rec = got
                flying.add(job_id)
                self._outbox.put((job_id, rec.timeout_s, lane))

    def _landed(self, job_id: str) -> None:
        for flying in self._flying.values():
            flying.discard(job_id)
        self._records.pop(job_id, None)

    def _send_loop(self) -> None:
        while True:
            item = self._outbox.get()
            if item is None:
                return
            job_id, timeout_s, priority = item
            ok = False
            if self._broker_ok:  # known down: do not wait on connect timeouts
                try:
                    send_job(self.app, self.settings, job_id, timeout_s, priority)
                    ok = True
                except Exception as exc:  # noqa: BLE001 - the broker is down: hold it until it is back
                    log.error("could not enqueue job %s (%r): it is sent once the broker is back", job_id, exc)
                    self._broker_ok = False
            assert self._loop is not None
            try:
                self._loop.call_soon_threadsafe(self._after_send, job_id, ok)
            except RuntimeError:  # loop closed
                return

    def _after_send(self, job_id: str, ok: bool) -> None:
        if ok:
            self.events.sent([job_id])
            return
        rec = self._records.get(job_id)
        for flying in self._flying.values():
            flying.discard(job_id)
        if rec is not None and not self._stopping:  # still held by this process: first in line again
            self._held.push(job_id, rec, owner=rec.owner, priority=rec.priority, front=True)
            self.events.unsent([job_id])

    # -- helpers -------------------------------------------------------------------------

    def _ping_broker(self) -> bool:
        try:
            with self.app.connection_for_write() as conn:
                conn.ensure_connection(max_retries=1, timeout=2)
            return True
        except Exception:  # noqa: BLE001 - any failure means "not ready"
            return False

    async def _watch(self) -> None:
        """Report finished jobs from the database; refresh the queue depth and broker health."""
        last_health = time.monotonic()
        while not self._stopping:
            try:
                ids = self.events.waiting()
                for i in range(0, len(ids), 500):
                    done = await self.events.finished_of(ids[i : i + 500])
                    for rec in done:
                        self._held.remove(rec.id)
                        self._landed(rec.id)
                    if done:
                        self.events.ended(done)
                        self._refill()
                if time.monotonic() - last_health > 2.0:
                    last_health = time.monotonic()
                    self._queued = await self.events.count_queued()
                    self._broker_ok = await asyncio.to_thread(self._ping_broker)
                    self._refill()  # the broker may be back
            except asyncio.CancelledError:
                raise
            except Exception:
                log.exception("celery watcher")
            await asyncio.sleep(self.poll_s)
