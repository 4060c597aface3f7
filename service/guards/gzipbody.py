"""Accept ``Content-Encoding: gzip`` request bodies, inflated under a bound (pure ASGI).

A warehouse map as OccupancyGrid JSON is megabytes of ``0,`` that gzip shrinks fifty
times, so clients may compress ``POST /maps`` and ``POST /plan``. Inflation stops at
``max_bytes``: a gzip bomb is refused with 413 ``body_too_large`` before any route runs
(so nothing is stored), after the rest of the compressed body has been read, so the
client sees the answer rather than a broken pipe. The compressed size on the wire is
still bounded by :mod:`service.bodylimit`, which sits outside this middleware.
"""

from __future__ import annotations

import zlib
from typing import Any

from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from ..api.problems import problem_response

__all__ = ["GzipRequest"]

_CHUNK = 1 << 20


class _Refused(Exception):
    def __init__(self, status: int, code: str, detail: str) -> None:
        super().__init__(detail)
        self.status, self.code, self.detail = status, code, detail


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
        try:
            if encoding not in (b"gzip", b"x-gzip"):
                await _drain(receive)
                raise _Refused(
                    415, "unsupported_content_encoding", f"Content-Encoding {encoding.decode('latin-1')!r}: only gzip"
                )
            body = await self._inflate(receive)
        except _Refused as exc:
            await problem_response(exc.status, exc.code, exc.detail, instance=scope.get("path"))(scope, receive, send)
            return
        except HTTPException as exc:  # the wire-size limit (bodylimit.py) fired while we read
            detail = exc.detail if isinstance(exc.detail, str) else "the request body is too large"
            await problem_response(exc.status_code, "body_too_large", detail, instance=scope.get("path"))(
                scope, receive, send
            )
            return
        headers = [(k, v) for k, v in scope["headers"] if k not in (b"content-encoding", b"content-length")]
        headers.append((b"content-length", str(len(body)).encode()))
        sent = False

        async def inflated() -> Message:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()  # http.disconnect

        await self.app({**scope, "headers": headers}, inflated, send)

    async def _inflate(self, receive: Receive) -> bytes:
        """The whole body inflated; ``_Refused`` past ``max_bytes`` or for a broken stream."""
        inflater = zlib.decompressobj(wbits=16 + zlib.MAX_WBITS)
        out: list[bytes] = []
        size = 0
        more = True
        while more:
            message: dict[str, Any] = dict(await receive())
            if message["type"] != "http.request":
                raise _Refused(400, "malformed_body", "the client disconnected before the body ended")
            more = bool(message.get("more_body", False))
            data = message.get("body", b"")
            while data:
                try:
                    chunk = inflater.decompress(data, _CHUNK)
                except zlib.error as exc:
                    if more:
                        await _drain(receive)
                    raise _Refused(400, "malformed_body", f"the gzip body is not valid: {exc}") from None
                size += len(chunk)
                if size > self.max_bytes:
                    if more:
                        await _drain(receive)
                    raise _Refused(
                        413,
                        "body_too_large",
                        f"the request body inflates to more than the limit of {self.max_bytes} bytes",
                    )
                out.append(chunk)
                data = inflater.unconsumed_tail
            if inflater.eof and inflater.unused_data.strip():
                if more:
                    await _drain(receive)
                raise _Refused(400, "malformed_body", "data after the end of the gzip stream")
        if not inflater.eof:
            raise _Refused(400, "malformed_body", "the gzip body ends before its stream does")
        return b"".join(out)


async def _drain(receive: Receive) -> None:
    """Read the rest of the request body and drop it (so the answer is not a reset)."""
    while True:
        message = await receive()
        if message["type"] != "http.request" or not message.get("more_body", False):
            return
