"""Refuse request bodies over ``max_body_bytes`` (413 ``body_too_large``) before parsing.

Pure ASGI (no BaseHTTPMiddleware): a declared Content-Length over the limit is refused
at once; a chunked body is counted as it arrives.
"""

from __future__ import annotations

from typing import Any

from fastapi import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .errors import problem_response

__all__ = ["BodyLimit"]


class BodyLimit:
    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for name, value in scope["headers"]:
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = -1
                if declared > self.max_bytes:
                    resp = problem_response(
                        413,
                        "body_too_large",
                        self._detail(),
                        instance=scope.get("path"),
                    )
                    await resp(scope, receive, send)
                    return
                break
        seen = 0
        limit = self.max_bytes

        async def counted() -> Message:
            nonlocal seen
            message: dict[str, Any] = dict(await receive())
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise HTTPException(413, self._detail())
            return message  # type: ignore[return-value]

        await self.app(scope, counted, send)

    def _detail(self) -> str:
        return f"the request body is larger than the limit of {self.max_bytes} bytes"
