"""A 2-D array with versions that share one buffer: each new version costs its change, not a copy.

A navigation mesh keeps two map-sized lookup grids (the polygon of each rectangle, the corner
at each crossing). A map version changes a few hundred of their cells, but a copy of each grid
is megabytes of freshly touched memory per version (on a VM, page faults make that several
milliseconds, more than the repair itself), while the parent version must keep planning.

:class:`VersionedGrid` is the classic persistent array by *rerooting* (Baker 1978; Conchon
and Filliâtre 2007): all versions of a lineage share one buffer, which holds exactly one of
them (the root); every other version records the boxes in which it differs from its neighbour
toward the root. Reading a version that is not the root first moves the root to it, swapping
those boxes along the way (time in the size of the changes between the two versions, not the
map's). Alternating between a parent and a child costs their difference each time.

Thread-safe: each lineage has a lock; reads and edits hold it.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Box", "VersionedGrid"]

Box = tuple[int, int, int, int]
"""Rows ``j0 .. j1 - 1`` and columns ``i0 .. i1 - 1`` (half-open, as slices are)."""


@dataclass(eq=False)
class _Lineage:
    buffer: NDArray[Any]
    root: VersionedGrid | None = None
    lock: threading.RLock = field(default_factory=threading.RLock)


class VersionedGrid:
    """One version of a 2-D array that shares its buffer with the versions made from it.

    Read with ``grid[j, i]`` (one cell) or :meth:`array` (a copy); make a child with
    :meth:`edit`. Never write into an array obtained from it."""

    __slots__ = ("_diff", "_lineage", "_nbytes", "_next")

    def __init__(self, array: NDArray[Any]) -> None:
        """The first version of a new lineage; it owns ``array`` from now on."""
        if array.ndim != 2:
            raise ValueError("a versioned grid is 2-D")
        self._lineage = _Lineage(np.ascontiguousarray(array))
        self._lineage.root = self
        self._next: VersionedGrid | None = None
        """The neighbour toward the root (None: this is the root)."""
        self._diff: list[tuple[Box, NDArray[Any]]] = []
        """This version's values in the boxes where it differs from ``_next``."""
        self._nbytes = self._lineage.buffer.nbytes

    @property
    def shape(self) -> tuple[int, int]:
        return self._lineage.buffer.shape

    @property
    def nbytes(self) -> int:
        """What this version adds to its lineage, for a cache's accounting: the buffer for the
        first version, the boxes of its edit for the others (held by it or by its parent, as the
        root moves), so the versions' sum is what the lineage holds."""
        return self._nbytes

    def __getitem__(self, key: tuple[int, int]) -> int:
        return self.cells([key])[0]

    def cells(self, keys: list[tuple[int, int]]) -> list[int]:
        """The values at ``keys`` (``(j, i)`` pairs): a few cells under one lock (a point's neighbours)."""
        with self._lineage.lock:
            self._reroot()
            buf = self._lineage.buffer
            return [int(buf[j, i]) for j, i in keys]

    def array(self) -> NDArray[Any]:
        """A copy of this version as a plain array."""
        with self._lineage.lock:
            self._reroot()
            return self._lineage.buffer.copy()

    def __array__(self, dtype: np.dtype[Any] | None = None, copy: bool | None = None) -> NDArray[Any]:
        out = self.array()
        return out if dtype is None else out.astype(dtype)

    @contextmanager
    def edit(self, boxes: list[Box]) -> Iterator[tuple[VersionedGrid, NDArray[Any]]]:
        """A child of this version, and the shared buffer to change it in: inside the block the
        buffer holds this version and may be read anywhere, and written inside ``boxes`` only
        (what is written elsewhere would leak into every version). On leaving, the child is the
        root and this version records its values in ``boxes``."""
        lineage = self._lineage
        with lineage.lock:
            self._reroot()
            buf = lineage.buffer
            saved = [(box, buf[box[0] : box[1], box[2] : box[3]].copy()) for box in boxes]
            child = VersionedGrid.__new__(VersionedGrid)
            child._lineage, child._next, child._diff = lineage, None, []
            child._nbytes = sum(values.nbytes for _, values in saved)
            try:
                yield child, buf
            except BaseException:
                for (j0, j1, i0, i1), values in saved:  # the buffer holds this version again
                    buf[j0:j1, i0:i1] = values
                raise
            self._next, self._diff = child, saved
            lineage.root = child

    def _reroot(self) -> None:
        """Move the lineage's root to this version (call with the lock held)."""
        if self._lineage.root is self:
            return
        path: list[VersionedGrid] = []
        node: VersionedGrid | None = self
        while node is not None:
            path.append(node)
            node = node._next
        buf = self._lineage.buffer
        for k in range(len(path) - 2, -1, -1):  # from the root's neighbour down to this version
            near, far = path[k], path[k + 1]  # far is the root now; near becomes it
            undo = []
            for box, values in near._diff:
                view = buf[box[0] : box[1], box[2] : box[3]]
                undo.append((box, view.copy()))
                view[...] = values
            far._next, far._diff = near, undo[::-1]
            near._next, near._diff = None, []
        self._lineage.root = self
