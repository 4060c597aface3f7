"""The job resource: read one, list (filtered, paginated), cancel.

A key sees only its own jobs (another key's job is 404, as if it did not exist); an
admin key, or anyone when authentication is off, sees every job.
"""

from __future__ import annotations

import asyncio
import csv
import io
from collections.abc import Iterable, Sequence
from typing import Annotated, Any, Union

from fastapi import APIRouter, Path, Query, Response
from pydantic import BaseModel, Field, create_model

from ...errors import JobFinished, NotFound
from ...jobs.kinds import KINDS, kind_of
from ..deps import CallerDep, DispatcherDep, JobsDep
from ..openapi import problem_responses
from ..responses import json_response
from ..schemas import JobStatusName, PlanAlgorithmName

router = APIRouter(prefix="/jobs", tags=["jobs"])

AnyJob: Any = Annotated[Union[tuple(k.response_model for k in KINDS.values())], Field(discriminator="kind")]  # noqa: UP007
"""A job of any kind, told apart by ``kind`` (the union of every kind's answer)."""

JobPage: type[BaseModel] = create_model(
    "JobPage",
    items=(list[AnyJob], ...),
    total=(int, Field(description="Jobs matching the filters.")),
    limit=(int, ...),
    offset=(int, ...),
)

JobId = Annotated[str, Path(max_length=64, description="The job's id (from POST /plan).")]


@router.get(
    "",
    response_model=JobPage,
    summary="List jobs",
    description="Newest first. Filter by status (repeatable), algorithm, map id or preset; page with `limit` and `offset`.",
    responses=problem_responses(422),
)
async def list_jobs(
    jobs: JobsDep,
    caller: CallerDep,
    status: Annotated[list[JobStatusName] | None, Query(description="Keep jobs in these states.")] = None,
    algorithm: Annotated[PlanAlgorithmName | None, Query()] = None,
    map_id: Annotated[str | None, Query(max_length=64)] = None,
    preset: Annotated[str | None, Query(max_length=64)] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=2**31)] = 0,
) -> Response:
    recs, total = await jobs.page(
        status=status or (),
        algorithm=algorithm,
        map_id=map_id,
        preset=preset,
        owner=caller.owner_filter,
        limit=limit,
        offset=offset,
    )
    return json_response(
        JobPage(
            items=[kind_of(r.kind).public(r) for r in recs],
            total=total,
            limit=limit,
            offset=offset,
        )
    )


@router.get(
    "/{job_id}/result.csv",
    summary="A job's result as CSV",
    description=(
        "For kinds with a table: a matrix (one row per pair: indices, points in cells, `distance` in the "
        "matrix's units or empty with its `reason`). Other kinds, and jobs without a result yet, are 404."
    ),
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}}, **problem_responses(404, 422)},
)
async def job_csv(job_id: JobId, jobs: JobsDep, caller: CallerDep) -> Response:
    rec = await jobs.get(job_id)
    if rec is None or not caller.may_see(rec.owner):
        raise NotFound(f"no job with id {job_id!r}")
    table = kind_of(rec.kind).table(rec)
    if table is None:
        raise NotFound(f"job {job_id} ({rec.kind}, {rec.status}) has no table to export")
    return Response(await asyncio.to_thread(_csv, *table), media_type="text/csv; charset=utf-8")


def _csv(header: list[str], rows: Iterable[Sequence[Any]]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return out.getvalue()


@router.get(
    "/{job_id}",
    response_model=AnyJob,
    summary="Get a job",
    description="The job's state, result, error and timings.",
    responses=problem_responses(404, 422),
)
async def get_job(job_id: JobId, jobs: JobsDep, caller: CallerDep) -> Response:
    rec = await jobs.get(job_id)
    if rec is None or not caller.may_see(rec.owner):
        raise NotFound(f"no job with id {job_id!r}")
    return json_response(kind_of(rec.kind).public(rec))


@router.delete(
    "/{job_id}",
    response_model=AnyJob,
    summary="Cancel a job",
    description=(
        "Cancels a queued or running job: the stored job says `cancelled` at once and a running planner "
        "is stopped (its worker is replaced if it does not stop within the grace period). "
        "A job that already finished answers 409 `job_finished`."
    ),
    responses=problem_responses(404, 409, 422),
)
async def cancel_job(job_id: JobId, dispatcher: DispatcherDep, jobs: JobsDep, caller: CallerDep) -> Response:
    if not caller.admin:  # the owner never changes: checking first leaves no race
        mine = await jobs.get(job_id)
        if mine is None or not caller.may_see(mine.owner):
            raise NotFound(f"no job with id {job_id!r}")
    changed, rec = await dispatcher.cancel(job_id)
    if rec is None:
        raise NotFound(f"no job with id {job_id!r}")
    if not changed:
        raise JobFinished(
            f"job {job_id} already finished as {rec.status}",
            job_id=job_id,
            job_status=rec.status,
        )
    return json_response(kind_of(rec.kind).public(rec))
