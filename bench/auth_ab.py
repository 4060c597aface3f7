"""The real service plus two probe routes that differ only in the API-key check, for an
A/B of the auth overhead inside ONE server run (``python -m bench.auth_ab --port P``).

``GET /_bench/plain`` and ``GET /_bench/keyed`` run the same handler through the same
middleware; ``keyed`` also depends on :data:`~service.deps.CallerDep` (the bearer parse,
the key's SHA-256, the cached lookup) exactly as every job route does; ``direct`` calls
the authenticator from one plain dependency (what the ``HTTPBearer`` layer costs). Interleaving
requests to the two measures what the check adds, free of the drift between two runs.
"""

from __future__ import annotations

import argparse
from typing import Annotated

from fastapi import Depends, FastAPI, Request, Response

from service.auth import Caller
from service.deps import CallerDep, authenticator

__all__ = ["create_ab_app", "main"]

BODY = b'{"ok":true}'


async def _direct_caller(request: Request) -> Caller:
    """CallerDep without its HTTPBearer sub-dependency (which is there for the OpenAPI document)."""
    return await authenticator(request.app).caller(request.headers.get("authorization"))


DirectCallerDep = Annotated[Caller, Depends(_direct_caller)]


def create_ab_app() -> FastAPI:
    from service.app import create_app

    app = create_app()

    @app.get("/_bench/plain", include_in_schema=False)
    async def plain() -> Response:
        return Response(BODY, media_type="application/json")

    @app.get("/_bench/keyed", include_in_schema=False)
    async def keyed(caller: CallerDep) -> Response:
        return Response(BODY, media_type="application/json")

    @app.get("/_bench/direct", include_in_schema=False)
    async def direct(caller: DirectCallerDep) -> Response:
        return Response(BODY, media_type="application/json")

    return app


def main() -> None:
    import uvicorn

    from service import migrate
    from service.logs import log_config
    from service.settings import get_settings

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
