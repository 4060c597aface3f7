"""The real service plus two probe routes that differ only in the API-key check, for an
A/B of the auth overhead inside ONE server run (``python -m bench.auth_ab --port P``).

``GET /_bench/plain`` and ``GET /_bench/keyed`` run the same handler through the same
middleware; ``keyed`` also depends on :data:`~service.api.deps.CallerDep`, so the key check
(:mod:`service.guards.keycheck`: the bearer parse, the key's checksum or shape, its SHA-256,
the in-memory set of live keys) runs for it exactly as for every job route, while ``plain``
is a public path the check lets through. Interleaving requests to the two measures what
the check adds, free of the drift between two runs.
"""

from __future__ import annotations

import argparse

from fastapi import FastAPI, Response

from service.api.deps import CallerDep

__all__ = ["create_ab_app", "main"]

BODY = b'{"ok":true}'


def create_ab_app() -> FastAPI:
    from service.app import create_app

    app = create_app()

    @app.get("/_bench/plain", include_in_schema=False)
    async def plain() -> Response:
        return Response(BODY, media_type="application/json")

    @app.get("/_bench/keyed", include_in_schema=False)
    async def keyed(caller: CallerDep) -> Response:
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
