"""A MovingAI ``.scen`` file run as one batch: one job per line, a report beside the file's optima."""

from __future__ import annotations

import asyncio
import time
from typing import Annotated, Any

from fastapi import APIRouter, File, Form, UploadFile
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, Field

from planners import InvalidMap, InvalidParameter
from planners.movingai import parse_map, parse_scen

from ..deps import CallerDep, StateDep
from ..errors import QueueFull
from ..fairness import quota, rate_limit
from ..intake import take_in
from ..jobs import JobRecord, new_job_record
from ..models import utcnow
from ..openapi import problem_responses
from ..schemas import AlgorithmName, PlanRequest, StoredMap

router = APIRouter(tags=["maps"])

TOLERANCE = 5e-4
"""Length agreement with the file's optimum (the sets round to 6 significant digits)."""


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


TERMINAL = frozenset({"succeeded", "failed", "cancelled"})


async def _stored_if_finished(state: Any, job_id: str) -> Any:
    """A job that finished before anyone waited on it: its stored record (else None)."""
    rec = await state.jobs.get(job_id)
    return rec if rec is not None and rec.status in TERMINAL else None


async def _enqueue_all(state: Any, packed: Any, accepted: list[Any], owner: str | None) -> list[JobRecord]:
    """All of the batch or nothing: its places in the queue are reserved at once, its map
    and jobs stored in one transaction, and only then handed to the backend."""
    with state.queue.reserve(len(accepted)):
        now = utcnow()
        recs = [new_job_record(i.spec, i.preset, now, i.frame) for i in accepted]
        new_map = None if state.catalog.is_persisted(packed.id) else packed
        stored = await state.jobs.accept_many(recs, new_map, owner=owner, priority="batch")
        state.catalog.mark_persisted(packed.id)
        for rec in stored:
            state.queue.submit(rec, packed)
    return stored  # type: ignore[no-any-return]


@router.post(
    "/scen",
    response_model=ScenReport,
    summary="Run a MovingAI .scen file as one batch",
    description=(
        "Multipart: `map` (the `.map` file) and `scen` (its `.scen`). Each of the first `max_lines` problems "
        "becomes a job (by its id, under `GET /jobs/{id}`); the report gives each planner length beside the "
        f"file's optimum (match within {TOLERANCE}). Waits up to `wait` seconds in all; unfinished lines say so."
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
    wait: Annotated[float, Form(ge=0, allow_inf_nan=False, description="Seconds to wait for the whole batch.")] = 30,
) -> ScenReport:
    settings = state.settings
    if wait > settings.max_wait_s:
        raise InvalidParameter(
            f"wait must be at most {settings.max_wait_s} s, got {wait}", details={"parameter": "wait"}
        )
    rate_limit(state, caller)  # before reading anything
    try:
        map_text = (await map.read()).decode("utf-8")
        scen_text = (await scen.read()).decode("utf-8")
    except UnicodeDecodeError:
        raise InvalidMap("the .map and .scen files must be UTF-8 text") from None
    grid, lines = await run_in_threadpool(_decode, map_text, scen_text, max_lines, settings.max_cells)
    await quota(state, caller, len(lines))
    if not state.queue.fits(len(lines)):  # before validating every line
        raise QueueFull(f"a batch of {len(lines)} jobs does not fit in the queue now", retry_after_s=5)
    packed, _ = await run_in_threadpool(state.catalog.inline, grid)  # in memory only until the batch is stored

    def intakes() -> list[Any]:  # validate every line before any job is stored
        return [
            take_in(
                PlanRequest(map=StoredMap(id=packed.id), start=ln.start, goal=ln.goal, algorithm=algorithm, seed=0),
                settings,
                state.catalog,
            )
            for ln in lines
        ]

    accepted = await run_in_threadpool(intakes)
    rows = await _enqueue_all(state, packed, accepted, caller.name)
    deadline = time.monotonic() + wait
    done = await asyncio.gather(*(state.queue.wait(r.id, max(0.0, deadline - time.monotonic())) for r in rows))
    done = [fin if fin is not None else await _stored_if_finished(state, r.id) for fin, r in zip(done, rows, strict=True)]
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
        map_id=packed.id,
        algorithm=algorithm,
        lines=report,
        finished=sum(f is not None for f in done),
        matched=sum(bool(r.matches) for r in report),
    )
