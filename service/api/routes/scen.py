"""A MovingAI ``.scen`` file run as one batch: one job per line, a report beside the file's optima."""

from __future__ import annotations

import asyncio
import dataclasses
import hashlib
import time
import uuid
from collections.abc import Sequence
from typing import Annotated, Any

from fastapi import APIRouter, File, Form, UploadFile
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, Field
from sqlalchemy import Connection

from planners import InvalidMap, InvalidParameter
from planners.formats.movingai import parse_map, parse_scen

from ...errors import QueueFull
from ...guards.fairness import quota, rate_limit
from ...guards.idempotency import IdemKey, from_header, lookup
from ...jobs import repository as repo
from ...jobs.admission import Batch
from ...jobs.intake import Intake
from ...jobs.kinds.plan import PLAN
from ...jobs.records import JobRecord, new_job_record
from ...storage.models import utcnow
from ..deps import CallerDep, IdemHeader, StateDep
from ..openapi import problem_responses
from ..schemas import AlgorithmName, PlanRequest, StoredMap

router = APIRouter(tags=["maps"])

TOLERANCE = 5e-4
"""Length agreement with the file's optimum (the sets round to 6 significant digits)."""
DEFAULT_WAIT_S = 30.0


class ScenLine(BaseModel):
    line: int = Field(description="0-based index among the file's problems.")
    start: tuple[float, float]
    goal: tuple[float, float]
    optimal_length: float = Field(description="The file's 8-connected optimum.")
    job_id: str
    status: str
    length: float | None
    difference: float | None = Field(description="`length - optimal_length`.")
    matches: bool | None = Field(description=f"`|difference| < {TOLERANCE}`; null while the job runs.")


class ScenReport(BaseModel):
    map_id: str
    algorithm: str
    lines: list[ScenLine]
    finished: int
    matched: int


def _decode(map_text: str, scen_text: str, max_lines: int, max_cells: int) -> tuple[Any, list[Any]]:
    grid = parse_map(map_text, max_cells=max_cells)
    lines = parse_scen(scen_text)
    if not lines:
        raise InvalidMap("the .scen file has no problems")
    h, w = grid.shape
    for i, ln in enumerate(lines):
        if (ln.width, ln.height) != (w, h):
            raise InvalidMap(f".scen line {i} is for a {ln.width} x {ln.height} map, the .map is {w} x {h}")
    if len(lines) > max_lines:
        lines = lines[:max_lines]
    return grid, lines


def batch_job_ids(batch_id: str, n: int) -> list[str]:
    """The job ids of an idempotent batch, derived from its (random) id: the idempotency
    record keeps only the batch id, and a retry finds every job from it."""
    ns = uuid.UUID(batch_id)
    return [str(uuid.uuid5(ns, str(i))) for i in range(n)]


def _read_batch(conn: Connection, ids: Sequence[str]) -> list[JobRecord]:
    recs = [repo.get(conn, i) for i in ids]
    if any(r is None for r in recs):  # a batch is stored whole; only the retention purge removes its jobs
        raise InvalidParameter("this Idempotency-Key's batch is no longer stored; use a new key")
    return recs  # type: ignore[return-value]


async def _admit(
    state: Any, packed: Any, accepted: list[Intake], owner: str | None, idem: IdemKey | None
) -> list[JobRecord]:
    """All of the batch or nothing (one admission). With ``idem`` the job ids derive from
    a new batch id, which the key records: a concurrent or later duplicate stores nothing
    and gets the first request's jobs."""
    batch_id = str(uuid.uuid4())
    if idem is not None:  # ids a retry can find again from the batch id alone
        ids = batch_job_ids(batch_id, len(accepted))
        accepted = [dataclasses.replace(i, spec=i.spec.replace(job_id=j)) for i, j in zip(accepted, ids, strict=True)]
    now = utcnow()
    recs = [new_job_record(i.spec, i.preset, now, i.frame) for i in accepted]
    n = len(recs)
    got = await state.admission.submit(
        Batch(
            recs, packed, owner=owner, priority="batch", idem=idem, ref=batch_id,
            replay=lambda conn, ref: _read_batch(conn, batch_job_ids(ref, n)),
        )
    )
    return list(got.records)


async def _wait_all(state: Any, ids: Sequence[str], wait: float) -> list[JobRecord | None]:
    """Each job finished within ``wait`` seconds in all, else None. Waits on this
    process's waiters, then reads the database for jobs without one here (finished
    before anyone waited, or a replay's jobs accepted by another request)."""
    deadline = time.monotonic() + wait
    done: list[JobRecord | None] = list(
        await asyncio.gather(*(state.dispatcher.wait(i, max(0.0, deadline - time.monotonic())) for i in ids))
    )
    while True:
        missing = [k for k, d in enumerate(done) if d is None]
        if not missing:
            return done
        found = {r.id: r for r in await state.jobs.finished([ids[k] for k in missing])}
        for k in missing:
            done[k] = found.get(ids[k])
        left = deadline - time.monotonic()
        if left <= 0 or all(done[k] is not None for k in missing):
            return done
        await asyncio.sleep(min(0.1, left))


