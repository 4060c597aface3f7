"""FastAPI dependencies as ``Annotated`` aliases, so routes read like plain functions.

They are ``async`` on purpose: FastAPI runs plain ``def`` dependencies in a thread,
which would cost a thread hop per dependency on the hot path.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request, Security
from fastapi.security import HTTPBearer

from ..guards.auth import Authenticator, Caller
from ..jobs.dispatch import Dispatcher
from ..jobs.service import JobService
from ..maps.catalog import Catalog
from ..settings import Settings
from ..state import AppState
from ..storage.writer import Store

__all__ = ["CallerDep", "CatalogDep", "DispatcherDep", "JobsDep", "SettingsDep", "StateDep", "StoreDep"]


async def _state(request: Request) -> AppState:
    return request.app.state.gridplan  # type: ignore[no-any-return]


async def _settings(request: Request) -> Settings:
    return request.app.state.gridplan.settings  # type: ignore[no-any-return]


async def _store(request: Request) -> Store:
    return request.app.state.gridplan.store  # type: ignore[no-any-return]


async def _catalog(request: Request) -> Catalog:
    return request.app.state.gridplan.catalog  # type: ignore[no-any-return]


async def _jobs(request: Request) -> JobService:
    return request.app.state.gridplan.jobs  # type: ignore[no-any-return]


async def _dispatcher(request: Request) -> Dispatcher:
    return request.app.state.gridplan.dispatcher  # type: ignore[no-any-return]


StateDep = Annotated[AppState, Depends(_state)]
SettingsDep = Annotated[Settings, Depends(_settings)]
StoreDep = Annotated[Store, Depends(_store)]
CatalogDep = Annotated[Catalog, Depends(_catalog)]
DispatcherDep = Annotated[Dispatcher, Depends(_dispatcher)]
JobsDep = Annotated[JobService, Depends(_jobs)]


def authenticator(app: object) -> Authenticator:
    """The app's authenticator, made on first use (it caches key lookups)."""
    st = app.state  # type: ignore[attr-defined]
    auth: Authenticator | None = getattr(st, "authenticator", None)
    if auth is None:
        auth = Authenticator(st.gridplan.settings, st.gridplan.store)
        st.authenticator = auth
    return auth


class KeyCheck(HTTPBearer):
    """The API-key check as ONE security dependency: FastAPI documents it as the bearer
    scheme (Swagger UI's "Authorize"), and a request resolves a single dependency instead
    of a bearer parse plus a caller on top (half the check's cost: ``bench/auth.py``)."""

    async def __call__(self, request: Request) -> Caller:  # type: ignore[override]
        # the raw header, not parsed credentials: a wrong scheme must be a 401, not "no key"
        return await authenticator(request.app).caller(request.headers.get("authorization"))


CallerDep = Annotated[
    Caller,
    Security(
        KeyCheck(auto_error=False, scheme_name="HTTPBearer", description="An API key from `gridplan keys create`.")
    ),
]
"""The authenticated caller (401 ``unauthorized`` when a key is needed and missing or bad)."""
