"""Who is calling: the ``Authorization: Bearer KEY`` check, as a FastAPI dependency.

``GRIDPLAN_AUTH``: ``off`` (everyone is an anonymous admin), ``required``, or ``auto``
(required once any key exists, or when the server binds a non-loopback address). Keys
are looked up by hash and cached in memory for ``TTL_S``, so a revoked key stops working
within a second while a request with a known key costs one SHA-256 and a dict lookup.
"""

from __future__ import annotations

import asyncio
import ipaddress
import time
from dataclasses import dataclass

from .errors import ApiError
from .keys import KeyInfo, any_keys, hash_key, lookup
from .settings import Settings

__all__ = ["ANONYMOUS", "Authenticator", "Caller", "Unauthorized", "is_loopback"]

TTL_S = 1.0
"""How long a key lookup (hit or miss) and "do any keys exist" are trusted."""
MAX_CACHED = 10_000
"""Cached lookups at most (misses too: random keys must not grow memory)."""


class Unauthorized(ApiError):
    status, code = 401, "unauthorized"

    def __init__(self, detail: str) -> None:
        super().__init__(detail, headers={"WWW-Authenticate": 'Bearer realm="gridplan"'})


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
        self._cache: dict[str, tuple[float, KeyInfo | None]] = {}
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
        h = hash_key(key)
        now = time.monotonic()
        hit = self._cache.get(h)
        if hit is not None and now - hit[0] <= TTL_S:
            return hit[1]
        info = await self._read(lookup, h)
        if len(self._cache) >= MAX_CACHED:
            self._cache.clear()
        self._cache[h] = (now, info)  # type: ignore[assignment]
        return info  # type: ignore[return-value]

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
