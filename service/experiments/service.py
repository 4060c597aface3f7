"""Experiments: one problem planned by several configurations over seeds 1..runs.

An experiment is its definition (one ``experiments`` row) and its jobs (rows of ``jobs``
with ``experiment_id``), all admitted in one transaction. Nothing else holds state:
status, progress and statistics are computed from the stored jobs on every read, so an
experiment survives a restart exactly as its jobs do. Runs are batch work; cancelling
cancels the jobs. The API key that starts an experiment owns it and its jobs (``owner``;
NULL with authentication off): the routes hide it from other keys as they hide jobs.
"""

from __future__ import annotations

import json
import uuid
from dataclasses import dataclass
from typing import Any

from sqlalchemy import Connection

from planners import InvalidParameter

from ..api.schemas import PlanRequest
from ..jobs.admission import Admission, Batch
from ..jobs.dispatch import Dispatcher
from ..jobs.intake import Context, Intake
from ..jobs.kinds.plan import PLAN
from ..jobs.records import TERMINAL, JobRecord, JobStatus, new_job_record
from ..storage.models import utcnow
from ..storage.writer import Store
from . import repository
from .schemas import ExperimentRequest
from .stats import Run, summarise

__all__ = ["ExperimentData", "JobLine", "Planned", "cancel", "config_key", "create", "load", "status_of", "summary", "validate"]

OPTIMUM_SEED = 0
"""The exact planner is deterministic; its seed is recorded only."""


def config_key(algorithm: str | None, variant: str | None, params: dict[str, Any] | None) -> str:
    """How a job is matched to its configuration (the effective parameters, canonical)."""
    return json.dumps([algorithm, variant, params or {}], sort_keys=True)


@dataclass(frozen=True)
class Planned:
    """A validated experiment, not stored yet: its definition and its job records."""

    id: str
    definition: dict[str, Any]
    intake: Intake
    records: list[JobRecord]


def _plan_request(req: ExperimentRequest, algorithm: str, variant: str | None, params: dict[str, Any]) -> PlanRequest:
    return PlanRequest.model_validate(
        {
            "map": req.map.model_dump(),
            "start": None if req.start is None else list(req.start),
            "goal": None if req.goal is None else list(req.goal),
            "clearance": req.clearance,
            "algorithm": algorithm,
            "variant": variant,
            "params": params,
            "seed": 1,
            "timeout_s": req.timeout_s,
        },
        strict=False,
    )


def validate(req: ExperimentRequest, ctx: Context) -> Planned:
    """Every check a plan's validation makes, per configuration, before anything is stored
    (a blocking call: run it on a thread)."""
    settings = ctx.settings
    exp_id = str(uuid.uuid4())
    total = len(req.configurations) * req.runs + 1
    if total > settings.max_experiment_jobs:
        raise InvalidParameter(
            f"the experiment would hold {total} jobs (configurations x runs + 1); at most "
            f"{settings.max_experiment_jobs} (GRIDPLAN_MAX_EXPERIMENT_JOBS)",
            details={"parameter": "runs"},
        )
    intakes = []
    seen: dict[str, int] = {}
    for i, c in enumerate(req.configurations):
        try:
            intake = PLAN.validate(_plan_request(req, c.algorithm, c.variant, c.params), ctx)
        except InvalidParameter as exc:
            raise type(exc)(f"configurations[{i}]: {exc}", details={**(exc.details or {}), "configuration": i}) from None
        inputs = intake.spec.inputs
        key = config_key(inputs["algorithm"], inputs["variant"], inputs["params"])
        if key in seen:
            raise InvalidParameter(
                f"configurations[{i}] repeats configurations[{seen[key]}]",
                details={"parameter": "configurations", "configuration": i},
            )
        seen[key] = i
        intakes.append(intake)
    timeout = intakes[0].spec.timeout_s
    exact = PLAN.validate(_plan_request(req, "exact", None, {}), ctx)
    # one plan, the reference of every ratio: it gets the longest deadline allowed
    exact_spec = exact.spec.replace(seed=OPTIMUM_SEED, timeout_s=float(settings.max_timeout_s))
    now = utcnow()
    records = [new_job_record(exact_spec, exact.preset, now, experiment_id=exp_id)]
    for intake in intakes:
        for seed in range(1, req.runs + 1):
            spec = intake.spec.replace(job_id=str(uuid.uuid4()), seed=seed)
            records.append(new_job_record(spec, intake.preset, now, experiment_id=exp_id))
    first = intakes[0].spec.inputs
    definition = {
        "map": req.map.model_dump(),
        "preset": intakes[0].preset,
        "start": list(first["start"]),
        "goal": list(first["goal"]),
        "clearance": first["clearance"],
        "runs": req.runs,
        "timeout_s": timeout,
        "configurations": [
            {"algorithm": x.spec.inputs["algorithm"], "variant": x.spec.inputs["variant"], "params": x.spec.inputs["params"]}
            for x in intakes
        ],
        "optimum_job_id": exact_spec.job_id,
    }
    return Planned(exp_id, definition, intakes[0], records)


