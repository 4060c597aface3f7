"""Accept ``Content-Encoding: gzip`` request bodies, inflated as they are read (pure ASGI).

A warehouse map as OccupancyGrid JSON is megabytes of ``0,`` that gzip shrinks fifty
times, so clients may compress ``POST /maps`` and ``POST /plan``. The app's ``receive``
hands out the body inflated in pieces of at most :data:`PIECE` bytes, each inflated in a
thread (zlib lets go of the GIL), so a bomb neither stalls the event loop nor sits in
memory whole: whoever reads the body (:mod:`service.api.bodyroute` for JSON) stops it as
soon as it knows enough. Past ``max_bytes`` inflated, reading fails with 413
``body_too_large``; a broken stream with 400 ``malformed_body``; both after the rest of the
compressed body has been read and dropped, so the client sees the answer rather than a
broken pipe. The compressed size on the wire is still bounded by :mod:`service.guards.bodylimit`,
which sits outside this middleware.
"""

from __future__ import annotations

import zlib
from typing import Any

from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from ..api.problems import problem_response
from ..errors import ApiError, BodyTooLarge, MalformedBody, UnsupportedContentEncoding

__all__ = ["PIECE", "GzipRequest", "discard"]

PIECE = 1 << 20
"""Most inflated bytes handed to the app at a time (and inflated by one thread call)."""


class GzipRequest:
    """Inflate gzip request bodies to at most ``max_bytes``; other encodings are 415."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        encoding = b""
        for name, value in scope["headers"]:
            if name == b"content-encoding":
                encoding = value.strip().lower()
        if encoding in (b"", b"identity"):
            await self.app(scope, receive, send)
            return
        if encoding not in (b"gzip", b"x-gzip"):
            await discard(receive)
            exc = UnsupportedContentEncoding(f"Content-Encoding {encoding.decode('latin-1')!r}: only gzip")
            await problem_response(exc.status, exc.code, exc.detail, instance=scope.get("path"))(scope, receive, send)
            return
        headers = [(k, v) for k, v in scope["headers"] if k not in (b"content-encoding", b"content-length")]
        await self.app({**scope, "headers": headers}, Inflating(receive, self.max_bytes), send)


class Inflating:
    """The app's ``receive``: the body inflated, piece by piece; refusals raise :class:`ApiError`."""

    def __init__(self, receive: Receive, max_bytes: int) -> None:
        self.receive = receive
        self.max_bytes = max_bytes
        self.inflater = zlib.decompressobj(wbits=16 + zlib.MAX_WBITS)
        self.pending = b""  # compressed bytes not inflated yet
        self.more = True  # the wire body goes on
        self.size = 0
        self.ended = False

    async def __call__(self) -> Message:
        if self.ended:  # the body is in: what is left is waiting for a disconnect
            return await self.receive()
        try:
            while True:
                if self.pending:
                    piece = await run_in_threadpool(self._inflate)
                    if piece:
                        return {"type": "http.request", "body": piece, "more_body": True}
                    continue
                if not self.more:
                    if not self.inflater.eof:
                        raise MalformedBody("the gzip body ends before its stream does")
                    self.ended = True
                    return {"type": "http.request", "body": b"", "more_body": False}
                message: dict[str, Any] = dict(await self.receive())
                if message["type"] != "http.request":
                    return message
                self.more = bool(message.get("more_body", False))
                self.pending = message.get("body", b"")
        except ApiError:
            await self.discard()
            raise

    def _inflate(self) -> bytes:
        """Up to :data:`PIECE` bytes of the pending input inflated (in a thread)."""
        try:
            out = self.inflater.decompress(self.pending, PIECE)
        except zlib.error as exc:
            raise MalformedBody(f"the gzip body is not valid: {exc}") from None
        self.pending = self.inflater.unconsumed_tail
        if self.inflater.eof and self.inflater.unused_data.strip():
            raise MalformedBody("data after the end of the gzip stream")
        self.size += len(out)
        if self.size > self.max_bytes:
            raise BodyTooLarge(
                f"the request body inflates to more than the limit of {self.max_bytes} bytes",
                details={"limit": self.max_bytes},
            )
        return out

    async def discard(self) -> None:
        """Read the rest of the compressed body and drop it, without inflating it."""
        self.pending = b""
        if self.more:
            self.more = False
            await discard(self.receive)
        self.ended = True


async def discard(receive: Receive) -> None:
    """Read the rest of a request body and drop it (so the answer is not a reset). A gzip
    body (:class:`Inflating`) is dropped compressed; the wire limit stops a long one."""
    skip = getattr(receive, "discard", None)
    if skip is not None:
        await skip()
        return
    try:
        while True:
            message = await receive()
            if message["type"] != "http.request" or not message.get("more_body", False):
                return
    except HTTPException:  # bodylimit.py: past the wire limit (it has drained what it could)
        return
