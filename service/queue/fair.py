"""The waiting line of the local pool and of the Celery dispatcher: interactive before
batch, keys in turn, FIFO per key.

Two lanes (``interactive``, ``batch``); in each, a ring of owners (API key names, None
for jobs sent without a key) with a FIFO of jobs each. The next job is the first job of
the first owner in the interactive ring, else in the batch ring; that owner then goes to
the back of its ring. So one key's thousand queued jobs delay another key's next job by
at most one job per other waiting key, and a batch never delays an interactive job
beyond the jobs already running.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Generic, TypeVar

__all__ = ["LANES", "FairQueue"]

T = TypeVar("T")
LANES = ("interactive", "batch")


class FairQueue(Generic[T]):
    """Job id -> item, taken out in the order above. Every operation is O(1)."""

    def __init__(self) -> None:
        self._lanes: dict[str, OrderedDict[str | None, OrderedDict[str, T]]] = {lane: OrderedDict() for lane in LANES}
        self._where: dict[str, tuple[str, str | None]] = {}

    def __len__(self) -> int:
        return len(self._where)

    def __contains__(self, job_id: object) -> bool:
        return job_id in self._where

    def count(self, lane: str) -> int:
        """Jobs waiting in one lane (O(owners in it))."""
        return sum(len(line) for line in self._lanes[lane].values())

    def push(self, job_id: str, item: T, *, owner: str | None, priority: str, front: bool = False) -> None:
        """Append a job to its owner's line (``front``: a job that must run next, e.g. one
        whose worker died: it goes first in its owner's line, and the owner first in the ring)."""
        lane = priority if priority in self._lanes else "interactive"
        self.remove(job_id)
        ring = self._lanes[lane]
        line = ring.get(owner)
        if line is None:
            line = ring[owner] = OrderedDict()
        line[job_id] = item
        if front:
            line.move_to_end(job_id, last=False)
            ring.move_to_end(owner, last=False)
        self._where[job_id] = (lane, owner)

    def pop(self, only: str | None = None) -> tuple[str, T] | None:
        """The next job (and its owner moves to the back of its ring), or None; with
        ``only`` a lane, the next job of that lane (the Celery dispatcher fills each of
        its broker queues on its own)."""
        for lane in LANES if only is None else (only,):
            ring = self._lanes[lane]
            if not ring:
                continue
            owner, line = next(iter(ring.items()))
            job_id, item = line.popitem(last=False)
            if line:
                ring.move_to_end(owner)
            else:
                del ring[owner]
            del self._where[job_id]
            return job_id, item
        return None

    def remove(self, job_id: str) -> T | None:
        where = self._where.pop(job_id, None)
        if where is None:
            return None
        lane, owner = where
        ring = self._lanes[lane]
        line = ring[owner]
        item = line.pop(job_id)
        if not line:
            del ring[owner]
        return item

    def position(self, job_id: str) -> int | None:
        """How many jobs would be taken before this one (for tests and /readyz)."""
        if job_id not in self._where:
            return None
        copy: FairQueue[T] = FairQueue()
        for lane in LANES:
            for owner, line in self._lanes[lane].items():
                for jid, item in line.items():
                    copy.push(jid, item, owner=owner, priority=lane)
        n = 0
        while (got := copy.pop()) is not None:
            if got[0] == job_id:
                return n
            n += 1
        return None  # pragma: no cover
