"""The API-key check as pure ASGI middleware: decided from the headers, before any body is read.

A FastAPI dependency runs only after FastAPI has read and parsed the body, so a request
with a bad key could make the service read, inflate and parse megabytes first. This
middleware runs outside :mod:`service.guards.bodylimit` and :mod:`service.guards.gzipbody`:
a refused request never reaches them. The caller it finds is put in ``scope["state"]``,
where :data:`service.api.deps.CallerDep` hands it to the routes (and documents the bearer
scheme in the OpenAPI).

Which routes need a key is read from the app itself, once: every route that depends on
the key scheme (``needs_key``); the others (probes, docs, the viewer, ``/metrics``) pass
untouched. A path no route serves needs a key too (fail closed: 401, not 404).

What a refused client that is still sending its body sees: the 401 (or 429) goes out at
once, without ``Connection: close``, and the body is never read by the app. The server
then discards the rest of the body as it arrives (uvicorn's parser drops it; the
connection guard, :mod:`service.guards.connections`, bounds that by time and size and may
close it first under load), and the connection stays usable for the next request. So a
client that writes its whole body before reading (httpx, requests) still gets the 401,
not a reset; nothing is buffered, inflated or parsed for it. A client that sent
``Expect: 100-continue`` has sent no body: it gets ``Connection: close`` and nothing to drain.

A key may have ``GRIDPLAN_KEY_MAX_REQUESTS`` requests in progress at once; past it, 429
``rate_limited`` (refused like a 401, before the body): a key holder trickling thousands of
bodies holds that many slots and tasks, not all of them.

Failed authentications are budgeted per client address (a token bucket of
``GRIDPLAN_AUTH_FAILURE_BURST``, refilled at ``GRIDPLAN_AUTH_FAILURE_RATE`` a second).
An address past its budget gets ``429 rate_limited`` with ``Retry-After`` for every
request that needs a key, without its key being looked at: a guesser learns nothing more,
and a valid key from another address is unaffected.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterable
from typing import Any

from starlette.routing import BaseRoute, Mount
from starlette.types import ASGIApp, Receive, Scope, Send

from ..api.deps import flat_routes
from ..api.problems import problem_response
from ..errors import ApiError, RateLimited, StorageUnavailable, Unauthorized
from ..settings import Settings
from .auth import Authenticator

__all__ = ["FailureBudget", "KeyCheck", "PublicPaths", "authenticator"]


def authenticator(app: Any) -> Authenticator:
    """The app's authenticator (made in the lifespan; on first use for apps that skip it)."""
    st = app.state
    auth: Authenticator | None = getattr(st, "authenticator", None)
    if auth is None:
        auth = st.authenticator = Authenticator(st.gridplan.settings, st.gridplan.store)
    return auth


class FailureBudget:
    """Failed authentications per client address: a token bucket per address, bounded in memory."""

    MAX_ADDRESSES = 100_000

    def __init__(self, burst: int, rate: float) -> None:
        self.burst = float(burst)
        self.rate = rate
        self._buckets: dict[str, tuple[float, float]] = {}

    def _tokens(self, address: str, now: float) -> float:
        tokens, at = self._buckets.get(address, (self.burst, now))
        return min(self.burst, tokens + (now - at) * self.rate)

    def wait(self, address: str, now: float | None = None) -> float:
        """Seconds until ``address`` may fail again (0.0: it may now)."""
        if address not in self._buckets:
            return 0.0
        now = time.monotonic() if now is None else now
        tokens = self._tokens(address, now)
        return 0.0 if tokens >= 1.0 else (1.0 - tokens) / self.rate

    def spend(self, address: str, now: float | None = None) -> None:
        """One failure by ``address``."""
        now = time.monotonic() if now is None else now
        if address not in self._buckets and len(self._buckets) >= self.MAX_ADDRESSES:
            self._prune(now)
        self._buckets[address] = (max(0.0, self._tokens(address, now) - 1.0), now)

    def _prune(self, now: float) -> None:
        """Drop the addresses whose bucket has refilled (they are as if new), or all if none has."""
        for a in [a for a in self._buckets if self._tokens(a, now) >= self.burst]:
            del self._buckets[a]
        if len(self._buckets) >= self.MAX_ADDRESSES:
            self._buckets.clear()


