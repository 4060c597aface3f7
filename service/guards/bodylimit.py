"""Request bodies within bounds: 413 ``body_too_large`` over ``max_bytes``, 408 ``request_timeout``
when a body comes too slowly.

Pure ASGI (no BaseHTTPMiddleware): a declared Content-Length over the limit is refused
before the app runs; a chunked body is counted as it arrives. Before a 413 goes out, the
rest of the body is read and dropped (up to ``DRAIN_BYTES``): a server that answers and
closes while the client is still sending makes the client's kernel reset the connection,
and the client then reports a broken pipe instead of the 413. A client that sent
``Expect: 100-continue`` has sent nothing yet and gets its 413 at once.

The body must arrive within ``timeout_s`` plus one second per ``min_rate`` bytes received
(Apache mod_reqtimeout's ``body=20,MinRate=500``), counting only the time spent waiting
for the client: a 30 MB map sent at 100 kB/s gets its 5 minutes, a client that declares
a length and trickles a byte every few seconds gets 408 after about ``timeout_s``, and so does
one that goes silent for ``timeout_s`` whatever it sent before. (An
idle timeout between chunks, as nginx's ``client_body_timeout``, never trips on such a
trickle.) The drain before a 413 is held to the same rule. Each request's allowance is stretched
by a random 0-50 % (never shortened), so that bodies started together by a flood do not all
time out in the same second.
"""

from __future__ import annotations

import asyncio
import random
import time
from typing import Any

from fastapi import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from ..api.problems import problem_response

__all__ = ["DRAIN_BYTES", "BodyLimit"]

JITTER = 0.5
"""As in :mod:`service.guards.connections`: allowances are stretched, never shortened."""
DRAIN_BYTES = 64 * 1024 * 1024
"""Most body bytes read and dropped to deliver a 413 cleanly; past it the connection is closed."""

CLOSE = {"Connection": "close"}


class _Clock:
    """How long one request has waited for its body, against what it has been allowed."""

    __slots__ = ("min_rate", "seen", "timeout_s", "waited")

    def __init__(self, timeout_s: float, min_rate: float) -> None:
        # stretched by a random 0-50 %, so that bodies started together do not all time out together
        self.timeout_s, self.min_rate = timeout_s * (1.0 + random.random() * JITTER), min_rate
        self.seen = 0
        self.waited = 0.0

    def left(self) -> float:
        return self.timeout_s + self.seen / self.min_rate - self.waited

    async def next(self, receive: Receive) -> Message:
        """The next message, or TimeoutError once the allowance is spent."""
        t0 = time.monotonic()
        try:
            # never one wait longer than timeout_s either: a client that sent much and then stalls
            # (a drain after a refusal, say) is not owed the seconds its earlier bytes earned
            async with asyncio.timeout(max(0.0, min(self.left(), self.timeout_s))):  # lighter than wait_for
                message = await receive()
        finally:
            self.waited += time.monotonic() - t0
        if message["type"] == "http.request":
            self.seen += len(message.get("body", b""))
        return message


class BodyLimit:
    def __init__(self, app: ASGIApp, max_bytes: int, timeout_s: float = 30.0, min_rate: float = 500.0) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.timeout_s = timeout_s
        self.min_rate = min_rate

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope["headers"])
        declared = _int(headers.get(b"content-length"))
        clock = _Clock(self.timeout_s, self.min_rate)
        if declared is not None and declared > self.max_bytes:
            drained = False
            if b"100-continue" not in headers.get(b"expect", b"").lower() and declared <= DRAIN_BYTES:
                drained = await self._drain(receive, clock)
            resp = problem_response(
                413,
                "body_too_large",
                self._detail(),
                instance=scope.get("path"),
                headers=None if drained else CLOSE,
            )
            await resp(scope, receive, send)
            return
        complete = False

        async def bounded_receive() -> Message:
            nonlocal complete
            if complete:  # the body is in: what is left is waiting for a disconnect
                return await receive()
            message: dict[str, Any] = dict(await self._next(receive, clock))
            if message["type"] == "http.request":
                complete = not message.get("more_body", False)
                if clock.seen > self.max_bytes:
                    drained = complete or await self._drain(receive, clock)
                    raise HTTPException(413, self._detail(), headers=None if drained else CLOSE)
            return message

        await self.app(scope, bounded_receive, send)

    async def _next(self, receive: Receive, clock: _Clock) -> Message:
        """The next body message, or 408 once the body is later than its allowance."""
        try:
            return await clock.next(receive)
        except TimeoutError:
            raise HTTPException(
                408,
                f"the request body came slower than {self.timeout_s:g} s plus 1 s per {self.min_rate:g} bytes",
                headers=CLOSE,
            ) from None

    async def _drain(self, receive: Receive, clock: _Clock) -> bool:
        """Read and drop the rest of the body; True when all of it was read."""
        while clock.seen <= DRAIN_BYTES:
            try:
                message = await clock.next(receive)
            except TimeoutError:
                return False
            if message["type"] != "http.request":
                return False
            if not message.get("more_body", False):
                return True
        return False

    def _detail(self) -> str:
        return f"the request body is larger than the limit of {self.max_bytes} bytes"


def _int(value: bytes | None) -> int | None:
    try:
        return None if value is None else int(value)
    except ValueError:
        return None
