"""The ``celery`` backend: the API stores a job and enqueues its id; ``gridplan worker``
processes on any machine load it from the database, plan, and write the outcome back.

Why these Celery settings: JSON only (a message is a job id, never a pickle); late
acknowledgement with ``task_reject_on_worker_lost`` and a prefetch of one, so a job
held by a worker that dies (even SIGKILL of the whole worker) goes back to the broker;
a visibility timeout of minutes, not Redis' default hour, so that redelivery is prompt.
Redelivery may run a job twice: the claim refuses a finished job and every result write
is conditional on the job still being active (:func:`finish_fields` through
``status IN (queued, running)``), so a redelivered job never writes twice or regresses.

Cancel is a database write (the base class); a running job sees it through its
``Termination.cancel`` check, which polls its row every ``cancel_poll_s``.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable, Mapping
from typing import Any

from celery import Celery
from celery.signals import worker_process_init
from sqlalchemy import Engine, or_, select, update

from ..jobs import failure_fields, outcome_fields
from ..jobspec import JobSpec, Outcome
from ..maps import PackedMap
from ..models import ACTIVE, TERMINAL, JobRow, JobStatus, MapRow, utcnow
from ..settings import Settings
from .base import JobQueue

__all__ = ["TASK_NAME", "CeleryQueue", "WorkerRuntime", "make_celery", "worker_app", "worker_argv"]

log = logging.getLogger("gridplan.celery")

TASK_NAME = "gridplan.run_job"
QUEUE_NAME = "gridplan"
JOBS = JobRow.__table__
MAPS = MapRow.__table__
_ACTIVE = or_(JOBS.c.status == JobStatus.QUEUED, JOBS.c.status == JobStatus.RUNNING)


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
            # sweep for abandoned messages every few seconds (the default is ~100 s)
            "unacked_restore_interval": max(1, min(10, int(settings.visibility_timeout_s / 5))),
            "unacked_restore_throttle": 1,
        },
        broker_connection_retry_on_startup=True,
        worker_hijack_root_logger=False,
        worker_send_task_events=False,
        task_send_sent_event=False,
    )
    return app


def worker_argv(settings: Settings, concurrency: int | None = None) -> list[str]:
    """The ``celery worker`` arguments ``gridplan worker`` runs."""
    return [
        "worker",
        f"--loglevel={settings.log_level.upper()}",
        f"--concurrency={concurrency or settings.workers}",
        "--pool=prefork",
        f"--queues={QUEUE_NAME}",
        "--without-gossip",
        "--without-mingle",
        "--without-heartbeat",
    ]


# -- worker side -----------------------------------------------------------------------


class WorkerRuntime:
    """What one worker process keeps: an engine (made after the fork) and warm problems."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self._engine: Engine | None = None
        self._problems: Any = None

    @property
    def engine(self) -> Engine:
        if self._engine is None:
            from ..db import make_engine

            self._engine = make_engine(self.settings.database_url, sqlite_synchronous=self.settings.sqlite_synchronous)
        return self._engine

    @property
    def problems(self) -> Any:
        if self._problems is None:
            from ..worker import ProblemCache

            self._problems = ProblemCache(self.settings.map_cache_size, self.settings.map_cache_mb)
        return self._problems

    def claim(self, job_id: str) -> dict[str, Any] | None:
        """Mark the job running and return its row, or None when it must not run
        (unknown, finished, cancelled, or given up after ``max_attempts``)."""
        with self.engine.begin() as conn:
            row = conn.execute(select(JOBS).where(JOBS.c.id == job_id).with_for_update()).mappings().first()
            if row is None or row["status"] not in ACTIVE:
                return None
            if row["attempts"] >= self.settings.max_attempts:
                conn.execute(
                    update(JOBS)
                    .where(JOBS.c.id == job_id, _ACTIVE)
                    .values(
                        **failure_fields(
                            "interrupted",
                            f"the job was interrupted {row['attempts']} times (workers lost); giving up",
                            utcnow(),
                        )
                    )
                )
                return None
            started = utcnow()
            conn.execute(
                update(JOBS)
                .where(JOBS.c.id == job_id)
                .values(status=JobStatus.RUNNING, started_at=started, attempts=JOBS.c.attempts + 1)
            )
            return {**row, "status": JobStatus.RUNNING, "started_at": started}

    def finish(self, job_id: str, fields: Mapping[str, Any]) -> bool:
        """Write a terminal state unless the job already has one (idempotent)."""
        with self.engine.begin() as conn:
            res = conn.execute(update(JOBS).where(JOBS.c.id == job_id, _ACTIVE).values(**fields))
            return bool(res.rowcount)

    def packed_map(self, map_id: str) -> tuple[int, int, bytes] | None:
        with self.engine.connect() as conn:
            row = conn.execute(select(MAPS.c.width, MAPS.c.height, MAPS.c.cells).where(MAPS.c.id == map_id)).first()
        return None if row is None else (row[0], row[1], bytes(row[2]))

    def cancel_check(self, job_id: str) -> Callable[[], bool]:
        """True once the job's row is no longer active (cancelled, or finished elsewhere)."""
        every = self.settings.cancel_poll_s
        next_poll = time.monotonic() + every
        stopped = False

        def cancelled() -> bool:
            nonlocal next_poll, stopped
            if stopped:
                return True
            now = time.monotonic()
            if now < next_poll:
                return False
            next_poll = now + every
            try:
                with self.engine.connect() as conn:
                    status = conn.execute(select(JOBS.c.status).where(JOBS.c.id == job_id)).scalar()
            except Exception:  # noqa: BLE001 - a database hiccup must not stop the search
                return False
            stopped = status in TERMINAL
            return stopped

        return cancelled

    def run(self, job_id: str) -> str:
        """Claim, plan, write back; returns what happened (for the worker's log)."""
        from ..worker import run_spec

        row = self.claim(job_id)
        if row is None:
            return "skipped"
        spec = JobSpec.from_row(row)
        try:
            packed = self.packed_map(spec.map_id)  # a few kB; the grid itself stays cached
            if packed is None:
                self.finish(job_id, failure_fields("internal_error", f"map {spec.map_id} is missing", utcnow()))
                return "failed"
            self.problems.add_or_touch(spec.map_id, packed)
            outcome = run_spec(spec, self.problems, cancel=self.cancel_check(job_id))
        except Exception as exc:
            log.exception("job %s failed", job_id)
            outcome = Outcome("failed", None, "internal_error", f"{type(exc).__name__}: {exc}")
        if not self.finish(job_id, outcome_fields(outcome, utcnow())):
            log.warning(
                "job %s ended %s, but its row was already final (cancelled or redelivered)", job_id, outcome.status
            )
        return outcome.status


