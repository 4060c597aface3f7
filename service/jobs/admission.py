"""The one way in: validated jobs become stored, queued jobs handed to a worker.

Every route that makes jobs (``POST /plan`` and the other kinds, a ``/scen`` batch, an
experiment's runs) builds a :class:`Batch` and makes one call, :meth:`Admission.submit`,
which owns the whole sequence: reserve places in the queue, store the jobs in one
transaction with their map (if new), their idempotency key and the rows they belong to,
hand them to the queue, and remember that the map is stored. All of a batch or nothing.

A request that waits for its one job (``settle_s``) on a backend whose workers take jobs
from memory hands the job over first and stores it once: finished, when it ends within
:data:`~service.jobs.dispatch.DEFER_S` (one write and one commit for the whole job instead
of two), else queued then (see :meth:`Dispatcher.hand_over_deferred`). The answer still
leaves only after the job is stored.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from sqlalchemy import Connection

from ..guards.idempotency import IdemKey
from ..maps.catalog import Catalog
from ..maps.packing import PackedMap
from ..settings import Settings
from ..storage.models import utcnow
from .dispatch import DEFER_S, Dispatcher
from .records import JobRecord, Priority
from .service import JobService
from .transitions import Accepted

__all__ = ["Admission", "Batch"]


@dataclass(frozen=True)
class Batch:
    """Jobs to admit together, on one map."""

    records: Sequence[JobRecord]
    packed: PackedMap
    owner: str | None = None
    priority: Priority = "interactive"
    idem: IdemKey | None = None
    ref: str | None = None
    """What an idempotency key records for a retry to find this batch (default: the first job's id)."""
    replay: Callable[[Connection, str], list[JobRecord]] | None = None
    """How a retry reads the earlier batch's jobs from that ref (default: the one job)."""
    extra: Callable[[Connection], object] | None = None
    """More rows stored in the same transaction (an experiment's own row)."""
    places: int | None = None
    """Queue places the batch must find free (default: one per job; an experiment needs one)."""
    settle_s: float = 0.0
    """How long the caller waits for the outcome of its one job after this (its ``?wait=``): a
    job that ends within it, and within DEFER_S, is stored once, finished."""


class Admission:
    def __init__(self, settings: Settings, jobs: JobService, dispatcher: Dispatcher, catalog: Catalog) -> None:
        self.settings = settings
        self.jobs = jobs
        self.dispatcher = dispatcher
        self.catalog = catalog

    async def submit(self, batch: Batch) -> Accepted:
        """Store the batch durably (on disk before this returns) and hand it to the queue;
        ``queue_full`` when it does not fit, ``storage_unavailable`` when the database cannot
        take it. A retry of an earlier idempotency key stores nothing and returns the earlier
        jobs (``replay``). Without a key, the jobs are handed over while their accept commits
        (a backend whose workers read the database waits for the commit)."""
        places = len(batch.records) if batch.places is None else batch.places
        with self.dispatcher.reserve(places) as reservation:
            packed = batch.packed
            new_map = None if self.catalog.is_persisted(packed.id) else packed
            recs = self.jobs.rules.hold(
                [r.replace(owner=batch.owner, priority=batch.priority) for r in batch.records], utcnow()
            )
            if self._defers(batch):
                (rec,) = recs
                stored = self.dispatcher.hand_over_deferred(
                    rec, packed, lambda final: self.jobs.accept([final], new_map), min(batch.settle_s, DEFER_S)
                )
                reservation.release()  # the backend's depth counts it from here
                try:
                    accepted = await asyncio.shield(stored)  # a request cancelled meanwhile leaves the job running
                except Exception:
                    self.dispatcher.withdraw(rec.id)
                    raise
                self.catalog.mark_persisted(packed.id)
                return accepted
            accept = self.jobs.accept(
                recs, new_map, idem=batch.idem, ref=batch.ref, replay=batch.replay, extra=batch.extra
            )
            if batch.idem is None:
                for rec in recs:
                    self.dispatcher.hand_over(rec, packed, accept)
                try:
                    accepted = await asyncio.shield(accept)  # a request cancelled meanwhile leaves the jobs running
                except Exception:
                    for rec in recs:
                        self.dispatcher.withdraw(rec.id)
                    raise
            else:
                accepted = await accept
                if not accepted.replay:
                    for rec in accepted.records:
                        self.dispatcher.hand_over(rec, packed)
            self.catalog.mark_persisted(packed.id)
        return accepted

    def _defers(self, batch: Batch) -> bool:
        """Whether the batch's one job is stored once it ends (or DEFER_S passed): see the module docstring."""
        return (
            batch.settle_s > 0
            and len(batch.records) == 1
            and batch.idem is None
            and batch.extra is None
            and batch.places is None
            and self.dispatcher.backend.memory_jobs
        )
