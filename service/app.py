"""The FastAPI app factory: settings in, a running service out (lifespan does the wiring)."""

from __future__ import annotations

import asyncio
import gc
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from fastapi import Depends, FastAPI

from planners import ALGORITHMS, get_algorithm

from .api.deps import CallerDep, route_needs_key
from .api.docs import install_docs
from .api.openapi import install_openapi, problem_responses
from .api.problems import install_error_handlers
from .api.routes import algorithms, experiments, health, jobs, layers, maps, metrics, pictures, scen, versions
from .api.routes.submit import kind_router
from .api.routes.viewer import install_viewer
from .errors import StorageUnavailable
from .guards.auth import Authenticator
from .guards.bodylimit import BodyLimit
from .guards.gzipbody import GzipRequest
from .guards.hosts import HostGuard
from .guards.keycheck import KeyCheck
from .guards.origins import install_origin_policy
from .jobs.admission import Admission
from .jobs.dispatch import Dispatcher
from .jobs.intake import Context
from .jobs.kinds import KINDS
from .jobs.service import JobService
from .logs import RequestId
from .maps.catalog import Catalog
from .metrics import Metrics
from .queue import create_backend
from .settings import Settings, get_settings
from .state import AppState
from .storage.engine import make_engine
from .storage.layers import LayerBook
from .storage.migrate import alembic_config
from .storage.writer import Store

__all__ = ["create_app"]

log = logging.getLogger("gridplan.app")

DESCRIPTION = """\
Path planning for mobile robots on occupancy grids: the paper's **MGA\\*** and **MPSO\\***
and exact baselines (A\\*, Theta\\*, visibility graph).

`POST /plan` with a map (inline grid, stored id, or preset), a start and a goal. Every job
is stored before it is planned and survives a restart. Errors are RFC 9457
`application/problem+json` with a stable `code`.
"""

TAGS = [
    {
        "name": "plan",
        "description": "Submit a planning job and (by default) wait for its result.",
    },
    {"name": "jobs", "description": "Planning jobs: read, list, cancel."},
    {
        "name": "maps",
        "description": "Grids stored by content hash, and the paper's presets.",
    },
    {
        "name": "algorithms",
        "description": "Available planners, variants and parameter bounds.",
    },
    {"name": "health", "description": "Liveness and readiness probes."},
]


def _check_schema(engine: object, url: str) -> None:
    """Refuse to start on a database that is not at the migrations' head."""
    head = ScriptDirectory.from_config(alembic_config(url)).get_current_head()
    with engine.connect() as conn:  # type: ignore[attr-defined]
        current = MigrationContext.configure(conn).get_current_revision()
    if current != head:
        raise RuntimeError(f"database schema is at {current!r}, the code needs {head!r}: run `gridplan db upgrade`")


def _import_algorithms() -> None:
    """Import every planner module now, not on the first request that names it."""
    for name in ALGORITHMS:
        try:
            get_algorithm(name)
        except Exception:  # a broken module disables its algorithm, not the service
            log.exception("algorithm %s is not available", name)


async def _authenticated(caller: CallerDep) -> None:
    """Router-level: marks the router's routes as needing a key (checked by
    :class:`~service.guards.keycheck.KeyCheck` before the body is read) and documents the scheme."""


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the app; nothing starts until the ASGI lifespan runs."""
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        engine = make_engine(
            settings.database_url,
            sqlite_synchronous=settings.sqlite_synchronous,
            busy_timeout_s=settings.db_busy_timeout_s,
        )
        await asyncio.to_thread(_check_schema, engine, settings.database_url)
        await asyncio.to_thread(_import_algorithms)
        store = Store(engine, retry_after_s=settings.retry_after(), health_window_s=2 * settings.sweep_interval_s + 1)
        metrics = Metrics()
        store.writer.on_commit = metrics.on_commit
        store.writer.start(asyncio.get_running_loop())
        jobs = JobService(settings, store)
        catalog = Catalog(
            store.find_map,
            max_cells=settings.max_cells,
            capacity=settings.map_cache_size,
            budget_mb=settings.map_cache_mb,
        )
        for packed in await asyncio.to_thread(catalog.load_presets):
            try:
                await store.insert_map(packed)
            except StorageUnavailable:  # unwritable database: serve reads, answer writes 503
                continue
            catalog.mark_persisted(packed.id)
        backend = create_backend(settings)
        layer_book = LayerBook(store.read)
        backend.costmap_blob = layer_book.costmap_blob  # the pool's workers get costmap layers through it
        dispatcher = Dispatcher(settings, jobs, backend, catalog.find, metrics)
        admission = Admission(settings, jobs, dispatcher, catalog)
        app.state.gridplan = AppState(
            settings, store, jobs, catalog, dispatcher, admission, metrics, Context(settings, catalog, layer_book)
        )
        app.state.authenticator = Authenticator(settings, store)
        await dispatcher.start()
        try:
            gc.collect()
            gc.freeze()  # start-up's objects (planners, numba, schemas) are kept for good: no collection walks them again
            yield
        finally:
            gc.unfreeze()
            await dispatcher.stop()
            store.writer.stop()
            engine.dispose()

    app = FastAPI(
        title="gridplan",
        version="0.1.0",
        description=DESCRIPTION,
        openapi_tags=TAGS,
        docs_url=None,
        redoc_url=None,
        lifespan=lifespan,
    )
    install_error_handlers(app)
    # Added innermost first: a request meets RequestId, HostGuard, CORS, OriginGuard, KeyCheck,
    # BodyLimit, GzipRequest, then the routes; nothing before KeyCheck reads the body.
    app.add_middleware(GzipRequest, max_bytes=settings.inflated_limit)  # inside BodyLimit: wire size first
    app.add_middleware(
        BodyLimit,
        max_bytes=settings.max_body_bytes,
        timeout_s=settings.body_timeout_s,
        min_rate=settings.min_data_rate,
    )
    app.add_middleware(KeyCheck, settings=settings, needs_key=route_needs_key)  # from the headers alone
    install_origin_policy(app, settings.cors_origin_list)
    app.add_middleware(HostGuard, allowed=settings.allowed_host_list)
    app.add_middleware(RequestId)  # outermost: every answer (errors too) carries X-Request-ID
    routers = [kind_router(kind) for kind in KINDS.values()]
    routers += [m.router for m in (jobs, experiments, pictures, maps, versions, layers, scen, algorithms)]
    for router in routers:  # need a key when auth is on
        # every keyed route may also meet the failed-auth budget (429) and a full house (503)
        app.include_router(router, dependencies=[Depends(_authenticated)], responses=problem_responses(401, 429, 503))
    for m in (health, metrics):
        app.include_router(m.router)
    install_docs(app)
    install_viewer(app)
    install_openapi(app, settings)
    return app
