"""A lean HTTP/1.1 keep-alive client for load generation, on asyncio streams.

The load generator shares the machine's two cores with the service it measures. An
``httpx.AsyncClient`` costs about 3 ms of CPU a request here, more than the server
spends on an A* plan, so with it the bench measures mostly its own client. This one
writes a request and parses the status line, ``Content-Length`` and body, nothing
else (about 0.2 ms a request), like the raw clients of wrk or h2load. It speaks only
to our own server: no chunked bodies, no redirects, no TLS.
"""

from __future__ import annotations

import asyncio
import json
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

__all__ = ["RawClient", "RawResponse", "TransportError"]


class TransportError(Exception):
    """The connection broke or the answer was not HTTP/1.1 with a Content-Length."""


@dataclass(frozen=True)
class RawResponse:
    status_code: int
    content: bytes

    def json(self) -> Any:
        return json.loads(self.content)


class RawClient:
    """One keep-alive connection; ``post_json`` reconnects once if the server closed it."""

    def __init__(self, base_url: str, timeout_s: float) -> None:
        u = urlsplit(base_url)
        self.host, self.port = u.hostname or "127.0.0.1", u.port or 80
        self.timeout_s = timeout_s
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None

    async def post_json(self, path: str, payload: Any) -> RawResponse:
        body = json.dumps(payload, separators=(",", ":")).encode()
        head = (
            f"POST {path} HTTP/1.1\r\nHost: {self.host}\r\nContent-Type: application/json\r\n"
            f"Content-Length: {len(body)}\r\n\r\n"
        ).encode()
        try:
            return await asyncio.wait_for(self._exchange(head + body), self.timeout_s)
        except (TimeoutError, OSError, asyncio.IncompleteReadError, ValueError) as exc:
            await self.aclose()
            raise TransportError(repr(exc)) from exc

    async def _exchange(self, request: bytes) -> RawResponse:
        if self._writer is None or self._writer.is_closing():
            self._reader, self._writer = await asyncio.open_connection(self.host, self.port)
        assert self._reader is not None
        self._writer.write(request)
        head = await self._reader.readuntil(b"\r\n\r\n")
        lines = head.split(b"\r\n")
        status = int(lines[0].split(b" ", 2)[1])
        length, close = None, False
        for line in lines[1:]:
            name, _, value = line.partition(b":")
            name = name.strip().lower()
            if name == b"content-length":
                length = int(value)
            elif name == b"connection" and value.strip().lower() == b"close":
                close = True
        if length is None:
            raise ValueError("no Content-Length in the answer")
        content = await self._reader.readexactly(length)
        if close:
            await self.aclose()
        return RawResponse(status, content)

    async def aclose(self) -> None:
        w, self._writer, self._reader = self._writer, None, None
        if w is not None:
            w.close()
            try:
                await w.wait_closed()
            except OSError:
                pass
