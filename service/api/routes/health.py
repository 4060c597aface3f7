"""Liveness and readiness probes."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool

from ...errors import NotReady
from ..deps import StateDep
from ..openapi import problem_responses
from ..schemas import Health, Readiness

router = APIRouter(tags=["health"])


@router.get(
    "/healthz",
    response_model=Health,
    summary="Liveness",
    description="The process answers.",
)
async def healthz() -> Health:
    return Health(status="ok")


@router.get(
    "/readyz",
    response_model=Readiness,
    summary="Readiness",
    description="The database answers and takes writes, and the worker pool has a ready worker; 503 `not_ready` otherwise.",
    responses=problem_responses(503),
)
async def readyz(state: StateDep) -> Readiness:
    try:
        db_ok = await asyncio.wait_for(run_in_threadpool(state.store.ping), timeout=2.0)
    except Exception:  # noqa: BLE001 - any database failure (or a hung one) means "not ready"
        db_ok = False
    db_ok = db_ok and state.store.writer.healthy  # reads alone are not enough: jobs are writes
    status = state.dispatcher.status()
    pool = status.details
    if not (db_ok and status.ready):
        raise NotReady("the service is not ready", retry_after_s=state.settings.retry_after(), database=db_ok, pool=pool)
    return Readiness(status="ready", database=db_ok, pool=pool)
