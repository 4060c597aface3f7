"""What every queue backend does the same way: waiting, cancelling, recovery.

The database is the source of truth. A backend only moves job ids (and, locally, map
cells) to workers and reports outcomes; the rules for when a job is finished, cancelled
or given up live here, so a second backend keeps the same guarantees.
"""

from __future__ import annotations

import abc
import asyncio
import logging
from collections.abc import Callable
from typing import Any, Self

from ..errors import QueueFull
from ..jobs import failure_fields, outcome_fields
from ..jobspec import JobSpec, Outcome
from ..maps import PackedMap
from ..models import ACTIVE, utcnow
from ..settings import Settings
from ..store import Store

__all__ = ["JobQueue", "Reservation"]

log = logging.getLogger("gridplan.queue")


class Reservation:
    """One place in the bounded queue, held while the job row is being written."""

    def __init__(self, owner: JobQueue) -> None:
        self._owner: JobQueue | None = owner
        owner._reserved += 1

    def release(self) -> None:
        if self._owner is not None:
            self._owner._reserved -= 1
            self._owner = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


class JobQueue(abc.ABC):
    """A backend: ``submit`` accepted jobs, report outcomes through :meth:`_finish`."""

    name = "abstract"

    def __init__(
        self,
        settings: Settings,
        store: Store,
        find_map: Callable[[str], PackedMap | None],
    ) -> None:
        self.settings = settings
        self.store = store
        self.find_map = find_map
        self._reserved = 0
        self._waiters: dict[str, asyncio.Future[dict[str, Any]]] = {}
        self._rows: dict[str, dict[str, Any]] = {}
        """The last known row of each active job submitted here (spares a read at finish)."""

    # -- backend-specific ----------------------------------------------------------------

    @abc.abstractmethod
    async def start(self) -> None: ...

    @abc.abstractmethod
    async def stop(self) -> None: ...

    @abc.abstractmethod
    def depth(self) -> int:
        """Jobs accepted but not yet handed to a worker."""

    @abc.abstractmethod
    def _enqueue(self, spec: JobSpec, packed: PackedMap) -> None:
        """Hand an accepted (already stored) job to the workers."""

    @abc.abstractmethod
    def _stop_job(self, job_id: str) -> None:
        """Make sure a cancelled job stops: drop it if waiting, stop it if running."""

    @abc.abstractmethod
    def health(self) -> dict[str, Any]:
        """``{"ready": bool, ...}`` for /readyz."""

    # -- shared behaviour ----------------------------------------------------------------

    def reserve(self) -> Reservation:
        """A place in the queue, or ``queue_full`` (503 with Retry-After)."""
        if self.depth() + self._reserved >= self.settings.queue_limit:
            raise QueueFull(
                f"the job queue is full ({self.settings.queue_limit} jobs waiting); retry later",
                retry_after_s=self.settings.retry_after_s,
            )
        return Reservation(self)

    def submit(
        self,
        spec: JobSpec,
        packed: PackedMap,
        reservation: Reservation | None = None,
        row: dict[str, Any] | None = None,
    ) -> None:
        """Queue a stored job (``row`` is its stored row, if at hand); waiters are
        registered before any outcome can arrive."""
        loop = asyncio.get_running_loop()
        self._waiters.setdefault(spec.job_id, loop.create_future())
        if row is not None:
            self._rows[spec.job_id] = row
        try:
            self._enqueue(spec, packed)
        finally:
            if reservation is not None:
                reservation.release()

    async def wait(self, job_id: str, timeout: float) -> dict[str, Any] | None:
        """The finished row within ``timeout`` seconds, else None (the job goes on)."""
        fut = self._waiters.get(job_id)
        if fut is None:
            return None
        try:
            return await asyncio.wait_for(asyncio.shield(fut), timeout)
        except TimeoutError:
            return None

    async def cancel(self, job_id: str) -> tuple[bool, dict[str, Any] | None]:
        """Cancel a queued or running job: the row says ``cancelled`` at once (durable),
        then the backend stops the work. Returns (cancelled now, row or None)."""
        changed, row = await self.store.cancel(job_id, utcnow())
        if changed:
            self._stop_job(job_id)
            self._completed(job_id, row)
        return changed, row

    async def recover(self) -> int:
        """Run again the jobs a previous process left queued or running (oldest first).

        A job already tried ``max_attempts`` times fails as ``interrupted`` instead, so
        a job that kills its server cannot do so forever.
        """
        rows = await asyncio.to_thread(self.store.active_jobs)
        n = 0
        for row in rows:
            if row["attempts"] >= self.settings.max_attempts:
                await self._fail(
                    row["id"],
                    "interrupted",
                    f"the job was interrupted {row['attempts']} times (server restarts); giving up",
                )
                continue
            packed = await asyncio.to_thread(self.find_map, row["map_id"])
            if packed is None:
                await self._fail(
                    row["id"],
                    "internal_error",
                    f"the job's map {row['map_id']} is missing from the database",
                )
                continue
            self.submit(JobSpec.from_row(row), packed, row=row)
            n += 1
        if rows:
            log.info("recovery: %d job(s) queued again, %d given up", n, len(rows) - n)
        return n

    async def _finish(self, job_id: str, outcome: Outcome) -> None:
        try:
            row = await self.store.finish(job_id, outcome_fields(outcome, utcnow()), self._rows.get(job_id))
        except Exception:
            log.exception(
                "could not store the outcome of job %s (it stays active and is recovered at restart)",
                job_id,
            )
            return
        self._completed(job_id, row)

    async def _fail(self, job_id: str, code: str, message: str) -> None:
        try:
            row = await self.store.finish(job_id, failure_fields(code, message, utcnow()), self._rows.get(job_id))
        except Exception:
            log.exception("could not mark job %s failed", job_id)
            return
        self._completed(job_id, row)

    def _started(self, job_id: str, started_at: Any) -> None:
        """Keep the known row in step with ``Store.mark_running``."""
        row = self._rows.get(job_id)
        if row is not None:
            self._rows[job_id] = {
                **row,
                "status": "running",
                "started_at": started_at,
                "attempts": row["attempts"] + 1,
            }

    def _completed(self, job_id: str, row: dict[str, Any] | None) -> None:
        if row is None or row["status"] in ACTIVE:
            return
        self._rows.pop(job_id, None)
        fut = self._waiters.pop(job_id, None)
        if fut is not None and not fut.done():
            fut.set_result(row)
