"""FastAPI dependencies as ``Annotated`` aliases, so routes read like plain functions.

They are ``async`` on purpose: FastAPI runs plain ``def`` dependencies in a thread,
which would cost a thread hop per dependency on the hot path.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any

from fastapi import Depends, Header, Request, Security
from fastapi.dependencies.models import Dependant
from fastapi.security import HTTPBearer
from starlette.routing import BaseRoute

from ..errors import Unauthorized
from ..guards.auth import Caller
from ..guards.idempotency import KEY_PATTERN, MAX_KEY_CHARS
from ..jobs.dispatch import Dispatcher
from ..jobs.service import JobService
from ..maps.catalog import Catalog
from ..settings import Settings
from ..state import AppState
from ..storage.writer import Store

__all__ = [
    "KEY_SCHEME",
    "CallerDep",
    "CatalogDep",
    "DispatcherDep",
    "IdemHeader",
    "JobsDep",
    "SettingsDep",
    "StateDep",
    "StoreDep",
    "flat_routes",
    "route_needs_key",
]


async def _state(request: Request) -> AppState:
    return request.app.state.gridplan


async def _settings(request: Request) -> Settings:
    return request.app.state.gridplan.settings


async def _store(request: Request) -> Store:
    return request.app.state.gridplan.store


async def _catalog(request: Request) -> Catalog:
    return request.app.state.gridplan.catalog


async def _jobs(request: Request) -> JobService:
    return request.app.state.gridplan.jobs


async def _dispatcher(request: Request) -> Dispatcher:
    return request.app.state.gridplan.dispatcher


StateDep = Annotated[AppState, Depends(_state)]
SettingsDep = Annotated[Settings, Depends(_settings)]
StoreDep = Annotated[Store, Depends(_store)]
CatalogDep = Annotated[Catalog, Depends(_catalog)]
DispatcherDep = Annotated[Dispatcher, Depends(_dispatcher)]
JobsDep = Annotated[JobService, Depends(_jobs)]


class _KeyScheme(HTTPBearer):
    """The bearer scheme as ONE security dependency, so FastAPI documents it (Swagger UI's
    "Authorize") on every route that needs a key. The check itself ran before the body was
    read (:mod:`service.guards.keycheck`); this only hands its caller to the route."""

    async def __call__(self, request: Request) -> Caller:  # type: ignore[override]
        caller: Caller | None = (request.scope.get("state") or {}).get("caller")
        if caller is None:  # a keyed route the middleware did not see: fail closed
            raise Unauthorized("this service needs an API key: send `Authorization: Bearer KEY`")
        return caller


KEY_SCHEME = _KeyScheme(auto_error=False, scheme_name="HTTPBearer", description="An API key from `gridplan keys create`.")

CallerDep = Annotated[Caller, Security(KEY_SCHEME)]
"""The authenticated caller (the middleware answered 401 ``unauthorized`` already when a key was
needed and missing or bad)."""


def flat_routes(routes: Sequence[BaseRoute]) -> list[Any]:
    """Every route of an app, included routers flattened (FastAPI 0.16x includes them lazily;
    each item proxies its route's ``path``, ``path_regex``, ``methods``, ``matches``...)."""
    try:
        from fastapi.routing import iter_route_contexts
    except ImportError:  # FastAPI before lazy inclusion: the routes are flat already
        return list(routes)
    return list(iter_route_contexts(list(routes)))


def route_needs_key(route: BaseRoute) -> bool:
    """Whether a route depends on the key scheme (directly, or through a router-level dependency)."""
    dependant: Dependant | None = getattr(route, "dependant", None)
    stack = [] if dependant is None else [dependant]
    while stack:
        d = stack.pop()
        if d.call is KEY_SCHEME:
            return True
        stack.extend(d.dependencies)
    return False


IdemHeader = Annotated[
    str | None,
    # the limits are declared for the OpenAPI (json_schema_extra), not enforced by FastAPI:
    # from_header refuses a bad key as 400 invalid_parameter, after the caller is known
    Header(
        description=f"Retries with the same key and body get the first request's result (kept 24 h). "
        f"1-{MAX_KEY_CHARS} visible ASCII characters.",
        json_schema_extra={"minLength": 1, "maxLength": MAX_KEY_CHARS, "pattern": KEY_PATTERN},
    ),
]
