"""The queue seam: what a backend must do, and what it may ask of the job service.

A backend moves accepted jobs to workers and tells :class:`Events` what its workers did;
that is all. The database is the source of truth and the job service
(:class:`~service.jobs.dispatch.Dispatcher`) owns everything else: reservations, waiters,
leases and the sweeper, cancels in the database, retries and their limits. A new backend
implements the five members of :class:`QueueBackend` in its own module and is named once
in :data:`service.queue.BACKENDS`.

The contract, in the order things happen:

1. ``start(events)``: start workers; take back the jobs it should own (a backend whose
   process owns its database, as the local pool does, asks ``events.recover_all()``).
   Jobs may arrive before the workers are ready: keep them until then.
2. ``submit(job)``: an accepted job, already held by this process in the database (or
   being committed: ``job.committed`` resolves when it is stored; a backend whose workers
   read jobs from the database must wait for it, one whose workers get the job from
   memory may start at once: outcomes are written after the accept). The backend picks
   the order (:class:`~service.queue.fair.FairQueue` is the service's: interactive first,
   keys in turn).
3. While it runs: ``events.started(id)`` when a worker of this process starts it, then
   exactly one of ``events.finished(id, outcome)``, ``events.failed(id, code, message)``
   (the deadline rule below, a missing map) or ``events.lost(id, why)`` (its worker died:
   the returned record, if any, is to be run again, first in line). A backend whose
   workers write their own outcomes (Celery) reports ``events.ended(records)`` instead
   for the jobs this process waits on (``events.waiting()``), and ``events.sent(ids)``
   when their messages leave for a broker (``events.unsent(ids)`` if they never arrived).
4. ``cancel(id)``: the job is cancelled in the database already; drop it if waiting,
   stop it if running (no event is expected for it any more).
5. ``status()``: cheap, called per request: its depth (jobs not handed to a worker yet),
   readiness and the details ``/readyz`` shows.
6. ``stop()``: hand out no more jobs; let running ones end within ``stop_grace_s``.

**One deadline rule** for every backend: a job's planner stops itself at its timeout; a
worker still busy :func:`kill_after_s` after the job started is stopped (killed, or its
late result dropped) and the job fails ``deadline_exceeded`` with :func:`overrun_message`.
"""

from __future__ import annotations

import abc
import asyncio
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol

from ..jobs.records import JobRecord
from ..jobs.spec import Outcome
from ..maps.packing import PackedMap
from ..settings import Settings

__all__ = ["Events", "Handover", "QueueBackend", "QueueStatus", "kill_after_s", "overrun_message"]


def kill_after_s(timeout_s: float, settings: Settings) -> float:
    """Seconds after a job starts at which a worker that did not stop is stopped."""
    return timeout_s + settings.kill_grace_s


def overrun_message(timeout_s: float, settings: Settings) -> str:
    return f"the planner did not stop within {settings.kill_grace_s} s of its {timeout_s} s deadline"


@dataclass(frozen=True)
class Handover:
    """An accepted job for a backend: its record, its map, and its accept's commit."""

    rec: JobRecord
    packed: PackedMap | None
    """The map (the local pool ships its cells to a worker once; Celery workers read it from the database)."""
    committed: asyncio.Future[Any] | None = None
    """Resolves once the job is stored (None: stored already); fails if it never will be."""


@dataclass(frozen=True)
class QueueStatus:
    ready: bool
    depth: int
    """Jobs submitted here and not handed to a worker yet (the queue limit counts them)."""
    by_priority: dict[str, int] | None = None
    """``depth`` per priority when this process knows every waiting job (None: a shared queue)."""
    details: dict[str, Any] = field(default_factory=dict)
    """What ``/readyz`` shows under ``pool``."""


class Events(Protocol):
    """What a backend may ask of the job service (see the module docstring for when)."""

    settings: Settings

    def find_map(self, map_id: str) -> PackedMap | None:
        """A stored map (blocking: call it on a thread)."""

    def started(self, job_id: str) -> None: ...

    async def finished(self, job_id: str, outcome: Outcome) -> None: ...

    async def failed(self, job_id: str, code: str, message: str) -> None: ...

    async def lost(self, job_id: str, why: str) -> JobRecord | None: ...

    def ended(self, recs: Sequence[JobRecord]) -> None: ...

    def waiting(self) -> list[str]: ...

    def sent(self, job_ids: Sequence[str]) -> None: ...

    def unsent(self, job_ids: Sequence[str]) -> None: ...

    async def recover_all(self) -> list[Handover]: ...

    async def count_queued(self) -> int: ...

    async def finished_of(self, job_ids: Sequence[str]) -> list[JobRecord]: ...


class QueueBackend(abc.ABC):
    """A backend: moves accepted jobs to workers, reports what they did through :class:`Events`."""

    name: ClassVar[str] = "abstract"
    memory_jobs: ClassVar[bool] = False
    """Its workers take jobs from memory and report every outcome through :class:`Events` (never
    read or write the database): a job may then be handed over before its row is written at all,
    and its row written once, finished (:meth:`~service.jobs.dispatch.Dispatcher.hand_over_deferred`)."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.costmap_blob: Callable[[str], bytes | None] | None = None
        """A costmap layer's stored values by layer id (None once deleted), for a backend whose
        workers get them from the parent (set by the app; Celery workers read the database)."""

    @abc.abstractmethod
    async def start(self, events: Events) -> None: ...

    @abc.abstractmethod
    async def stop(self) -> None: ...

    @abc.abstractmethod
    def submit(self, job: Handover) -> None: ...

    @abc.abstractmethod
    def cancel(self, job_id: str) -> None: ...

    @abc.abstractmethod
    def status(self) -> QueueStatus: ...

    def prepare(
        self, packed: PackedMap, parent: str | None = None, cells: tuple[int, int, int, int] | None = None
    ) -> asyncio.Future[None] | None:
        """Ask an idle worker to prepare a map before its first job (a version just made by PATCH
        from ``parent``, differing from it in the box ``cells`` = ``(x0, y0, x1, y1)``): a hint, never an error. A future resolved once it is prepared, or None
        when nothing was sent; the default sends nothing (Celery workers, the in-process backend)."""
        return None
