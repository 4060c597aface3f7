"""Job kinds by name: the one registration of a kind is its line in :data:`KINDS`.

Every backend runs every job through :func:`run`, as planners are run through
``planners.registry``: a kind's ``run`` in a worker process, its failures as outcomes.
"""

from __future__ import annotations

import logging
from typing import Any

from ...errors import NotFound
from ..spec import JobSpec, Outcome
from .base import JobKind, RunContext
from .mapf import MAPF
from .matrix import MATRIX
from .plan import PLAN
from .plans import PLANS
from .tour import TOUR

__all__ = ["KINDS", "JobKind", "RunContext", "kind_of", "run"]

log = logging.getLogger("gridplan.worker")

KINDS: dict[str, JobKind[Any]] = {k.name: k for k in (PLAN, PLANS, MATRIX, TOUR, MAPF)}


def kind_of(name: str) -> JobKind[Any]:
    """The kind of a stored job (a kind this version does not know is a 404, not a 500)."""
    try:
        return KINDS[name]
    except KeyError:
        raise NotFound(f"job kind {name!r} is not known to this version of the service") from None


def run(spec: JobSpec, ctx: RunContext) -> Outcome:
    """Run one job of any kind; a bug in a kind becomes the job's ``internal_error``, never a dead worker."""
    try:
        return KINDS[spec.kind].run(spec, ctx)
    except Exception as exc:  # any failure becomes the job's outcome
        log.exception("job %s failed", spec.job_id)
        return Outcome.failure("internal_error", f"{type(exc).__name__}: {exc}")
