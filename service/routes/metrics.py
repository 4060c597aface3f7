"""GET /metrics: Prometheus text format."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, Response

from ..deps import StateDep
from ..jobs import repository as repo
from ..metrics import CONTENT_TYPE_LATEST

router = APIRouter(tags=["health"])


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
    try:
        counts = await asyncio.wait_for(asyncio.to_thread(state.store.read, repo.counts_by_status), timeout=2.0)
        m.set_job_counts(counts)
    except Exception:  # noqa: BLE001 - a slow or failing database must not hide the other metrics
        pass
    m.queue_depth.labels("interactive").set(state.queue.depth())
    return Response(m.render(), media_type=CONTENT_TYPE_LATEST)
