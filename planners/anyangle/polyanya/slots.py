"""The vertex slots of a map's meshes: one append-only pool that versions made by repair share.

A polygon's vertices are a range of slots (``Mesh.slots[p]``) in four parallel arrays: the
vertex, its convex-corner id and the polygon across the edge to the next slot. A repair
rewalks a few dozen polygons, but copying every slot into a new version's arrays cost most of
a small repair on a 1024² map (1.7 MB of memory, freshly mapped when the versions are kept, as
a worker's cache keeps them). Instead the repaired polygons' slots are appended to the arrays
their parent reads: the parent never reads past its own slots, so both versions share them.
When the pool is full the new version gets a new one, its own slots copied in order with room
to grow (the older versions keep theirs), which also bounds the slots no version reads.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["SlotPool", "place"]

ROOM = 0.25
"""A new pool holds its first version's slots and this share more (zero pages until written)."""


@dataclass(eq=False)
class SlotPool:
    """Four parallel slot arrays (capacity-sized) and how many slots are written."""

    vx: NDArray[np.float64]
    vy: NDArray[np.float64]
    vcorner: NDArray[np.int32]
    enbr: NDArray[np.int32]
    used: int
    lock: threading.Lock = field(default_factory=threading.Lock)

    SLOT_BYTES = 24

    @classmethod
    def exact(cls, vx: NDArray[np.float64], vy: NDArray[np.float64], vcorner: NDArray[np.int32],
              enbr: NDArray[np.int32]) -> SlotPool:
        """A full pool of the given slots (a mesh built whole: most are never repaired)."""
        return cls(vx, vy, vcorner, enbr, len(vx))

    @classmethod
    def empty(cls, capacity: int) -> SlotPool:
        # np.zeros: the pages are mapped on first write, so the room costs nothing until used
        return cls(np.zeros(capacity), np.zeros(capacity), np.zeros(capacity, dtype=np.int32),
                   np.zeros(capacity, dtype=np.int32), 0)

    @property
    def capacity(self) -> int:
        return len(self.vx)

    def append(self, vx: NDArray[np.float64], vy: NDArray[np.float64], vcorner: NDArray[np.int32],
               enbr: NDArray[np.int32]) -> int | None:
        """Write the slots after the used ones and return where they start (None: no room).
        Call with ``lock`` held."""
        k, m = self.used, len(vx)
        if k + m > self.capacity:
            return None
        self.vx[k : k + m], self.vy[k : k + m] = vx, vy
        self.vcorner[k : k + m], self.enbr[k : k + m] = vcorner, enbr
        self.used = k + m
        return k


@njit(cache=True, nogil=True)
def _compact(old_slots, old_vx, old_vy, old_vc, old_nb, source, w_start, w_vx, w_vy, w_vc, w_nb, vx, vy, vc, nb):
    """Lay a version's slots out in polygon order in ``vx`` .. ``nb``: polygon ``p`` keeps its old
    slots (``source[p] == -1``), takes walked list ``source[p]`` (>= 0), or has none (-2).
    Returns its slot ranges and how many slots were written."""
    n = len(source)
    slots = np.empty((n, 2), dtype=np.int64)
    d = 0
    for p in range(n):
        k = source[p]
        slots[p, 0] = d
        if k >= 0:
            for s in range(w_start[k], w_start[k + 1]):
                vx[d], vy[d], vc[d], nb[d] = w_vx[s], w_vy[s], w_vc[s], w_nb[s]
                d += 1
        elif k == -1:
            a, b = old_slots[p, 0], old_slots[p, 1]
            vx[d : d + b - a] = old_vx[a:b]
            vy[d : d + b - a] = old_vy[a:b]
            vc[d : d + b - a] = old_vc[a:b]
            nb[d : d + b - a] = old_nb[a:b]
            d += b - a
        slots[p, 1] = d
    return slots, d


def place(
    old_slots: NDArray[np.int64], pool: SlotPool, source: NDArray[np.int64], w_start: NDArray[np.int64],
    w_vx: NDArray[np.float64], w_vy: NDArray[np.float64], w_vc: NDArray[np.int32], w_nb: NDArray[np.int32],
) -> tuple[NDArray[np.int64], SlotPool, int]:
    """A repaired version's slot ranges and pool: the walked lists appended to the parent's pool
    when it has room, else a new pool. Also the bytes this version adds (a cache's accounting)."""
    n = len(source)
    slots = np.zeros((n, 2), dtype=np.int64)
    k = min(n, len(old_slots))
    slots[:k] = old_slots[:k]
    with pool.lock:
        at = pool.append(w_vx, w_vy, w_vc, w_nb)
    if at is not None:
        walked = np.flatnonzero(source >= 0)
        order = source[walked]
        slots[walked, 0], slots[walked, 1] = at + w_start[order], at + w_start[order + 1]
        slots[source == -2] = 0
        return slots, pool, len(w_vx) * SlotPool.SLOT_BYTES
    keep = source == -1
    live = int((old_slots[:k, 1] - old_slots[:k, 0])[keep[:k]].sum()) + len(w_vx)
    new = SlotPool.empty(int(live * (1 + ROOM)) + 64)
    slots, used = _compact(old_slots, pool.vx, pool.vy, pool.vcorner, pool.enbr, source, w_start, w_vx, w_vy, w_vc, w_nb,
                           new.vx, new.vy, new.vcorner, new.enbr)
    new.used = int(used)
    return slots, new, new.capacity * SlotPool.SLOT_BYTES
