"""POST /plan: validate, write the job as ``queued``, hand it to the pool, wait (bounded)."""

from __future__ import annotations

import asyncio
import time
from typing import Annotated, Any

from fastapi import APIRouter, Body, Query, Request, Response
from fastapi.concurrency import run_in_threadpool

from planners import InvalidParameter

from ...errors import ClosedEnvironment
from ...guards.fairness import admit
from ...guards.idempotency import IdemHeader, IdemKey, from_header
from ...jobs import JobRecord, Priority, new_job_record
from ...jobs.intake import Intake, is_cheap, take_in
from ...maps.packing import PackedMap
from ...queue import Reservation
from ...storage.models import utcnow
from ..bodyroute import StreamedJsonRoute
from ..deps import CallerDep, StateDep
from ..openapi import problem_responses
from ..responses import json_response
from ..schemas import Job, PlanRequest

router = APIRouter(tags=["plan"], route_class=StreamedJsonRoute)  # bodies read off the loop

EXAMPLES: dict[str, dict[str, Any]] = {
    "paper-env1": {
        "summary": "MPSO* on paper-env1 (the preset's own start and goal)",
        "value": {"map": {"preset": "paper-env1"}, "algorithm": "mpso", "seed": 1},
    },
    "paper-env2": {
        "summary": "MGA* on paper-env2, paper variant, 5 s deadline",
        "value": {
            "map": {"preset": "paper-env2"},
            "algorithm": "mga",
            "variant": "paper",
            "timeout_s": 5,
            "seed": 1,
        },
    },
    "paper-env1-closed": {
        "summary": "A closed environment: answers 422 closed_environment with the job id",
        "value": {"map": {"preset": "paper-env1-closed"}, "algorithm": "mpso"},
    },
    "paper-env2-closed": {
        "summary": "The second closed environment, with the exact planner",
        "value": {"map": {"preset": "paper-env2-closed"}, "algorithm": "exact"},
    },
    "inline": {
        "summary": "An inline grid with A* and a safety distance",
        "value": {
            "map": {"grid": [[0, 0, 0, 0], [0, 1, 1, 0], [0, 0, 0, 0]]},
            "start": [0, 0],
            "goal": [3, 2],
            "algorithm": "astar",
            "clearance": 0.1,
        },
    },
    "stored": {
        "summary": "A map stored with POST /maps, by id",
        "value": {
            "map": {"id": "<id from POST /maps>"},
            "start": [0, 0],
            "goal": [3, 2],
            "algorithm": "thetastar",
        },
    },
}


async def enqueue(
    state: Any, intake: Intake, owner: str | None = None, priority: Priority = "interactive", idem: IdemKey | None = None
) -> JobRecord:
    """Store the job as ``queued`` (on disk before this returns) and hand it to the
    pool; ``queue_full`` past the limit, ``storage_unavailable`` if it cannot be stored.
    A retry of an earlier ``idem`` stores nothing and returns the earlier job."""
    spec = intake.spec
    with state.queue.reserve() as slot:
        rec = new_job_record(spec, intake.preset, utcnow(), intake.frame, request=intake.request, owner=owner, priority=priority)
        new_map = None if state.catalog.is_persisted(spec.map_id) else intake.packed
        if idem is None and state.queue.dispatches_before_commit:
            stored = await _accept_while_planning(state, rec, new_map, intake.packed, slot)
        else:
            stored = await state.jobs.accept(rec, new_map, owner=owner, priority=priority, idem=idem)
            if stored.id != rec.id:  # a retry: the earlier job, already handed over
                return stored
            state.queue.submit(stored, intake.packed, slot)
        state.catalog.mark_persisted(spec.map_id)
    return stored


