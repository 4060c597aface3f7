"""Browsers on other sites: CORS off unless allowed, and no cross-site form posts.

CORS only governs what a page may *read*. A page on any site can still make a visitor's
browser *send* a "simple" request (a form post: multipart, url-encoded or text/plain)
without a preflight, and ``POST /maps/upload`` and ``POST /scen`` take multipart forms.
So :class:`OriginGuard` refuses every state-changing request whose ``Origin`` header
names another site (403 ``cross_origin_forbidden``) unless that origin is in
``GRIDPLAN_CORS_ORIGINS``. Requests without ``Origin`` (curl, httpx, robots, same-origin
GETs) and same-origin requests (the viewer) pass, so nothing changes for them.
"""

from __future__ import annotations

from collections.abc import Sequence

from fastapi import FastAPI
from starlette.middleware.cors import CORSMiddleware
from starlette.types import ASGIApp, Receive, Scope, Send

from ..api.problems import problem_response

__all__ = ["SAFE_METHODS", "OriginGuard", "install_origin_policy"]

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS", "TRACE"})


class OriginGuard:
    """403 for an unsafe method whose ``Origin`` is neither this server nor allowed."""

    def __init__(self, app: ASGIApp, allowed: Sequence[str] = ()) -> None:
        self.app = app
        self.allowed = frozenset(o.lower() for o in allowed)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] not in SAFE_METHODS:
            headers = dict(scope["headers"])
            origin = headers.get(b"origin")
            if origin is not None and not self._permitted(origin.decode("latin-1").lower(), headers):
                resp = problem_response(
                    403,
                    "cross_origin_forbidden",
                    "this request comes from a page on another site; its origin is not in GRIDPLAN_CORS_ORIGINS",
                    instance=scope.get("path"),
                )
                await resp(scope, receive, send)
                return
        await self.app(scope, receive, send)

    def _permitted(self, origin: str, headers: dict[bytes, bytes]) -> bool:
        if origin in self.allowed:
            return True
        scheme, sep, netloc = origin.partition("://")
        host = headers.get(b"host", b"").decode("latin-1").lower()
        # Same origin: the page was served by this host (scheme aside: a TLS proxy may sit in front).
        return bool(sep) and scheme in ("http", "https") and netloc == host != ""


def install_origin_policy(app: FastAPI, origins: Sequence[str]) -> None:
    """The guard, and (only when ``origins`` is not empty) CORS for exactly those origins."""
    app.add_middleware(OriginGuard, allowed=list(origins))
    if origins:  # added last, so it runs first and answers preflights
        app.add_middleware(
            CORSMiddleware,
            allow_origins=list(origins),
            allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["Content-Type", "Authorization", "Idempotency-Key", "If-None-Match"],
            expose_headers=["ETag", "Location", "Retry-After", "X-Cache", "X-Request-ID"],
            max_age=600,
        )
