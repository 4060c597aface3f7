"""Request bodies within bounds: 413 ``body_too_large`` over ``max_bytes``, 408 ``request_timeout``
when a body stalls for ``timeout_s``.

Pure ASGI (no BaseHTTPMiddleware): a declared Content-Length over the limit is refused
before the app runs; a chunked body is counted as it arrives. Before a 413 goes out, the
rest of the body is read and dropped (up to ``DRAIN_BYTES``): a server that answers and
closes while the client is still sending makes the client's kernel reset the connection,
and the client then reports a broken pipe instead of the 413. A client that sent
``Expect: 100-continue`` has sent nothing yet and gets its 413 at once.

Each read of the body must bring data within ``timeout_s`` (as nginx's
``client_body_timeout``), so a client that declares a length and sends less no longer
holds a connection (and a task) for ever.
"""

from __future__ import annotations

import asyncio
from typing import Any

from fastapi import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from ..api.problems import problem_response

__all__ = ["DRAIN_BYTES", "BodyLimit"]

DRAIN_BYTES = 64 * 1024 * 1024
"""Most body bytes read and dropped to deliver a 413 cleanly; past it the connection is closed."""

CLOSE = {"Connection": "close"}


class BodyLimit:
    def __init__(self, app: ASGIApp, max_bytes: int, timeout_s: float = 30.0) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.timeout_s = timeout_s

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope["headers"])
        declared = _int(headers.get(b"content-length"))
        if declared is not None and declared > self.max_bytes:
            drained = False
            if b"100-continue" not in headers.get(b"expect", b"").lower() and declared <= DRAIN_BYTES:
                drained = await self._drain(receive, 0)
            resp = problem_response(
                413,
                "body_too_large",
                self._detail(),
                instance=scope.get("path"),
                headers=None if drained else CLOSE,
            )
            await resp(scope, receive, send)
            return
        seen = 0
        complete = False

        async def bounded_receive() -> Message:
            nonlocal seen, complete
            if complete:  # the body is in: what is left is waiting for a disconnect
                return await receive()
            message: dict[str, Any] = dict(await self._next(receive))
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                complete = not message.get("more_body", False)
                if seen > self.max_bytes:
                    drained = complete or await self._drain(receive, seen)
                    raise HTTPException(413, self._detail(), headers=None if drained else CLOSE)
            return message  # type: ignore[return-value]

        await self.app(scope, bounded_receive, send)

    async def _next(self, receive: Receive) -> Message:
        """The next body message, or 408 when none comes within the timeout."""
        try:
            return await asyncio.wait_for(receive(), self.timeout_s)
        except TimeoutError:
            raise HTTPException(
                408, f"the request body stalled for more than {self.timeout_s:g} s", headers=CLOSE
            ) from None

    async def _drain(self, receive: Receive, seen: int) -> bool:
        """Read and drop the rest of the body; True when all of it was read."""
        while seen <= DRAIN_BYTES:
            try:
                message = await asyncio.wait_for(receive(), self.timeout_s)
            except TimeoutError:
                return False
            if message["type"] != "http.request":
                return False
            seen += len(message.get("body", b""))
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
