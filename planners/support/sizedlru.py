"""An LRU of prepared per-map structures, bounded by their ``nbytes``.

Both per-process caches of prepared structures (:mod:`planners.anyangle.polyanya` meshes,
:mod:`planners.anyangle.visgraph` graphs) keep their values here, keyed by
:attr:`planners.geometry.Geometry.content_key`. Not locked itself: each cache holds its
own lock around these calls, together with its own state (pending builds and the like).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Hashable
from typing import Generic, Protocol, TypeVar

__all__ = ["SizedLRU"]


class _Sized(Protocol):
    @property
    def nbytes(self) -> int: ...


V = TypeVar("V", bound=_Sized)


class SizedLRU(Generic[V]):
    """Least recently used values dropped first while their bytes exceed the limit."""

    def __init__(self, limit_mb: float) -> None:
        self._items: OrderedDict[Hashable, V] = OrderedDict()
        self.limit_bytes = float(limit_mb) * 2**20

    def get(self, key: Hashable) -> V | None:
        """The value (now the most recently used), or None."""
        hit = self._items.get(key)
        if hit is not None:
            self._items.move_to_end(key)
        return hit

    def put(self, key: Hashable, value: V) -> None:
        self._items[key] = value
        self._evict()

    def set_limit_mb(self, mb: float) -> None:
        self.limit_bytes = float(mb) * 2**20
        self._evict()

    def clear(self) -> None:
        self._items.clear()

    def info(self) -> dict[str, float]:
        """Entries and megabytes held, and the bound."""
        return {"entries": len(self._items), "mb": self._used() / 2**20, "limit_mb": self.limit_bytes / 2**20}

    def _used(self) -> int:
        return sum(v.nbytes for v in self._items.values())

    def _evict(self) -> None:
        used = self._used()
        while self._items and used > self.limit_bytes:
            _, old = self._items.popitem(last=False)
            used -= old.nbytes