async def create(admission: Admission, planned: Planned, owner: str | None = None) -> None:
    """Admit the experiment and all its jobs (batch priority, owned by ``owner``) in one
    transaction. Admitted only while the queue has room for one more job (else
    ``queue_full``); its own runs may then take the queue past the limit (an experiment is
    bounded by ``max_experiment_jobs``)."""
    packed = planned.intake.packed
    now = utcnow()

    def experiment_row(conn: Connection) -> None:
        repository.insert(conn, planned.id, planned.definition, packed.id, len(planned.records), now, owner)

    await admission.submit(
        Batch(planned.records, packed, owner=owner, priority="batch", extra=experiment_row, places=1)
    )


@dataclass(frozen=True)
class JobLine:
    """One run of an experiment, as its statistics and exports read it."""

    id: str
    status: str
    algorithm: str | None
    variant: str | None
    params: dict[str, Any]
    seed: int
    length: float | None
    planning_s: float | None
    error_code: str | None
    started: bool

    @classmethod
    def of(cls, rec: JobRecord) -> JobLine:
        res = rec.result or {}
        return cls(
            id=rec.id,
            status=rec.status,
            algorithm=rec.algorithm,
            variant=rec.variant,
            params=rec.params or {},
            seed=int(rec.seed),
            length=res.get("length") if rec.status == JobStatus.SUCCEEDED else None,
            planning_s=rec.planning_s,
            error_code=rec.error_code,
            started=rec.started_at is not None or rec.status != JobStatus.QUEUED,
        )


@dataclass(frozen=True)
class ExperimentData:
    id: str
    definition: dict[str, Any]
    map_id: str
    total_jobs: int
    created_at: Any
    cancelled_at: Any
    jobs: list[JobLine]
    owner: str | None = None

    @property
    def optimum(self) -> JobLine | None:
        oid = self.definition["optimum_job_id"]
        return next((j for j in self.jobs if j.id == oid), None)

    @property
    def optimum_length(self) -> float | None:
        o = self.optimum
        return o.length if o is not None and o.status == JobStatus.SUCCEEDED else None

    def by_configuration(self) -> list[list[JobLine]]:
        """The runs of each configuration, in seed order (the optimum's job excluded)."""
        index = {
            config_key(c["algorithm"], c["variant"], c["params"]): i
            for i, c in enumerate(self.definition["configurations"])
        }
        out: list[list[JobLine]] = [[] for _ in index]
        oid = self.definition["optimum_job_id"]
        for j in self.jobs:
            i = index.get(config_key(j.algorithm, j.variant, j.params))
            if j.id != oid and i is not None:
                out[i].append(j)
        for runs in out:
            runs.sort(key=lambda j: j.seed)
        return out


def load(store: Store, exp_id: str) -> ExperimentData | None:
    """The experiment and its jobs' outcomes (blocking: call on a thread)."""
    found = store.read(repository.load, exp_id)
    if found is None:
        return None
    row, recs = found
    return ExperimentData(jobs=[JobLine.of(r) for r in recs], **row)


def status_of(data: ExperimentData) -> tuple[str, int]:
    """(queued | running | done | cancelled, jobs finished)."""
    done = sum(1 for j in data.jobs if j.status in TERMINAL)
    if data.cancelled_at is not None:
        return "cancelled", done
    if done >= data.total_jobs:
        return "done", done
    if any(j.started for j in data.jobs):
        return "running", done
    return "queued", done


def summary(data: ExperimentData) -> dict[str, Any]:
    """The GET /experiments/{id} body."""
    d = data.definition
    status, done = status_of(data)
    opt = data.optimum
    optimum = data.optimum_length
    configs = []
    for c, runs in zip(d["configurations"], data.by_configuration(), strict=True):
        stats = summarise([Run(j.status, j.length, j.planning_s) for j in runs], optimum)
        configs.append({**c, **stats})
    return {
        "id": data.id,
        "status": status,
        "progress": {"done": done, "total": data.total_jobs},
        "created_at": data.created_at,
        "map_id": data.map_id,
        "preset": d["preset"],
        "start": d["start"],
        "goal": d["goal"],
        "clearance": d["clearance"],
        "runs": d["runs"],
        "timeout_s": d["timeout_s"],
        "optimum": {
            "job_id": d["optimum_job_id"],
            "status": opt.status if opt is not None else JobStatus.QUEUED,
            "length": optimum,
        },
        "configurations": configs,
    }


async def cancel(dispatcher: Dispatcher, data: ExperimentData) -> bool:
    """Cancel the experiment's active jobs (running ones are stopped by the queue), then
    mark it cancelled. False if it was marked already."""
    # the jobs first: a crash half-way leaves an experiment still running, which a
    # second DELETE finishes (marked first, it would say cancelled while runs went on)
    for j in data.jobs:
        if j.status not in TERMINAL:
            await dispatcher.cancel(j.id)
    now = utcnow()
    changed = await dispatcher.jobs.write(
        lambda conn: repository.mark_cancelled(conn, data.id, now), deadline_s=dispatcher.settings.db_write_timeout_s
    )
    return bool(changed)

