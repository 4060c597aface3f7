"""The ``Host`` allow-list: no answers to names this service does not go by (DNS rebinding).

A page on ``evil.example`` can point its own name at 127.0.0.1 and then talk to a
loopback-only gridplan as its own origin: every request then carries
``Host: evil.example:PORT``. So a request whose Host names neither an allowed name
(``GRIDPLAN_ALLOWED_HOSTS``) nor an IP address nor ``localhost`` is refused with
``400 host_not_allowed`` before anything else runs. IP addresses are always accepted: a
rebinding page needs a DNS name it controls, and a page whose origin is an IP address
was served from that address. The probes (``/healthz``, ``/readyz``) answer whatever Host
they get, since load balancers and orchestrators probe with names of their own, and they
change nothing and read no job. This is Starlette's ``TrustedHostMiddleware`` with
problem+json, IPv6 literals and those exceptions (Starlette's splits ``[::1]:8000`` at
its first colon).
"""

from __future__ import annotations

import ipaddress
from collections.abc import Sequence

from starlette.types import ASGIApp, Receive, Scope, Send

from ..api.problems import problem_response
from ..errors import HostNotAllowed

__all__ = ["PROBES", "HostGuard", "host_name", "split_host"]

PROBES = frozenset({"/healthz", "/readyz"})
LOOPBACK_NAMES = frozenset({"localhost", "localhost.localdomain"})


def split_host(value: str) -> tuple[str, int | None]:
    """``(name, port)`` of a Host header (or an origin's netloc): lower case, brackets and a
    trailing dot dropped; port None when absent or not a number."""
    value = value.strip().lower()
    port: int | None = None
    if value.startswith("["):
        name, _, rest = value[1:].partition("]")
        if rest.startswith(":") and rest[1:].isdigit():
            port = int(rest[1:])
    elif value.count(":") == 1:
        name, _, p = value.partition(":")
        port = int(p) if p.isdigit() else None
    else:
        name = value  # a name, or a bare IPv6 address
    return name.rstrip("."), port


def host_name(value: str) -> str:
    return split_host(value)[0]


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


class HostGuard:
    """400 ``host_not_allowed`` for a Host that is not an IP address, ``localhost`` or an allowed name."""

    def __init__(self, app: ASGIApp, allowed: Sequence[str] = ()) -> None:
        self.app = app
        names = [a.strip().lower().rstrip(".") for a in allowed if a.strip()]
        self.any = "*" in names
        self.exact = frozenset(n for n in names if not n.startswith("*."))
        self.suffixes = tuple(n[1:] for n in names if n.startswith("*."))  # ".example.com"

    def allows(self, host_header: str) -> bool:
        name = host_name(host_header)
        return (
            self.any
            or name in self.exact
            or name in LOOPBACK_NAMES
            or name.endswith(self.suffixes)
            or _is_ip(name)
        )

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and not self.any and scope["path"] not in PROBES:
            host = None
            for name, value in scope["headers"]:
                if name == b"host":
                    host = value.decode("latin-1")
                    break
            # no Host at all (HTTP/1.0 scripts): no browser sends that, so no rebinding either
            if host is not None and not self.allows(host):
                exc = HostNotAllowed(
                    f"this server does not answer to the host {host_name(host)[:100]!r}: "
                    "list it in GRIDPLAN_ALLOWED_HOSTS"
                )
                resp = problem_response(exc.status, exc.code, exc.detail, instance=scope.get("path"))
                await resp(scope, receive, send)
                return
        await self.app(scope, receive, send)
