"""Who is calling: the ``Authorization: Bearer KEY`` check, as a FastAPI dependency.

``GRIDPLAN_AUTH``: ``off`` (everyone is an anonymous admin), ``required``, or ``auto``
(required once any key exists, or when the server binds a non-loopback address). Keys
are looked up by hash and cached in memory for ``TTL_S``, so a revoked key stops working
within a second while a request with a known key costs one SHA-256 and a dict lookup
(``bench/auth.py``: about 5 µs against about 1 ms for the indexed SELECT on a thread).
Misses (unknown or revoked keys) are cached apart from hits, each bounded: a flood of
random keys can fill and clear only the miss cache, never evict the live keys.
"""

from __future__ import annotations

import asyncio
import ipaddress
import time
from dataclasses import dataclass
from typing import TypeVar

from ..errors import Unauthorized
from ..settings import Settings
from .keys import KeyInfo, any_keys, hash_key, lookup

__all__ = ["ANONYMOUS", "Authenticator", "Caller", "is_loopback"]

T = TypeVar("T")

TTL_S = 1.0
"""How long a key lookup (hit or miss) and "do any keys exist" are trusted: a revoked
key is refused at most this long after ``gridplan keys revoke`` (in every process)."""
MAX_CACHED = 10_000
"""Cached hits at most, and cached misses at most (random keys must not grow memory)."""


@dataclass(frozen=True, slots=True)
class Caller:
    """The authenticated client: its key's name (None: authentication off) and limits."""

    name: str | None
    admin: bool
    rate: float | None = None
    max_queued: int | None = None

    @property
    def owner_filter(self) -> str | None:
        """The owner a query must be limited to (None: an admin sees every job)."""
        return None if self.admin else self.name

    def may_see(self, owner: str | None) -> bool:
        return self.admin or owner == self.name


ANONYMOUS = Caller(name=None, admin=True)


def is_loopback(host: str) -> bool:
    """127.0.0.0/8, ::1 and ``localhost`` are loopback; anything else (0.0.0.0 too) is not."""
    if host.strip("[]").lower() in ("localhost", "localhost.localdomain"):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class Authenticator:
    """Decides the caller of each request; reads the database only on a cache miss."""

    def __init__(self, settings: Settings, store: object) -> None:
        self.mode = settings.auth
        self.public_bind = not is_loopback(settings.host)
        self.store = store
        self._cache: dict[str, tuple[float, KeyInfo]] = {}
        self._misses: dict[str, tuple[float, None]] = {}
        self._any: tuple[float, bool] = (-1.0, False)

    async def _read(self, fn: object, *args: object) -> object:
        return await asyncio.to_thread(self.store.read, fn, *args)  # type: ignore[attr-defined]

    async def required(self) -> bool:
        if self.mode == "off":
            return False
        if self.mode == "required" or self.public_bind:
            return True
        at, exists = self._any
        now = time.monotonic()
        if now - at > TTL_S:
            exists = bool(await self._read(any_keys))
            self._any = (now, exists)
        return exists

    async def key(self, key: str) -> KeyInfo | None:
        """The live key with this text, read from the database at most once per ``TTL_S``."""
        h = hash_key(key)
        now = time.monotonic()
        hit = self._cache.get(h)
        if hit is not None and now - hit[0] <= TTL_S:
            return hit[1]
        missed = self._misses.get(h)
        if missed is not None and now - missed[0] <= TTL_S:
            return None
        info: KeyInfo | None = await self._read(lookup, h)  # type: ignore[assignment]
        if info is None:
            self._cache.pop(h, None)  # revoked since it was cached
            _put(self._misses, h, (now, None))
        else:
            self._misses.pop(h, None)
            _put(self._cache, h, (now, info))
        return info

    def forget(self) -> None:
        """Drop every cached lookup (the next request of each key reads the database)."""
        self._cache.clear()
        self._misses.clear()

    async def caller(self, authorization: str | None) -> Caller:
        """The caller for an ``Authorization`` header value; raises :class:`Unauthorized`."""
        if not await self.required():
            return ANONYMOUS
        if not authorization:
            raise Unauthorized("this service needs an API key: send `Authorization: Bearer KEY`")
        scheme, _, key = authorization.partition(" ")
        key = key.strip()
        if scheme.lower() != "bearer" or not key:
            raise Unauthorized("send the API key as `Authorization: Bearer KEY`")
        if len(key) > 256:
            raise Unauthorized("unknown or revoked API key")
        info = await self.key(key)
        if info is None:
            raise Unauthorized("unknown or revoked API key")
        return Caller(name=info.name, admin=info.admin, rate=info.rate, max_queued=info.max_queued)


def _put(cache: dict[str, tuple[float, T]], h: str, value: tuple[float, T]) -> None:
    """Store in a bounded cache of ``(cached at, value)``: when full, drop its expired
    entries first, and all of it only if none had expired."""
    if h not in cache and len(cache) >= MAX_CACHED:
        now = time.monotonic()
        for k in [k for k, (at, _) in cache.items() if now - at > TTL_S]:
            del cache[k]
        if len(cache) >= MAX_CACHED:
            cache.clear()
    cache[h] = value