async def _accept_while_planning(
    state: Any, rec: JobRecord, new_map: PackedMap | None, packed: PackedMap, slot: Reservation
) -> JobRecord:
    """Hand the job to the pool while its accept commits, and wait for the commit. The
    writer commits in order, so the outcome is written after the job it belongs to; a
    job whose accept fails (503) is withdrawn, and a cancelled request leaves it running."""
    accepted = state.jobs.accept_future(rec, new_map, owner=rec.owner, priority=rec.priority)
    state.queue.submit(rec, packed, slot, stored=False)

    def on_commit(f: asyncio.Future[JobRecord]) -> None:
        if not f.cancelled() and f.exception() is None:
            state.queue.stored(rec.id)

    accepted.add_done_callback(on_commit)
    try:
        return await asyncio.shield(accepted)  # type: ignore[no-any-return]
    except Exception:
        state.queue.withdraw(rec.id)
        raise


async def wait_stored(state: Any, job_id: str, wait_s: float) -> JobRecord | None:
    """Poll the stored job until it finishes or ``wait_s`` passes (a retry whose job this
    process does not wait on, e.g. accepted by another request already answered)."""
    deadline = time.monotonic() + wait_s
    while True:
        rec = await state.jobs.get(job_id)
        if rec is not None and not rec.active:
            return rec
        if time.monotonic() >= deadline:
            return None
        await asyncio.sleep(min(0.05, max(0.0, deadline - time.monotonic())))


@router.post(
    "/plan",
    response_model=Job,
    summary="Plan a path",
    description=(
        "Validates the request, stores the job as `queued` in the same transaction that accepts it, "
        "and hands it to the worker pool. Waits up to `wait` seconds: **200** with the finished job "
        "(`succeeded` with a path, or `failed`/`cancelled` with an error), or **202** with the job so far "
        "and a `Location` header to poll. A closed environment answers **422** `closed_environment` "
        "with the stored job's id. Bad input stores nothing."
    ),
    responses={
        202: {
            "model": Job,
            "description": "Accepted; still queued or running. Poll `Location`.",
            "headers": {
                "Location": {
                    "schema": {"type": "string"},
                    "description": "The job's URL.",
                }
            },
        },
        **problem_responses(400, 404, 413, 422, 429, 503),
    },
)
async def post_plan(
    body: Annotated[PlanRequest, Body(openapi_examples=EXAMPLES)],
    request: Request,
    state: StateDep,
    caller: CallerDep,
    idempotency_key: IdemHeader = None,
    wait: Annotated[
        float | None,
        Query(
            ge=0,
            allow_inf_nan=False,
            description="Seconds to wait for the job (default 10, at most the `max_wait_s` setting); 0 answers 202 at once.",
        ),
    ] = None,
) -> Response:
    settings = state.settings
    wait_s = settings.default_wait_s if wait is None else wait
    if wait_s > settings.max_wait_s:
        raise InvalidParameter(
            f"wait must be at most {settings.max_wait_s} s, got {wait_s}",
            details={"parameter": "wait"},
        )
    await admit(state, caller)  # rate and per-key cap before any validation
    if is_cheap(body, state.catalog):
        intake = take_in(body, settings, state.catalog)
    else:
        intake = await run_in_threadpool(take_in, body, settings, state.catalog)
    idem = None if idempotency_key is None else from_header(idempotency_key, caller.name, "/plan", body.model_dump(mode="json"))
    rec = await enqueue(state, intake, caller.name, body.priority, idem=idem)
    location = f"{request.scope.get('root_path', '')}/jobs/{rec.id}"
    if not rec.active:  # a retry of a finished job
        done: JobRecord | None = rec
    else:
        done = await state.queue.wait(rec.id, wait_s) if wait_s > 0 else None
        if done is None and rec.id != intake.spec.job_id and wait_s > 0:  # a retry: its waiter may be elsewhere
            done = await wait_stored(state, rec.id, wait_s)
    if done is None:
        return json_response(Job.from_row(rec.as_row()), 202, {"Location": location})
    if done.error_code == "closed_environment":
        raise ClosedEnvironment(
            done.error_message or "no feasible path exists",
            headers={"Location": location},
            job_id=rec.id,
        )
    return json_response(Job.from_row(done.as_row()), 200, {"Location": location})
