"""What a kind of job is: how a request becomes its spec, how a worker runs it, how it is answered.

A kind is one module with one :class:`JobKind` subclass, named once in
:data:`service.jobs.kinds.KINDS`. From it the service builds the kind's route
(``POST {path}`` with ``?wait=``, ``202`` + ``Location``, idempotency, fair shares: see
:mod:`service.api.routes.submit`), stores its jobs in the jobs table (inputs without a
column of their own go to ``inputs``), and every queue backend runs it through
:func:`service.jobs.kinds.run`. Nothing here imports the web framework: workers import
kinds too.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, Literal, TypeVar

from pydantic import BaseModel, Field

from ...api.schemas import JobError, JobLayers, JobStatusName, JobTimings, MapFrame, timings_of
from ...errors import ApiError
from ...runner.problems import ProblemCache
from ..intake import Context, Intake
from ..records import JobRecord, Priority
from ..spec import JobSpec, Outcome

__all__ = ["JobKind", "KindJob", "RunContext", "job_fields"]

Request = TypeVar("Request", bound=BaseModel)


class KindJob(BaseModel):
    """What the answer of every kind but ``plan`` starts with (each adds its ``kind`` and its own fields)."""

    id: str
    status: JobStatusName
    map_id: str
    preset: str | None
    timeout_s: float
    error: JobError | None
    timings: JobTimings
    frame: MapFrame | None = None
    layers: JobLayers | None = Field(None, description="The map layers the request named, when it named any.")


def job_fields(rec: JobRecord) -> dict[str, Any]:
    """:class:`KindJob`'s fields of a stored job."""
    error = None if rec.error_code is None else JobError(code=rec.error_code, message=rec.error_message or rec.error_code)
    return {
        "id": rec.id,
        "status": rec.status,
        "map_id": rec.map_id,
        "preset": rec.preset,
        "timeout_s": rec.timeout_s,
        "error": error,
        "timings": timings_of(rec.created_at, rec.started_at, rec.finished_at, rec.planning_s),
        "frame": None if rec.frame is None else MapFrame(**rec.frame),
        "layers": (rec.request or {}).get("layers"),
    }


@dataclass(frozen=True)
class RunContext:
    """What a worker gives a job: its warm maps and problems, and a cancel check for the termination."""

    problems: ProblemCache
    cancel: Callable[[], bool] | None = None


class JobKind(abc.ABC, Generic[Request]):
    """One kind of job (``plan``, …): its request, its validation, its run, its answer."""

    name: ClassVar[str]
    """Stored in ``jobs.kind``; also the JobSpec's ``kind``."""
    path: ClassVar[str]
    """The route that submits it (``/plan``)."""
    request_model: ClassVar[type[BaseModel]]
    response_model: ClassVar[type[BaseModel]]
    summary: ClassVar[str] = ""
    description: ClassVar[str] = ""
    examples: ClassVar[dict[str, dict[str, Any]]] = {}
    pictures: ClassVar[Literal["path", "agents"] | None] = None
    """What ``GET /jobs/{id}/image.svg`` and the other pictures draw of this kind: ``path`` (a map, two points,
    a path, and the convergence plot), ``agents`` (every agent's path, ``?t=`` their places; image.svg only)
    or nothing (404)."""

    # -- the API side ------------------------------------------------------------------

    @abc.abstractmethod
    def validate(self, req: Request, ctx: Context) -> Intake:
        """Every check before the job is stored (a typed refusal otherwise); blocking."""

    def cheap(self, req: Request, ctx: Context) -> bool:
        """True when :meth:`validate` only touches caches (it then runs on the loop)."""
        return False

    def priority(self, req: Request) -> Priority:
        """``batch`` when the request asks for it (its ``priority`` field), else ``interactive``."""
        return "batch" if getattr(req, "priority", None) == "batch" else "interactive"

    def fingerprint(self, req: Request, intake: Intake) -> Any:
        """What an ``Idempotency-Key`` compares between a request and its retry (JSON-safe).
        Here the request as sent, but its map by content id: a retry's map is the same map,
        and a 16 M-cell grid is not turned back into lists to be hashed."""
        return {**req.model_dump(mode="json", exclude={"map"}), "map": intake.packed.id}

    @abc.abstractmethod
    def public(self, rec: JobRecord) -> BaseModel:
        """The job as the API answers it."""

    def table(self, rec: JobRecord) -> tuple[list[str], Iterable[Sequence[Any]]] | None:
        """The job's result as a table (header, rows) for ``GET /jobs/{id}/result.csv``; None: this kind has none."""
        return None

    def refusal(self, rec: JobRecord, location: str) -> ApiError | None:
        """A finished job the route answers as an error instead (a plan's closed environment)."""
        return None

    # -- the worker side ---------------------------------------------------------------

    @abc.abstractmethod
    def run(self, spec: JobSpec, ctx: RunContext) -> Outcome:
        """Compute the job (in a worker process); every failure an :class:`Outcome`, never an exception."""
