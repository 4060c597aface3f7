"""A lean HTTP/1.1 keep-alive client for load generation, on asyncio streams (and on a blocking socket).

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
import socket
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

__all__ = ["BlockingRawClient", "RawClient", "RawResponse", "TransportError"]


class TransportError(Exception):
    """The connection broke or the answer was not HTTP/1.1 with a Content-Length."""


@dataclass(frozen=True)
class RawResponse:
    status_code: int
    content: bytes

    def json(self) -> Any:
        return json.loads(self.content)


def _head(method: str, path: str, host: str, body: bytes) -> bytes:
    return (
        f"{method} {path} HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\n"
        f"Content-Length: {len(body)}\r\n\r\n"
    ).encode()


def _parse_head(head: bytes) -> tuple[int, int | None, bool]:
    """Status, Content-Length (None if absent) and whether the server closes the connection."""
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
    return status, length, close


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
        head = _head("POST", path, self.host, body)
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
        status, length, close = _parse_head(head)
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


class BlockingRawClient:
    """The same lean exchange on a blocking socket, for a bench that times one request at a
    time from plain code (``PATCH`` as well as ``POST``); reconnects when the server closed."""

    def __init__(self, base_url: str, timeout_s: float) -> None:
        u = urlsplit(base_url)
        self.host, self.port = u.hostname or "127.0.0.1", u.port or 80
        self.timeout_s = timeout_s
        self._sock: socket.socket | None = None
        self._buf = b""

    def request(self, method: str, path: str, payload: Any) -> RawResponse:
        body = json.dumps(payload, separators=(",", ":")).encode()
        request = _head(method, path, self.host, body) + body
        for attempt in (0, 1):
            reused = self._sock is not None
            try:
                return self._exchange(request)
            except (OSError, ValueError) as exc:
                self.close()
                if attempt or not reused:  # a kept-alive connection the server had closed: once more, fresh
                    raise TransportError(repr(exc)) from exc
        raise AssertionError("unreachable")

    def _exchange(self, request: bytes) -> RawResponse:
        if self._sock is None:
            self._sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._buf = b""
        self._sock.sendall(request)
        while b"\r\n\r\n" not in self._buf:
            self._read()
        head, _, self._buf = self._buf.partition(b"\r\n\r\n")
        status, length, close = _parse_head(head)
        if length is None:
            raise ValueError("no Content-Length in the answer")
        while len(self._buf) < length:
            self._read()
        content, self._buf = self._buf[:length], self._buf[length:]
        if close:
            self.close()
        return RawResponse(status, content)

    def _read(self) -> None:
        assert self._sock is not None
        chunk = self._sock.recv(65536)
        if not chunk:
            raise ValueError("the server closed the connection")
        self._buf += chunk

    def close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()