class PublicPaths:
    """The paths served without a key: exact paths, and patterns for mounts and path parameters."""

    def __init__(self, routes: Iterable[BaseRoute], needs_key: Callable[[BaseRoute], bool]) -> None:
        exact: set[str] = set()
        patterns: list[re.Pattern[str]] = []
        for route in flat_routes(list(routes)):
            if needs_key(route):
                continue
            path = getattr(route, "path", None)
            if path is None:
                continue
            if isinstance(getattr(route, "original_route", route), Mount) or "{" in path:
                patterns.append(route.path_regex)
            else:
                exact.add(path)
        self.exact = frozenset(exact)
        self.patterns = tuple(patterns)

    def __contains__(self, path: str) -> bool:
        return path in self.exact or any(p.match(path) for p in self.patterns)


class KeyCheck:
    """401 / 429 from the headers alone; the caller in ``scope["state"]["caller"]`` otherwise."""

    def __init__(self, app: ASGIApp, settings: Settings, needs_key: Callable[[BaseRoute], bool]) -> None:
        self.app = app
        self.settings = settings
        self.needs_key = needs_key
        self.budget = FailureBudget(settings.auth_failure_burst, settings.auth_failure_rate)
        self.in_progress: dict[str, int] = {}
        """Requests of each key between this middleware and their answer."""
        self._public: PublicPaths | None = None

    def _is_public(self, scope: Scope) -> bool:
        if self._public is None:  # the routes are all in by the first request
            self._public = PublicPaths(scope["app"].routes, self.needs_key)
        return scope["path"] in self._public

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or self._is_public(scope):
            await self.app(scope, receive, send)
            return
        client = scope.get("client")
        address = client[0] if client else ""
        wait_s = self.budget.wait(address)
        if wait_s > 0:
            limited = RateLimited(
                "too many failed authentications from this address; retry later",
                retry_after_s=self.settings.retry_after(wait_s),
            )
            await _refuse(limited, scope, receive, send)
            return
        authorization = None
        for name, value in scope["headers"]:
            if name == b"authorization":
                authorization = value.decode("latin-1")
                break
        try:
            caller = await authenticator(scope["app"]).caller(authorization)
        except Unauthorized as exc:
            self.budget.spend(address)
            await _refuse(exc, scope, receive, send)
            return
        except StorageUnavailable as exc:
            await _refuse(exc, scope, receive, send)
            return
        scope.setdefault("state", {})["caller"] = caller
        name = caller.name
        if name is None:  # authentication off: nobody to count
            await self.app(scope, receive, send)
            return
        running = self.in_progress.get(name, 0)
        if running >= self.settings.key_max_requests:
            busy = RateLimited(
                f"key {name!r} has {running} requests in progress, the most GRIDPLAN_KEY_MAX_REQUESTS allows",
                retry_after_s=self.settings.retry_after(),
            )
            await _refuse(busy, scope, receive, send)
            return
        self.in_progress[name] = running + 1
        try:
            await self.app(scope, receive, send)
        finally:
            left = self.in_progress[name] - 1
            if left:
                self.in_progress[name] = left
            else:
                del self.in_progress[name]


async def _refuse(exc: ApiError, scope: Scope, receive: Receive, send: Send) -> None:
    """The refusal, sent without reading the body (see the module docstring for what then)."""
    headers = dict(exc.headers)
    for name, value in scope["headers"]:
        if name == b"expect" and value.lower() == b"100-continue":
            headers["Connection"] = "close"  # the client waits for a 100 that never comes: it sent nothing
    resp = problem_response(exc.status, exc.code, exc.detail, instance=scope.get("path"), headers=headers, **exc.extra)
    await resp(scope, receive, send)
