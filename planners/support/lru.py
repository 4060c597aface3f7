"""One least-recently-used cache, bounded in entries and/or bytes, for every cache in gridplan.

Each entry carries the bytes its owner says it holds (``put(key, value, nbytes)``); the
oldest entries are dropped while the cache holds more entries or bytes than its bounds.
Two policies for an entry that alone breaks a bound: ``keep_newest=True`` keeps the entry
just put whatever its size (a worker's job needs its own map), ``False`` drops it too (a
bound of 0 keeps nothing: caching off).

Pure Python and not locked: a cache shared between threads holds its own lock around
these calls, together with the state of its own that goes with them.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Hashable, Iterator
from enum import Enum
from typing import Final, Generic, Literal, TypeVar, overload

__all__ = ["LRU", "UNCHANGED", "info_mb"]

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")
D = TypeVar("D")


class _Unchanged(Enum):
    UNCHANGED = "unchanged"


UNCHANGED: Final = _Unchanged.UNCHANGED
"""For :meth:`LRU.set_limits`: leave this bound as it is."""


class LRU(Generic[K, V]):
    """Values by key; the least recently used go first while a bound is exceeded.

    Parameters
    ----------
    max_entries : at most this many entries; None for no bound.
    max_bytes : at most this many bytes, summed over the ``nbytes`` given to :meth:`put`;
        None for no bound.
    keep_newest : never drop the entry just put, even when it alone exceeds a bound.

    Examples
    --------
    >>> cache: LRU[str, bytes] = LRU(max_bytes=10)
    >>> cache.put("a", b"aaaaaa", 6), cache.put("b", b"bbbbbb", 6)
    ([], [('a', b'aaaaaa')])
    >>> "a" in cache, cache.total_bytes
    (False, 6)
    """

    def __init__(self, max_entries: int | None = None, max_bytes: float | None = None, *, keep_newest: bool = False) -> None:
        self._entries: OrderedDict[K, tuple[V, int]] = OrderedDict()
        self._bytes = 0
        self.keep_newest = keep_newest
        self.max_entries = _check(max_entries, "max_entries")
        self.max_bytes = _check(max_bytes, "max_bytes")

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, key: object) -> bool:
        """Whether ``key`` is held (it is not marked used)."""
        return key in self._entries

    def __iter__(self) -> Iterator[K]:
        """The keys, least recently used first."""
        return iter(list(self._entries))

    @property
    def total_bytes(self) -> int:
        """The bytes of every entry held, as given to :meth:`put`."""
        return self._bytes

    @overload
    def get(self, key: K) -> V | None: ...
    @overload
    def get(self, key: K, default: D) -> V | D: ...
    def get(self, key: K, default: object = None) -> object:
        """The value under ``key``, now the most recently used, or ``default``."""
        hit = self._entries.get(key)
        if hit is None:
            return default
        self._entries.move_to_end(key)
        return hit[0]

    @overload
    def peek(self, key: K) -> V | None: ...
    @overload
    def peek(self, key: K, default: D) -> V | D: ...
    def peek(self, key: K, default: object = None) -> object:
        """The value under ``key``, or ``default``, without marking it used."""
        hit = self._entries.get(key)
        return default if hit is None else hit[0]

    def put(self, key: K, value: V, nbytes: int = 0) -> list[tuple[K, V]]:
        """Hold ``value`` under ``key`` (replacing what was there) as the most recently used.

        Returns what was evicted to respect the bounds, least recently used first; with
        ``keep_newest=False`` that may be the new entry itself.
        """
        if nbytes < 0:
            raise ValueError(f"nbytes must be >= 0, got {nbytes}")
        old = self._entries.pop(key, None)
        if old is not None:
            self._bytes -= old[1]
        self._entries[key] = (value, int(nbytes))
        self._bytes += int(nbytes)
        return self._evict()

    @overload
    def pop(self, key: K) -> V | None: ...
    @overload
    def pop(self, key: K, default: D) -> V | D: ...
    def pop(self, key: K, default: object = None) -> object:
        """Remove ``key`` and return its value, or ``default`` when it is not held."""
        hit = self._entries.pop(key, None)
        if hit is None:
            return default
        self._bytes -= hit[1]
        return hit[0]

    def clear(self) -> None:
        self._entries.clear()
        self._bytes = 0

    def set_limits(
        self,
        *,
        max_entries: int | None | Literal[_Unchanged.UNCHANGED] = UNCHANGED,
        max_bytes: float | None | Literal[_Unchanged.UNCHANGED] = UNCHANGED,
    ) -> list[tuple[K, V]]:
        """Change the bounds (None: unbounded); returns what was evicted to respect them."""
        if max_entries is not UNCHANGED:
            self.max_entries = _check(max_entries, "max_entries")
        if max_bytes is not UNCHANGED:
            self.max_bytes = _check(max_bytes, "max_bytes")
        return self._evict()

    def _over(self) -> bool:
        return (self.max_entries is not None and len(self._entries) > self.max_entries) or (
            self.max_bytes is not None and self._bytes > self.max_bytes
        )

    def _evict(self) -> list[tuple[K, V]]:
        out: list[tuple[K, V]] = []
        floor = 1 if self.keep_newest else 0
        while len(self._entries) > floor and self._over():
            key, (value, nbytes) = self._entries.popitem(last=False)
            self._bytes -= nbytes
            out.append((key, value))
        return out


def info_mb(cache: LRU[K, V]) -> dict[str, float]:
    """Entries and megabytes held, and the bound in megabytes: what a planners cache reports."""
    limit = math.inf if cache.max_bytes is None else cache.max_bytes / 2**20
    return {"entries": len(cache), "mb": cache.total_bytes / 2**20, "limit_mb": limit}


N = TypeVar("N", int, float)


def _check(bound: N | None, name: str) -> N | None:
    if bound is not None and not bound >= 0:  # also refuses NaN
        raise ValueError(f"{name} must be >= 0 or None, got {bound!r}")
    return bound