def worker_app(settings: Settings) -> Celery:
    """The Celery app with the planning task registered (what ``gridplan worker`` runs)."""
    app = make_celery(settings)
    runtime = WorkerRuntime(settings)

    @app.task(name=TASK_NAME, bind=True, acks_late=True, reject_on_worker_lost=True)
    def run_job(self: Any, job_id: str) -> str:
        return runtime.run(job_id)

    @worker_process_init.connect(weak=False)
    def _warm(**_: Any) -> None:
        if settings.warmup:
            from ..worker import warm_up

            warm_up()

    return app


# -- API side --------------------------------------------------------------------------


class CeleryQueue(JobQueue):
    """Producer side: enqueue ids, learn outcomes by polling the rows that are waited on."""

    name = "celery"
    poll_s = 0.05

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.app = make_celery(self.settings)
        self._queued = 0
        self._broker_ok = False
        self._stopping = False
        self._task: asyncio.Task[None] | None = None

    async def start(self) -> None:
        self._broker_ok = await asyncio.to_thread(self._ping_broker)
        self._queued = await asyncio.to_thread(self._count_queued)
        self._task = asyncio.create_task(self._watch())

    async def stop(self) -> None:
        self._stopping = True
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except asyncio.CancelledError:
                pass
        self.app.close()

    def depth(self) -> int:
        return self._queued

    def _enqueue(self, spec: JobSpec, packed: PackedMap) -> None:
        self._queued += 1
        try:
            self.app.send_task(TASK_NAME, args=[spec.job_id], queue=QUEUE_NAME)
        except Exception:
            log.exception("could not enqueue job %s (it stays queued in the database)", spec.job_id)

    def _stop_job(self, job_id: str) -> None:
        """Nothing to do here: the row says cancelled; a worker skips or stops it."""

    async def recover(self) -> int:
        """Enqueue again the jobs stuck ``queued`` (a ``running`` job is redelivered by
        the broker when its worker is lost; the claim gives up after ``max_attempts``)."""
        rows = await asyncio.to_thread(self.store.active_jobs)
        n = 0
        for row in rows:
            if row["status"] == JobStatus.QUEUED:
                self.submit(JobSpec.from_row(row), None, row=row)  # type: ignore[arg-type]
                n += 1
        if n:
            log.info("recovery: %d queued job(s) enqueued again", n)
        return n

    def health(self) -> dict[str, Any]:
        return {
            "backend": self.name,
            "ready": self._broker_ok and not self._stopping,
            "broker": self._broker_ok,
            "queued": self._queued,
            # workers run elsewhere; the API cannot count them
            "size": 0,
            "ready_workers": 0,
            "busy": None,
            "workers": [],
        }

    # -- helpers -------------------------------------------------------------------------

    def _ping_broker(self) -> bool:
        try:
            with self.app.connection_for_write() as conn:
                conn.ensure_connection(max_retries=1, timeout=2)
            return True
        except Exception:  # noqa: BLE001 - any failure means "not ready"
            return False

    def _count_queued(self) -> int:
        from sqlalchemy import func

        with self.store.engine.connect() as conn:
            return int(
                conn.execute(
                    select(func.count()).select_from(JOBS).where(JOBS.c.status == JobStatus.QUEUED)
                ).scalar_one()
            )

    def _finished_rows(self, ids: list[str]) -> list[dict[str, Any]]:
        with self.store.engine.connect() as conn:
            rows = conn.execute(select(JOBS).where(JOBS.c.id.in_(ids), ~_ACTIVE)).mappings().all()
        return [dict(r) for r in rows]

    async def _watch(self) -> None:
        """Resolve waiters from the database; refresh the queue depth and broker health."""
        last_health = time.monotonic()
        while not self._stopping:
            try:
                ids = list(self._waiters)
                if ids:
                    for i in range(0, len(ids), 500):
                        for row in await asyncio.to_thread(self._finished_rows, ids[i : i + 500]):
                            self._completed(row["id"], row)
                if time.monotonic() - last_health > 2.0:
                    last_health = time.monotonic()
                    self._queued = await asyncio.to_thread(self._count_queued)
                    self._broker_ok = await asyncio.to_thread(self._ping_broker)
            except asyncio.CancelledError:
                raise
            except Exception:
                log.exception("celery watcher")
            await asyncio.sleep(self.poll_s)
