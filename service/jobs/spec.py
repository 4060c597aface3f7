"""What travels between the API and a worker: a job's inputs and its outcome, for any kind.

Plain, JSON-safe dataclasses with no web or database imports, so worker processes stay
light and a distributed backend can serialise them as JSON. A job's own inputs (a plan's
start, goal and algorithm; another kind's points or agents) are its kind's business:
:mod:`service.jobs.kinds` turns ``inputs`` into that kind's typed spec.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

__all__ = ["JobSpec", "Outcome"]


@dataclass(frozen=True)
class JobSpec:
    """One validated job as a worker runs it: which kind, on which map, within which deadline."""

    job_id: str
    kind: str
    map_id: str
    seed: int
    timeout_s: float
    inputs: Mapping[str, Any]
    """The kind's own inputs, JSON-safe (for ``plan``: start, goal, clearance, algorithm, variant, params)."""

    def to_dict(self) -> dict[str, Any]:
        return _shallow(self, _SPEC_FIELDS)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> JobSpec:
        return cls(**{n: data[n] for n in _SPEC_FIELDS})

    def replace(self, **changes: Any) -> JobSpec:
        return JobSpec(**{**self.to_dict(), **changes})


@dataclass
class Outcome:
    """How a job ended in the worker: the job status, the kind's result, an error."""

    status: str
    """A job status: ``succeeded``, ``failed`` or ``cancelled``."""
    result: dict[str, Any] | None = None
    """The kind's result as JSON (a plan's: ``planners.Result.to_dict()``); None when nothing ran."""
    error_code: str | None = None
    error_message: str | None = None
    planning_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return _shallow(self, _OUTCOME_FIELDS)

    @classmethod
    def failure(cls, code: str, message: str, planning_s: float | None = None) -> Outcome:
        return cls("failed", None, code, message, planning_s=planning_s)


def _shallow(obj: object, names: tuple[str, ...]) -> dict[str, Any]:
    """Field name to value, values shared, not copied: the dict is pickled or sent at
    once. (``dataclasses.asdict`` deep-copies every coordinate of a path, which was
    half of a pool worker's own cost per A* job.)"""
    return {n: getattr(obj, n) for n in names}


_SPEC_FIELDS = tuple(f.name for f in fields(JobSpec))
_OUTCOME_FIELDS = tuple(f.name for f in fields(Outcome))
