"""Browsers on other sites: CORS off unless allowed, and no cross-site form posts.

CORS only governs what a page may *read*. A page on any site can still make a visitor's
browser *send* a "simple" request (a form post: multipart, url-encoded or text/plain)
without a preflight, and ``POST /maps/upload`` and ``POST /scen`` take multipart forms.
So :class:`OriginGuard` refuses every state-changing request whose ``Origin`` header
names another site (403 ``cross_origin_forbidden``) unless that origin is in
``GRIDPLAN_CORS_ORIGINS``. Requests without ``Origin`` (curl, httpx, robots, same-origin
GETs) and same-origin requests (the viewer) pass, so nothing changes for them.

Same origin means the same scheme, host and port (RFC 6454): the request's own scheme
(``https`` behind a proxy whose ``X-Forwarded-Proto`` uvicorn trusts) and its ``Host``
header, default ports filled in. ``https://localhost`` is another origin than the
plain-http server on ``localhost``; a proxy that rewrites ``Host`` or the scheme needs
its public origin listed in ``GRIDPLAN_CORS_ORIGINS``.
"""

from __future__ import annotations

from collections.abc import Sequence

from fastapi import FastAPI
from starlette.middleware.cors import CORSMiddleware
from starlette.types import ASGIApp, Receive, Scope, Send

from ..api.problems import problem_response
from .hosts import split_host

__all__ = ["SAFE_METHODS", "OriginGuard", "install_origin_policy", "same_origin"]

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS", "TRACE"})
DEFAULT_PORTS = {"http": 80, "https": 443}


def same_origin(origin: str, scheme: str, host: str) -> bool:
    """Is ``origin`` (``scheme://host[:port]``) the origin of a request made with ``scheme`` to ``Host: host``?"""
    o_scheme, sep, netloc = origin.lower().partition("://")
    if not sep or o_scheme not in DEFAULT_PORTS or scheme not in DEFAULT_PORTS or not host:
        return False
    o_name, o_port = split_host(netloc)
    h_name, h_port = split_host(host)
    return (
        o_scheme == scheme
        and o_name == h_name != ""
        and (o_port or DEFAULT_PORTS[o_scheme]) == (h_port or DEFAULT_PORTS[scheme])
    )


class OriginGuard:
    """403 for an unsafe method whose ``Origin`` is neither this server nor allowed."""

    def __init__(self, app: ASGIApp, allowed: Sequence[str] = ()) -> None:
        self.app = app
        self.allowed = frozenset(o.lower() for o in allowed)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] not in SAFE_METHODS:
            headers = dict(scope["headers"])
            origin = headers.get(b"origin")
            if origin is not None and not self._permitted(origin.decode("latin-1").lower(), scope, headers):
                resp = problem_response(
                    403,
                    "cross_origin_forbidden",
                    "this request comes from a page on another site; its origin is not in GRIDPLAN_CORS_ORIGINS",
                    instance=scope.get("path"),
                )
                await resp(scope, receive, send)
                return
        await self.app(scope, receive, send)

    def _permitted(self, origin: str, scope: Scope, headers: dict[bytes, bytes]) -> bool:
        if origin in self.allowed:
            return True
        host = headers.get(b"host", b"").decode("latin-1")
        return same_origin(origin, scope.get("scheme", "http"), host)


def install_origin_policy(app: FastAPI, origins: Sequence[str]) -> None:
    """The guard, and (only when ``origins`` is not empty) CORS for exactly those origins."""
    app.add_middleware(OriginGuard, allowed=list(origins))
    if origins:  # added last, so it runs first and answers preflights
        app.add_middleware(
            CORSMiddleware,
            allow_origins=list(origins),
            allow_methods=["GET", "POST", "PATCH", "DELETE"],
            allow_headers=["Content-Type", "Authorization", "Idempotency-Key", "If-None-Match"],
            expose_headers=["ETag", "Location", "Retry-After", "X-Cache", "X-Request-ID"],
            max_age=600,
        )
