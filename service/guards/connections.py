"""Connection hygiene for ``gridplan serve``: header timeouts, drain and keep-alive bounds, a connection cap.

uvicorn (0.58, httptools) has no header timeout: a connection that trickles its request
line a byte every few seconds is kept for ever, and so are 20 000 of them. Its keep-alive
timer is cancelled by any byte, so a body trickled after an early answer (a 401) is kept
too, and ``limit_concurrency`` answers 503 to everything past it, probes included. This
module is uvicorn's own HTTP protocol (``HttpToolsProtocol``) with one timer per
connection, following what it waits for:

* **headers** (from the connection's start, or from the first byte after an idle spell):
  they must be in within ``header_timeout_s`` plus 1 s per ``min_rate`` bytes, never past
  ``header_timeout_max_s`` (mod_reqtimeout's ``header=20-40,MinRate=500``); then ``408``
  (or a silent close when nothing at all came). More than ``MAX_HEADER_BYTES`` of headers
  is ``431`` (httptools sets no bound of its own).
* **request**: the app runs; its body is timed by :mod:`service.guards.bodylimit`.
* **drain** (the answer went out before the body was all in: a 401, a 404): the rest of
  the body is discarded under the body's own rule (``body_timeout_s`` plus 1 s per
  ``min_rate`` bytes) and up to ``DRAIN_BYTES``, else the connection is closed; a draining
  connection is among the first to go when the cap is reached.
* **idle** keep-alive: closed after ``keep_alive_s``.

**The cap.** At most ``max_connections`` connections are kept. A connection that arrives
at the cap first evicts another, the one least likely to be an honest client at work: the
one that has waited longest for its headers or its drain if it has waited ``STALL_S`` (an
honest client sends its headers within a round trip); else a request whose body has come
slower than ``min_rate`` while the server was reading (a slow honest upload keeps up with
500 bytes a second; a body trickled by someone holding a valid key does not); else the
oldest idle keep-alive connection. When every connection is in a request that keeps up,
the newcomer is let in over the cap, within a headroom of ``headroom`` connections, for one
request with a short header timeout: ``/healthz`` and ``/readyz`` are answered, anything
else gets ``503 too_many_connections`` with ``Retry-After``. Past the headroom it is closed
at once. So a flood of stalled connections costs the server at most ``max_connections`` of
them, honest clients and probes still get in, and the file descriptors stay within bounds.
"""

from __future__ import annotations

import json
import logging
import random
import resource
import time
from dataclasses import dataclass
from http import HTTPStatus
from itertools import islice
from typing import Any, ClassVar

import httptools
from starlette.types import Receive, Scope, Send
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from ..api.problems import problem_response
from ..errors import ApiError, HeadersTooLarge, RequestTimeout, TooManyConnections, problem_body
from ..settings import Settings
from .hosts import PROBES

__all__ = ["DRAIN_BYTES", "ConnectionLimits", "ConnectionTable", "GuardedHttpProtocol", "fit_fd_limit", "protocol_for"]

log = logging.getLogger("gridplan.connections")

MAX_HEADER_BYTES = 64 * 1024
"""Most bytes of a request line and headers (nginx allows 4 x 8 KiB, h11 16 KiB by default)."""
DRAIN_BYTES = 64 * 1024 * 1024
"""Most body bytes discarded after an early answer; past it the connection is closed."""
JITTER = 0.5
"""Each connection's header and drain allowances are stretched by a random 0-50 % (the header
one never past ``header_timeout_max_s``): connections opened together (a flood) then do not
all time out, and come back, in the same few seconds, which costs the event loop a burst of
thousands of closes and reconnects (uvicorn staggers ``limit_connection_max_age`` likewise).
An allowance is never shortened."""
OVER_CAP_HEADER_S = 2.0
"""A connection let in over the cap must send its headers within this."""
BEHIND_LOOKED_AT = 8
"""Uploads checked for a slow body per eviction (the oldest first: a trickle is usually among them)."""
STALL_S = 0.5
"""A connection that has waited this long for its headers (or its drain) is stalled: evicted
before idle keep-alive ones (an honest client sends its headers half a round trip after the
connection is accepted)."""
FD_RESERVE = 256
"""Descriptors kept free beside the connections: the database, the pool's pipes, logs, the listener."""

HEADERS, REQUEST, DRAIN, IDLE, CLOSED = "headers", "request", "drain", "idle", "closed"


