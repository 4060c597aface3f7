"""The real service plus two probe routes that differ only in the API-key check, for an
A/B of the auth overhead inside ONE server run (``python -m bench.auth_ab --port P``).

``GET /_bench/plain`` and ``GET /_bench/keyed`` run the same handler through the same
middleware; ``keyed`` also depends on :data:`~service.deps.CallerDep` (the bearer parse,
the key's SHA-256, the cached lookup) exactly as every job route does; ``two_step`` is
the same check written as before (a caller dependency on top of an ``HTTPBearer`` one),
the "before" of the change to one security dependency; ``function`` is the check as a
plain function dependency (cheapest, but FastAPI would not document the scheme). Interleaving
requests to the two measures what the check adds, free of the drift between two runs.
"""

from __future__ import annotations

import argparse
from typing import Annotated

from fastapi import Depends, FastAPI, Request, Response, Security
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from service.api.deps import CallerDep, authenticator
from service.guards.auth import Caller

__all__ = ["create_ab_app", "main"]

BODY = b'{"ok":true}'


_bearer = HTTPBearer(auto_error=False)


async def _two_step_caller(
    request: Request, _: Annotated[HTTPAuthorizationCredentials | None, Security(_bearer)] = None
) -> Caller:
    """How CallerDep was written before: a caller dependency on top of an HTTPBearer one."""
    return await authenticator(request.app).caller(request.headers.get("authorization"))


TwoStepCallerDep = Annotated[Caller, Depends(_two_step_caller)]


async def _plain_caller(request: Request) -> Caller:
    """The same check as a plain function dependency (FastAPI would not document it)."""
    return await authenticator(request.app).caller(request.headers.get("authorization"))


PlainCallerDep = Annotated[Caller, Depends(_plain_caller)]


def create_ab_app() -> FastAPI:
    from service.app import create_app

    app = create_app()

    @app.get("/_bench/plain", include_in_schema=False)
    async def plain() -> Response:
        return Response(BODY, media_type="application/json")

    @app.get("/_bench/keyed", include_in_schema=False)
    async def keyed(caller: CallerDep) -> Response:
        return Response(BODY, media_type="application/json")

    @app.get("/_bench/function", include_in_schema=False)
    async def function(caller: PlainCallerDep) -> Response:
        return Response(BODY, media_type="application/json")

    @app.get("/_bench/two_step", include_in_schema=False)
    async def two_step(caller: TwoStepCallerDep) -> Response:
        return Response(BODY, media_type="application/json")

    return app


def main() -> None:
    import uvicorn

    from service.logs import log_config
    from service.settings import get_settings
    from service.storage import migrate

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--port", type=int, required=True)
    port = ap.parse_args().port
    settings = get_settings()
    migrate.upgrade(settings.database_url)
    uvicorn.run(
        "bench.auth_ab:create_ab_app",
        factory=True,
        host="127.0.0.1",
        port=port,
        log_level=settings.log_level,
        log_config=log_config(settings.log_level, settings.log_format),
        access_log=settings.access_log,
    )


if __name__ == "__main__":
    main()
