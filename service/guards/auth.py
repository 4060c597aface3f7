"""Who is calling: the ``Authorization: Bearer KEY`` check (run by :mod:`service.guards.keycheck`).

``GRIDPLAN_AUTH``: ``off`` (everyone is an anonymous admin), ``required``, or ``auto``
(required once any key exists, or when the server binds a non-loopback address).

The authenticator holds every live key in memory, by hash, and reads the whole set again
at most once per ``TTL_S`` (one indexed SELECT, whichever keys requests present). So a
revoked key stops working within a second, a new key works within a second, a request with
a known key costs one SHA-256 and a dict lookup, and a request with an unknown key costs
no more: random keys, of either shape, never make the database do one read each (the
earlier per-key hit/miss caches did one per new random key). A key of the new shape whose
checksum fails is refused before it is even hashed. The set is small: a few hundred bytes a
key, and the keys table is meant for tens to thousands of keys, not millions.
"""

from __future__ import annotations

import asyncio
import ipaddress
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..errors import StorageUnavailable, Unauthorized
from ..settings import Settings
from .keys import KeyInfo, hash_key, live_keys, plausible

__all__ = ["ANONYMOUS", "TTL_S", "Authenticator", "Caller", "is_loopback"]

log = logging.getLogger("gridplan.auth")

TTL_S = 1.0
"""How long the in-memory set of live keys is trusted: a revoked key is refused at most
this long after ``gridplan keys revoke`` (in every process)."""
MAX_KEY_CHARS = 256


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


def _caller(info: KeyInfo) -> Caller:
    return Caller(name=info.name, admin=info.admin, rate=info.rate, max_queued=info.max_queued)


class Authenticator:
    """Decides the caller of each request from the in-memory set of live keys."""

    def __init__(self, settings: Settings, store: Any) -> None:
        self.mode = settings.auth
        self.public_bind = not is_loopback(settings.host)
        self.store = store
        self.retry_after_s = settings.retry_after()
        self.reads = 0
        """Reads of the keys table so far (tests and the bench count them)."""
        self._keys: dict[str, Caller] = {}
        self._at = -1.0
        self._loaded = False
        self._lock = asyncio.Lock()

    async def _live(self) -> dict[str, Caller]:
        """The live keys by hash, read again when older than ``TTL_S`` (one read at a time:
        concurrent requests wait for the same read)."""
        if time.monotonic() - self._at <= TTL_S:
            return self._keys
        async with self._lock:
            if time.monotonic() - self._at > TTL_S:
                await self._refresh()
        return self._keys

    async def _refresh(self) -> None:
        read: Callable[..., Any] = self.store.read
        self.reads += 1
        try:
            found: dict[str, KeyInfo] = await asyncio.to_thread(read, live_keys)
        except Exception as exc:
            self._at = time.monotonic()  # try again after a TTL, not on every request
            if not self._loaded:
                raise StorageUnavailable(
                    "the key database cannot be read now; retry later", retry_after_s=self.retry_after_s
                ) from exc
            log.warning("API keys not re-read (%r): the last set read stays in use", exc)
            return
        self._keys = {h: _caller(info) for h, info in found.items()}
        self._at = time.monotonic()
        self._loaded = True

    def forget(self) -> None:
        """Read the keys again on the next request."""
        self._at = -1.0

    async def required(self) -> bool:
        if self.mode == "off":
            return False
        if self.mode == "required" or self.public_bind:
            return True
        return bool(await self._live())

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
        if len(key) > MAX_KEY_CHARS or not plausible(key):
            raise Unauthorized("unknown or revoked API key")
        found = (await self._live()).get(hash_key(key))
        if found is None:
            raise Unauthorized("unknown or revoked API key")
        return found
