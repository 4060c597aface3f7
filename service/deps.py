"""FastAPI dependencies as ``Annotated`` aliases, so routes read like plain functions.

They are ``async`` on purpose: FastAPI runs plain ``def`` dependencies in a thread,
which would cost a thread hop per dependency on the hot path.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from .catalog import Catalog
from .jobs import JobService
from .queue import JobQueue
from .settings import Settings
from .state import AppState
from .store import Store

__all__ = ["CatalogDep", "JobsDep", "QueueDep", "SettingsDep", "StateDep", "StoreDep"]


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


async def _queue(request: Request) -> JobQueue:
    return request.app.state.gridplan.queue  # type: ignore[no-any-return]


StateDep = Annotated[AppState, Depends(_state)]
SettingsDep = Annotated[Settings, Depends(_settings)]
StoreDep = Annotated[Store, Depends(_store)]
CatalogDep = Annotated[Catalog, Depends(_catalog)]
QueueDep = Annotated[JobQueue, Depends(_queue)]
JobsDep = Annotated[JobService, Depends(_jobs)]
