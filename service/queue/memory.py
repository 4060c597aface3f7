"""The ``memory`` backend: jobs run in threads of the API process itself.

No child processes and no broker, so the whole service runs in one process: the
in-process test layer (``httpx.ASGITransport`` on ``create_app(settings)``) uses it, and
so may a tiny deployment. What it cannot do that the pool can: kill a planner that
ignores its deadline or cancel (a thread cannot be killed), so by the deadline rule of
:mod:`.base` such a job fails ``deadline_exceeded`` and its late result is dropped; and
survive its own crash with jobs in flight other than by the next start's recovery.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from dataclasses import dataclass, field
from typing import Any, ClassVar

from ..jobs import kinds
from ..jobs.records import JobRecord
from ..jobs.spec import Outcome
from ..maps.packing import PackedMap
from ..runner.problems import ProblemCache
from ..settings import Settings
from .base import Events, Handover, QueueBackend, QueueStatus, kill_after_s, overrun_message
from .fair import FairQueue

__all__ = ["MemoryQueue"]

log = logging.getLogger("gridplan.pool")


@dataclass
class _Slot:
    """One worker thread's current job."""

    rec: JobRecord
    stop: threading.Event = field(default_factory=threading.Event)
    timer: asyncio.TimerHandle | None = None
    done: bool = False


class MemoryQueue(QueueBackend):
    name: ClassVar[str] = "memory"
    memory_jobs: ClassVar[bool] = True

    def __init__(self, settings: Settings) -> None:
        super().__init__(settings)
        self._pending: FairQueue[tuple[JobRecord, PackedMap | None]] = FairQueue()
        self._running: dict[str, _Slot] = {}
        self._local = threading.local()  # one problem cache per thread: the caches are not thread-safe
        self._events: Events | None = None
        self._stopping = False
        self._tasks: set[asyncio.Task[Any]] = set()

    @property
    def events(self) -> Events:
        assert self._events is not None, "the backend is not started"
        return self._events

    async def start(self, events: Events) -> None:
        self._events = events
        for job in await events.recover_all():  # this process owns its database, like the pool
            self.submit(job)

    async def stop(self) -> None:
        self._stopping = True
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.settings.stop_grace_s
        while self._running and loop.time() < deadline:
            await asyncio.sleep(0.02)
        for slot in self._running.values():
            slot.stop.set()
        if self._tasks:
            await asyncio.wait(list(self._tasks), timeout=max(1.0, deadline - loop.time()))

    def submit(self, job: Handover) -> None:
        self._pending.push(job.rec.id, (job.rec, job.packed), owner=job.rec.owner, priority=job.rec.priority)
        self._dispatch()

    def cancel(self, job_id: str) -> None:
        if self._pending.remove(job_id) is not None:
            return
        slot = self._running.get(job_id)
        if slot is not None:
            slot.stop.set()

    def status(self) -> QueueStatus:
        details = {
            "backend": self.name,
            "ready": not self._stopping,
            "size": self.settings.workers,
            "alive": self.settings.workers,
            "ready_workers": self.settings.workers,
            "busy": len(self._running),
            "queued": len(self._pending),
            "workers": [{"pid": None, "ready": True, "job_id": job_id} for job_id in self._running]
            + [{"pid": None, "ready": True, "job_id": None}] * max(0, self.settings.workers - len(self._running)),
        }
        by_priority = {lane: self._pending.count(lane) for lane in ("interactive", "batch")}
        return QueueStatus(not self._stopping, len(self._pending), by_priority, details)

    # -- running ---------------------------------------------------------------------

    def _dispatch(self) -> None:
        while not self._stopping and self._pending and len(self._running) < self.settings.workers:
            got = self._pending.pop()
            assert got is not None
            _, (rec, packed) = got
            slot = _Slot(rec)
            self._running[rec.id] = slot
            self.events.started(rec.id)
            loop = asyncio.get_running_loop()
            slot.timer = loop.call_later(kill_after_s(rec.timeout_s, self.settings), self._overrun, slot)
            self._spawn(self._run(slot, packed))

    async def _run(self, slot: _Slot, packed: PackedMap | None) -> None:
        rec = slot.rec
        try:
            if packed is None:
                packed = await asyncio.to_thread(self.events.find_map, rec.map_id)
            if packed is None:
                outcome = Outcome.failure("internal_error", f"the job's map {rec.map_id} is missing")
            else:
                outcome = await asyncio.to_thread(self._compute, rec, packed, slot.stop)
        finally:
            if slot.timer is not None:
                slot.timer.cancel()
            self._running.pop(rec.id, None)
            self._dispatch()
        if not slot.done:  # not overrun
            slot.done = True
            await self.events.finished(rec.id, outcome)

    def _compute(self, rec: JobRecord, packed: PackedMap, stop: threading.Event) -> Outcome:
        problems: ProblemCache | None = getattr(self._local, "problems", None)
        if problems is None:
            problems = self._local.problems = ProblemCache(self.settings.map_cache_size, self.settings.map_cache_mb)
        problems.add_or_touch(packed.id, (packed.width, packed.height, packed.cells))
        return kinds.run(rec.spec, kinds.RunContext(problems, stop.is_set))

    def _overrun(self, slot: _Slot) -> None:
        """The deadline rule: a thread cannot be killed, so its job fails now and its late result is dropped."""
        if slot.done:
            return
        slot.done = True
        slot.stop.set()
        log.warning("job %s did not stop in time: failing it, its late result will be dropped", slot.rec.id)
        self._spawn(self.events.failed(slot.rec.id, "deadline_exceeded", overrun_message(slot.rec.timeout_s, self.settings)))

    def _spawn(self, coro: Any) -> None:
        task = asyncio.ensure_future(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
