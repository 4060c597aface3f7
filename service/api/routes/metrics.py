"""GET /metrics: Prometheus text format."""

from __future__ import annotations

import asyncio
import logging

from fastapi import APIRouter, Response

from ...jobs import repository as repo
from ...metrics import CONTENT_TYPE_LATEST
from ...queue.fair import LANES as PRIORITIES
from ..deps import StateDep

router = APIRouter(tags=["health"])
log = logging.getLogger("gridplan.metrics")


@router.get(
    "/metrics",
    summary="Metrics",
    description="Prometheus text format: jobs by status and algorithm, queue depth, queue and planning time, "
    "lease expiries and retries, database write latency.",
    response_class=Response,
    responses={200: {"content": {CONTENT_TYPE_LATEST: {}}, "description": "Prometheus exposition."}},
)
async def metrics(state: StateDep) -> Response:
    m = state.metrics
    depths = state.dispatcher.status().by_priority
    try:
        counts = await asyncio.wait_for(asyncio.to_thread(state.store.read, repo.counts_by_status), timeout=2.0)
        m.set_job_counts(counts)
        if depths is None:
            depths = await asyncio.wait_for(asyncio.to_thread(state.store.read, repo.queued_by_priority), timeout=2.0)
    except Exception as exc:  # noqa: BLE001 - a slow or failing database must not hide the other metrics
        log.debug("metrics: database counts skipped: %r", exc)
    for priority in PRIORITIES:
        m.queue_depth.labels(priority).set((depths or {}).get(priority, 0))
    return Response(m.render(), media_type=CONTENT_TYPE_LATEST)
