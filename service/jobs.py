"""Job rows: the row a new job starts as, and the fields its outcome writes."""

from __future__ import annotations

import datetime as dt
from typing import Any

from .jobspec import JobSpec, Outcome
from .models import JobStatus

__all__ = ["failure_fields", "new_job_row", "outcome_fields"]


def new_job_row(
    spec: JobSpec, preset: str | None, now: dt.datetime, frame: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The ``queued`` row written in the transaction that accepts the job."""
    return {
        "id": spec.job_id,
        "status": JobStatus.QUEUED,
        "algorithm": spec.algorithm,
        "variant": spec.variant,
        "seed": spec.seed,
        "params": spec.params,
        "map_id": spec.map_id,
        "preset": preset,
        "start_x": spec.start[0],
        "start_y": spec.start[1],
        "goal_x": spec.goal[0],
        "goal_y": spec.goal[1],
        "clearance": spec.clearance,
        "timeout_s": spec.timeout_s,
        "attempts": 0,
        "result": None,
        "error_code": None,
        "error_message": None,
        "created_at": now,
        "started_at": None,
        "finished_at": None,
        "planning_s": None,
        "frame": frame,
    }


def outcome_fields(outcome: Outcome, now: dt.datetime) -> dict[str, Any]:
    """The fields a finished job's outcome writes (one UPDATE)."""
    return {
        "status": outcome.status,
        "result": outcome.result,
        "error_code": outcome.error_code,
        "error_message": outcome.error_message,
        "planning_s": outcome.planning_s,
        "finished_at": now,
    }


def failure_fields(code: str, message: str, now: dt.datetime) -> dict[str, Any]:
    """A job that failed outside the planner (worker lost, interrupted too often, …)."""
    return {
        "status": JobStatus.FAILED,
        "error_code": code,
        "error_message": message,
        "finished_at": now,
    }
