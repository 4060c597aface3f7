"""Typed job records, and the field sets each transition writes.

:class:`JobRecord` is one row of ``jobs`` as a frozen dataclass: the repository reads
rows into it and nothing outside ``service/jobs`` unpacks a row by hand.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..storage.models import ACTIVE, JobStatus
from .spec import JobSpec, Outcome

__all__ = ["JobRecord", "failure_fields", "new_job_record", "outcome_fields"]


@dataclass(frozen=True, slots=True)
class JobRecord:
    """One stored job (every column of ``jobs``)."""

    id: str
    status: str
    algorithm: str
    variant: str | None
    seed: int
    params: dict[str, Any]
    map_id: str
    preset: str | None
    start_x: float
    start_y: float
    goal_x: float
    goal_y: float
    clearance: float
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

    @classmethod
    def from_mapping(cls, row: Mapping[str, Any]) -> JobRecord:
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
        return JobSpec(
            job_id=self.id,
            map_id=self.map_id,
            start=(self.start_x, self.start_y),
            goal=(self.goal_x, self.goal_y),
            clearance=self.clearance,
            algorithm=self.algorithm,
            variant=self.variant,
            params=dict(self.params or {}),
            seed=int(self.seed),
            timeout_s=self.timeout_s,
        )


FIELDS = tuple(f.name for f in dataclasses.fields(JobRecord))


def new_job_record(
    spec: JobSpec,
    preset: str | None,
    now: dt.datetime,
    frame: dict[str, Any] | None = None,
    request: dict[str, Any] | None = None,
    *,
    owner: str | None = None,
    priority: str = "interactive",
) -> JobRecord:
    """The ``queued`` job written in the transaction that accepts it (handed to a backend now)."""
    return JobRecord(
        id=spec.job_id,
        status=JobStatus.QUEUED,
        algorithm=spec.algorithm,
        variant=spec.variant,
        seed=spec.seed,
        params=spec.params,
        map_id=spec.map_id,
        preset=preset,
        start_x=spec.start[0],
        start_y=spec.start[1],
        goal_x=spec.goal[0],
        goal_y=spec.goal[1],
        clearance=spec.clearance,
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
        dispatched_at=now,
        owner=owner,
        priority=priority,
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
