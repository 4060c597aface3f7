"""What travels between the API and a worker: a job's inputs and its outcome.

Plain, JSON-safe dataclasses with no web or database imports, so worker processes stay
light and a distributed backend can serialise them as JSON.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

__all__ = ["JobSpec", "Outcome"]


@dataclass(frozen=True)
class JobSpec:
    """The inputs of one job, already validated by the API."""

    job_id: str
    map_id: str
    start: tuple[float, float]
    goal: tuple[float, float]
    clearance: float
    algorithm: str
    variant: str | None
    params: dict[str, Any]
    seed: int
    timeout_s: float

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> JobSpec:
        """The spec of a stored job row (recovery and distributed workers read it back)."""
        return cls(
            job_id=row["id"],
            map_id=row["map_id"],
            start=(row["start_x"], row["start_y"]),
            goal=(row["goal_x"], row["goal_y"]),
            clearance=row["clearance"],
            algorithm=row["algorithm"],
            variant=row["variant"],
            params=dict(row["params"] or {}),
            seed=int(row["seed"]),
            timeout_s=row["timeout_s"],
        )

    def to_dict(self) -> dict[str, Any]:
        return _shallow(self, _SPEC_FIELDS)


@dataclass
class Outcome:
    """How a job ended in the worker: the job status, the planner's result, an error."""

    status: str
    """A job status: ``succeeded``, ``failed`` or ``cancelled``."""
    result: dict[str, Any] | None = None
    """``planners.Result.to_dict()`` (None when the planner never ran)."""
    error_code: str | None = None
    error_message: str | None = None
    planning_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return _shallow(self, _OUTCOME_FIELDS)


def _shallow(obj: object, names: tuple[str, ...]) -> dict[str, Any]:
    """Field name to value, values shared, not copied: the dict is pickled or sent at
    once. (``dataclasses.asdict`` deep-copies every coordinate of a path, which was
    half of a pool worker's own cost per A* job.)"""
    return {n: getattr(obj, n) for n in names}


_SPEC_FIELDS = tuple(f.name for f in fields(JobSpec))
_OUTCOME_FIELDS = tuple(f.name for f in fields(Outcome))
