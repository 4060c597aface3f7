"""Typed job records, and the field sets each transition writes.

:class:`JobRecord` is one row of ``jobs`` as a frozen dataclass: the repository reads
rows into it and nothing outside ``service/jobs`` unpacks a row by hand. Every kind of
job is a row of the same table: the inputs that have a column of their own (``algorithm``,
``variant``, ``params``, ``clearance``, ``start``, ``goal``: a plan's, which are filtered
and listed on) go there, the rest of a kind's inputs into the ``inputs`` JSON column.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from .spec import JobSpec, Outcome

__all__ = ["ACTIVE", "TERMINAL", "JobRecord", "JobStatus", "Priority", "failure_fields", "new_job_record", "outcome_fields"]

class JobStatus:
    """Job states (strings, so they travel as they are through JSON and SQL)."""

    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"


ACTIVE = (JobStatus.QUEUED, JobStatus.RUNNING)
TERMINAL = (JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.CANCELLED)


Priority = Literal["interactive", "batch"]
"""``interactive`` jobs are taken before ``batch`` ones (``/scen`` lines, experiment runs)."""


@dataclass(frozen=True, slots=True)
class JobRecord:
    """One stored job (every column of ``jobs``)."""

    id: str
    status: str
    algorithm: str | None
    variant: str | None
    seed: int
    params: dict[str, Any] | None
    map_id: str
    preset: str | None
    start_x: float | None
    start_y: float | None
    goal_x: float | None
    goal_y: float | None
    clearance: float | None
    timeout_s: float
    attempts: int
    result: dict[str, Any] | None
    error_code: str | None
    error_message: str | None
    created_at: dt.datetime
    started_at: dt.datetime | None
    finished_at: dt.datetime | None
    planning_s: float | None
    frame: dict[str, Any] | None
    request: dict[str, Any] | None = None  # units, endpoints and tolerances as sent; the fields above are cells
    worker_id: str | None = None
    lease_expires_at: dt.datetime | None = None
    dispatched_at: dt.datetime | None = None
    owner: str | None = None
    priority: str = "interactive"
    kind: str = "plan"
    inputs: dict[str, Any] | None = None
    """The kind's inputs that have no column of their own (None for a plan)."""
    experiment_id: str | None = None

    @classmethod
    def from_mapping(cls, row: Mapping[Any, Any]) -> JobRecord:
        return cls(**{f: row[f] for f in FIELDS})

    def as_row(self) -> dict[str, Any]:
        """Column name to value (what ``insert`` and the API schema take)."""
        return {f: getattr(self, f) for f in FIELDS}

    def replace(self, **changes: Any) -> JobRecord:
        return dataclasses.replace(self, **changes)

    @property
    def active(self) -> bool:
        return self.status in ACTIVE

    @property
    def spec(self) -> JobSpec:
        """What a worker needs to run it."""
        inputs: dict[str, Any] = dict(self.inputs or {})
        if self.algorithm is not None:
            inputs.update(algorithm=self.algorithm, variant=self.variant, params=dict(self.params or {}))
        if self.clearance is not None:
            inputs["clearance"] = self.clearance
        if self.start_x is not None:
            inputs["start"] = (self.start_x, self.start_y)
        if self.goal_x is not None:
            inputs["goal"] = (self.goal_x, self.goal_y)
        return JobSpec(self.id, self.kind, self.map_id, int(self.seed), self.timeout_s, inputs)


FIELDS = tuple(f.name for f in dataclasses.fields(JobRecord))


def _columns(inputs: Mapping[str, Any]) -> dict[str, Any]:
    """A kind's inputs as the job columns: those with a column of their own, the rest in ``inputs``."""
    rest = dict(inputs)
    cols: dict[str, Any] = {
        "algorithm": rest.pop("algorithm", None),
        "variant": rest.pop("variant", None),
        "params": rest.pop("params", None),
        "clearance": rest.pop("clearance", None),
    }
    start, goal = rest.pop("start", None), rest.pop("goal", None)
    cols.update(
        start_x=None if start is None else start[0],
        start_y=None if start is None else start[1],
        goal_x=None if goal is None else goal[0],
        goal_y=None if goal is None else goal[1],
        inputs=rest or None,
    )
    return cols


def new_job_record(
    spec: JobSpec,
    preset: str | None,
    now: dt.datetime,
    frame: dict[str, Any] | None = None,
    request: dict[str, Any] | None = None,
    *,
    owner: str | None = None,
    priority: str = "interactive",
    experiment_id: str | None = None,
) -> JobRecord:
    """The ``queued`` job written in the transaction that accepts it (handed to a backend now)."""
    return JobRecord(
        id=spec.job_id,
        status=JobStatus.QUEUED,
        seed=spec.seed,
        map_id=spec.map_id,
        preset=preset,
        timeout_s=spec.timeout_s,
        attempts=0,
        result=None,
        error_code=None,
        error_message=None,
        created_at=now,
        started_at=None,
        finished_at=None,
        planning_s=None,
        frame=frame,
        request=request,
        owner=owner,
        priority=priority,
        kind=spec.kind,
        experiment_id=experiment_id,
        **_columns(spec.inputs),
    )


def outcome_fields(outcome: Outcome, now: dt.datetime) -> dict[str, Any]:
    """The fields a finished job's outcome writes (one UPDATE)."""
    return {
        "status": outcome.status,
        "result": outcome.result,
        "error_code": outcome.error_code,
        "error_message": outcome.error_message,
        "planning_s": outcome.planning_s,
        "finished_at": now,
        "lease_expires_at": None,
    }


def failure_fields(code: str, message: str, now: dt.datetime) -> dict[str, Any]:
    """A job that failed outside the planner (worker lost, interrupted too often, …)."""
    return {
        "status": JobStatus.FAILED,
        "error_code": code,
        "error_message": message,
        "finished_at": now,
        "lease_expires_at": None,
    }