@router.post(
    "/scen",
    response_model=ScenReport,
    summary="Run a MovingAI .scen file as one batch",
    description=(
        "Multipart: `map` (the `.map` file) and `scen` (its `.scen`). Each of the first `max_lines` problems "
        "becomes a job (by its id, under `GET /jobs/{id}`); the report gives each planner length beside the "
        f"file's optimum (match within {TOLERANCE}). Waits up to `wait` seconds in all; unfinished lines say so. "
        "With `Idempotency-Key`, a retry with the same files, `algorithm` and `max_lines` (any `wait`) gets the "
        "same jobs back, stores nothing and skips the queued-jobs cap; the same key with other files is 422."
    ),
    responses=problem_responses(400, 413, 422, 429, 503),
)
async def post_scen(
    state: StateDep,
    caller: CallerDep,
    map: Annotated[UploadFile, File(description="The MovingAI .map file.")],
    scen: Annotated[UploadFile, File(description="The MovingAI .scen file.")],
    algorithm: Annotated[AlgorithmName, Form()] = "astar",
    max_lines: Annotated[int, Form(ge=1, le=1000, description="Problems to run, from the top of the file.")] = 100,
    wait: Annotated[
        float | None,
        Form(ge=0, allow_inf_nan=False, description=f"Seconds to wait for the whole batch (default {DEFAULT_WAIT_S:g}, or the server's maximum if lower)."),
    ] = None,
    idempotency_key: IdemHeader = None,
) -> ScenReport:
    settings = state.settings
    wait = min(DEFAULT_WAIT_S, settings.max_wait_s) if wait is None else wait
    if wait > settings.max_wait_s:
        raise InvalidParameter(
            f"wait must be at most {settings.max_wait_s} s, got {wait}", details={"parameter": "wait"}
        )
    rate_limit(state, caller)  # before reading anything
    map_bytes, scen_bytes = await map.read(), await scen.read()
    idem = from_header(
        idempotency_key,
        caller.name,
        "/scen",
        [hashlib.sha256(map_bytes).hexdigest(), hashlib.sha256(scen_bytes).hexdigest(), algorithm, max_lines],
    )
    try:
        map_text, scen_text = map_bytes.decode("utf-8"), scen_bytes.decode("utf-8")
    except UnicodeDecodeError:
        raise InvalidMap("the .map and .scen files must be UTF-8 text") from None
    grid, lines = await run_in_threadpool(_decode, map_text, scen_text, max_lines, settings.max_cells)
    earlier = None if idem is None else await run_in_threadpool(state.store.read, lookup, idem, utcnow())
    if earlier is not None:  # a retry: its jobs, never a second batch, whatever the cap or queue say now
        rows = await run_in_threadpool(state.store.read, _read_batch, batch_job_ids(earlier, len(lines)))
        packed_id = rows[0].map_id
    else:
        await quota(state, caller, len(lines))
        if not state.dispatcher.fits(len(lines)):  # before validating every line
            raise QueueFull(
                f"a batch of {len(lines)} jobs does not fit in the queue now", retry_after_s=settings.retry_after()
            )
        packed, _ = await run_in_threadpool(state.catalog.inline, grid)  # in memory only until the batch is stored

        def intakes() -> list[Intake]:  # validate every line before any job is stored
            return [
                PLAN.validate(
                    PlanRequest(map=StoredMap(id=packed.id), start=ln.start, goal=ln.goal, algorithm=algorithm, seed=0),
                    state.intake,
                )
                for ln in lines
            ]

        accepted = await run_in_threadpool(intakes)
        rows = await _admit(state, packed, accepted, caller.name, idem)
        packed_id = packed.id
    done = await _wait_all(state, [r.id for r in rows], wait)
    report = []
    for i, (ln, row, fin) in enumerate(zip(lines, rows, done, strict=True)):
        final = fin or row
        res = final.result or {}
        length = res.get("length")
        diff = None if length is None else float(length) - ln.optimal_length
        report.append(
            ScenLine(
                line=i,
                start=ln.start,
                goal=ln.goal,
                optimal_length=ln.optimal_length,
                job_id=row.id,
                status=final.status,
                length=length,
                difference=diff,
                matches=None if fin is None else (diff is not None and abs(diff) < TOLERANCE),
            )
        )
    return ScenReport(
        map_id=packed_id,
        algorithm=algorithm,
        lines=report,
        finished=sum(f is not None for f in done),
        matched=sum(bool(r.matches) for r in report),
    )