@dataclass(frozen=True)
class ConnectionLimits:
    """The connection settings (``GRIDPLAN_*``) as the protocol uses them."""

    max_connections: int
    headroom: int
    header_timeout_s: float
    header_timeout_max_s: float
    body_timeout_s: float
    min_rate: float
    keep_alive_s: float
    retry_after_s: int

    @classmethod
    def from_settings(cls, settings: Settings, max_connections: int | None = None) -> ConnectionLimits:
        cap = max_connections or settings.max_connections
        return cls(
            max_connections=cap,
            headroom=max(16, cap // 10),
            header_timeout_s=settings.header_timeout_s,
            header_timeout_max_s=settings.header_timeout_max_s,
            body_timeout_s=settings.body_timeout_s,
            min_rate=float(settings.min_data_rate),
            keep_alive_s=settings.keep_alive_s,
            retry_after_s=settings.retry_after(),
        )


class ConnectionTable:
    """The open connections of one server, and which of them may be closed to make room.

    Both dicts are ordered by when their connection entered its phase, so the first key is
    the one that has waited longest (dicts keep insertion order: O(1) to add, drop, pick).
    """

    def __init__(self) -> None:
        self.open = 0
        self.waiting: dict[GuardedHttpProtocol, None] = {}
        """Connections waiting for headers or draining a body."""
        self.idle: dict[GuardedHttpProtocol, None] = {}
        self.receiving: dict[GuardedHttpProtocol, None] = {}
        """Connections in a request whose body is still coming."""

    def victim(self) -> GuardedHttpProtocol | None:
        """Who makes room, in this order: the longest-waiting connection if it has stalled
        (``STALL_S``); a request whose body comes slower than the minimum rate (among the
        ``BEHIND_LOOKED_AT`` oldest); the oldest idle one; the longest-waiting one anyway.
        None when every connection is in a request that keeps up."""
        now = time.monotonic()
        waiting = next(iter(self.waiting), None)
        if waiting is not None and now - waiting._since >= STALL_S:
            return waiting
        for conn in islice(self.receiving, BEHIND_LOOKED_AT):
            if conn._behind(now):
                return conn
        if self.idle:
            return next(iter(self.idle))
        return waiting


def _raw_problem(exc: ApiError) -> bytes:
    """A complete problem+json response that closes the connection (written by the protocol itself)."""
    body = json.dumps(problem_body(exc.status, exc.code, exc.detail, **exc.extra), separators=(",", ":")).encode()
    head = [f"HTTP/1.1 {exc.status} {HTTPStatus(exc.status).phrase}"]
    head += [f"{k}: {v}" for k, v in exc.headers.items()]
    head += ["content-type: application/problem+json", f"content-length: {len(body)}", "connection: close", "", ""]
    return "\r\n".join(head).encode("latin-1") + body


class GuardedHttpProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol with phase timers and the connection cap (see the module docstring).

    Made per server by :func:`protocol_for`, which sets the two class attributes.
    """

    limits: ClassVar[ConnectionLimits]
    table: ClassVar[ConnectionTable]

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._phase = CLOSED
        self._since = 0.0
        self._bytes = 0
        self._timer: Any = None
        self._counted = False
        self._over_cap = False
        self._message_done = True
        self._header_bytes = 0
        self._stretch = 1.0 + random.random() * JITTER

    # -- phases ---------------------------------------------------------------------------

    def _enter(self, phase: str) -> None:
        table = self.table
        table.waiting.pop(self, None)
        table.idle.pop(self, None)
        table.receiving.pop(self, None)
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        self._phase = phase
        self._since = time.monotonic()
        self._bytes = 0
        if phase in (HEADERS, DRAIN):
            table.waiting[self] = None
        elif phase == IDLE:
            table.idle[self] = None
        elif phase == REQUEST and not self._message_done:
            table.receiving[self] = None
        if phase != REQUEST and phase != CLOSED:
            self._arm()

    def _deadline(self) -> float:
        lim = self.limits
        if self._phase == HEADERS:
            allowed = min(lim.header_timeout_max_s, lim.header_timeout_s + self._bytes / lim.min_rate)
            if self._over_cap:
                return self._since + min(allowed, OVER_CAP_HEADER_S)
            return self._since + min(lim.header_timeout_max_s, allowed * self._stretch)
        if self._phase == DRAIN:
            return self._since + (lim.body_timeout_s + self._bytes / lim.min_rate) * self._stretch
        return self._since + lim.keep_alive_s

    def _arm(self) -> None:
        self._timer = self.loop.call_later(max(0.0, self._deadline() - time.monotonic()), self._expire)

    def _expire(self) -> None:
        self._timer = None
        if self._phase in (REQUEST, CLOSED) or self.transport.is_closing():
            return
        if time.monotonic() < self._deadline():  # data came meanwhile: the deadline moved
            self._arm()
            return
        if self._phase == HEADERS and self._bytes > 0 and not self._responding():
            exc = RequestTimeout(
                f"the request headers did not arrive within {self.limits.header_timeout_s:g} s "
                f"plus 1 s per {self.limits.min_rate:g} bytes"
            )
            self._close_with(exc)
        else:  # an idle keep-alive, a silent new connection, an endless drain
            self._close()

    def _behind(self, now: float) -> bool:
        """A body that has come slower than ``min_rate`` since its headers (after ``STALL_S``
        of grace), while the server was reading: an honest slow upload keeps up, a trickle does not."""
        if self.flow.read_paused:  # the app is not reading: the client is not to blame
            return False
        return self._bytes < (now - self._since - STALL_S) * self.limits.min_rate

    def _responding(self) -> bool:
        return self.cycle is not None and not self.cycle.response_complete

    def _close_with(self, exc: ApiError) -> None:
        self.transport.write(_raw_problem(exc))
        self._close()

    def _close(self) -> None:
        self._enter(CLOSED)
        self.transport.close()

    # -- uvicorn's protocol interface -------------------------------------------------------

    def connection_made(self, transport: Any) -> None:
        super().connection_made(transport)
        table, lim = self.table, self.limits
        if table.open >= lim.max_connections:
            victim = table.victim()
            if victim is not None:
                victim._evict()
            elif table.open >= lim.max_connections + lim.headroom:
                transport.abort()
                return
            else:
                self._over_cap = True
        table.open += 1
        self._counted = True
        self._enter(HEADERS)

    def _evict(self) -> None:
        self._uncount()
        self._close()

    def _uncount(self) -> None:
        if self._counted:
            self._counted = False
            self.table.open -= 1

    def connection_lost(self, exc: Exception | None) -> None:
        self._uncount()
        self._enter(CLOSED)
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        if self._phase == IDLE:
            self._enter(HEADERS)
        self._bytes += len(data)
        super().data_received(data)
        if self._phase == HEADERS and self._bytes > MAX_HEADER_BYTES and not self.transport.is_closing():
            self._close_with(HeadersTooLarge(f"the request line and headers are over {MAX_HEADER_BYTES} bytes"))
        elif self._phase == DRAIN and self._bytes > DRAIN_BYTES:
            self._close()

    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._message_done = False
        self._header_bytes = 0
        if self._phase not in (HEADERS, REQUEST):
            self._enter(HEADERS)

    def on_url(self, url: bytes) -> None:
        super().on_url(url)
        self._header_bytes += len(url)

    def on_header(self, name: bytes, value: bytes) -> None:
        super().on_header(name, value)
        self._header_bytes += len(name) + len(value) + 4

    def on_headers_complete(self) -> None:
        refusal = self._refusal()
        if refusal is not None:  # answered by a one-line app instead of ours; the request ends there
            app, self.app = self.app, _answer(refusal)
            try:
                super().on_headers_complete()
            finally:
                self.app = app
            if self.cycle is not None:
                self.cycle.keep_alive = False
        else:
            super().on_headers_complete()
        self._enter(REQUEST)
        if self._over_cap and self.cycle is not None:
            self.cycle.keep_alive = False  # one request over the cap, then the slot is given back

    def on_message_complete(self) -> None:
        super().on_message_complete()
        self._message_done = True
        self.table.receiving.pop(self, None)
        if self._phase == DRAIN:
            self._enter(IDLE)

    def on_response_complete(self) -> None:
        super().on_response_complete()  # starts a pipelined request, or arms uvicorn's keep-alive timer
        if self.transport.is_closing():
            return
        self._unset_keepalive_if_required()  # ours instead: uvicorn's is cancelled by any byte
        if self.pipeline or self._responding():
            self._enter(REQUEST)
        elif not self._message_done:
            self._enter(DRAIN)
        else:
            self._enter(IDLE)

    def _refusal(self) -> ApiError | None:
        """Why this request is answered by the protocol itself: headers over the bound (they
        came in one read), or a request over the cap that is not a probe."""
        if self._header_bytes > MAX_HEADER_BYTES:
            return HeadersTooLarge(f"the request line and headers are over {MAX_HEADER_BYTES} bytes")
        if self._over_cap and httptools.parse_url(self.url).path.decode("latin-1") not in PROBES:
            return TooManyConnections(
                "the server has as many connections open as it takes; retry later",
                retry_after_s=self.limits.retry_after_s,
            )
        return None


def _answer(exc: ApiError) -> Any:
    """An ASGI app that answers every request with ``exc`` as problem+json and closes."""

    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        headers = {**exc.headers, "Connection": "close"}
        await problem_response(exc.status, exc.code, exc.detail, instance=scope.get("path"), headers=headers, **exc.extra)(
            scope, receive, send
        )

    return app


def protocol_for(limits: ConnectionLimits) -> type[GuardedHttpProtocol]:
    """A protocol class for one server: these limits, and a table of its own connections."""
    return type(
        "GuardedHttpProtocol",
        (GuardedHttpProtocol,),
        {"limits": limits, "table": ConnectionTable(), "__module__": __name__},
    )


def fit_fd_limit(max_connections: int, headroom: int) -> int:
    """Raise this process's open-file soft limit toward what the cap needs (up to the hard
    limit); returns the cap that fits, lower than asked (with a warning) if the limit is short."""
    need = max_connections + headroom + FD_RESERVE
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft != resource.RLIM_INFINITY and soft < need:
        target = need if hard == resource.RLIM_INFINITY else min(need, hard)
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
            soft = target
        except (ValueError, OSError):
            pass
    if soft == resource.RLIM_INFINITY or soft >= need:
        return max_connections
    fitted = max(1, int((soft - FD_RESERVE) / 1.1))
    log.warning(
        "GRIDPLAN_MAX_CONNECTIONS=%d needs %d open files, the limit is %d: serving at most %d connections",
        max_connections, need, soft, fitted,
    )
    return fitted
