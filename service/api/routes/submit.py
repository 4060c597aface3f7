"""``POST {kind.path}`` for every job kind: validate, admit, wait (bounded), answer.

One route per kind, all made here from the kind's declaration (:mod:`service.jobs.kinds`):
rate and quota first, then the kind's validation (on a thread unless it only touches
caches), then the one admission call, then a bounded wait: **200** with the finished job,
**202** with the job so far and a ``Location`` to poll, or the kind's own refusal of a
finished job (a plan's 422 ``closed_environment``). Bad input stores nothing.

No ``from __future__ import annotations`` here: FastAPI reads the request model from
the handler's real annotations, which differ per kind.
"""

import dataclasses
from typing import Annotated, Any

from fastapi import APIRouter, Body, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.openapi.models import Example

from planners import InvalidParameter

from ...guards.fairness import quota
from ...guards.idempotency import from_header
from ...jobs.admission import Batch
from ...jobs.kinds import JobKind
from ...jobs.records import new_job_record
from ...storage.models import utcnow
from ..bodyroute import SubmitJsonRoute
from ..deps import CallerDep, IdemHeader, StateDep
from ..openapi import problem_responses
from ..responses import json_response

__all__ = ["kind_router"]

WaitQuery = Annotated[
    float | None,
    Query(
        ge=0,
        allow_inf_nan=False,
        description="Seconds to wait for the job (default 10, at most the `max_wait_s` setting); 0 answers 202 at once.",
    ),
]


def kind_router(kind: JobKind[Any]) -> APIRouter:
    """The route that submits jobs of ``kind``."""
    router = APIRouter(tags=[kind.name], route_class=SubmitJsonRoute)  # rate first, bodies read off the loop

    async def submit(
        body: Any,
        request: Request,
        state: StateDep,
        caller: CallerDep,
        idempotency_key: IdemHeader = None,
        wait: WaitQuery = None,
    ) -> Response:
        settings = state.settings
        wait_s = settings.default_wait_s if wait is None else wait
        if wait_s > settings.max_wait_s:
            raise InvalidParameter(
                f"wait must be at most {settings.max_wait_s} s, got {wait_s}", details={"parameter": "wait"}
            )
        await quota(state, caller, 1)  # the per-key cap before any validation (the rate came before the body)
        ctx = state.intake if caller.name is None else dataclasses.replace(state.intake, caller=caller)  # layers are per key
        intake = kind.validate(body, ctx) if kind.cheap(body, ctx) else await run_in_threadpool(kind.validate, body, ctx)
        idem = None if idempotency_key is None else from_header(idempotency_key, caller.name, kind.path, kind.fingerprint(body, intake))
        rec = new_job_record(intake.spec, intake.preset, utcnow(), intake.frame, request=intake.request)
        accepted = await state.admission.submit(
            Batch([rec], intake.packed, owner=caller.name, priority=kind.priority(body), idem=idem, settle_s=wait_s)
        )
        rec = accepted.records[0]
        location = f"{request.scope.get('root_path', '')}/jobs/{rec.id}"
        if not rec.active:  # a retry of a finished job
            done = rec
        else:
            found = await state.dispatcher.wait(rec.id, wait_s) if wait_s > 0 else None
            if found is None:
                return json_response(kind.public(rec), 202, {"Location": location})
            done = found
        refusal = kind.refusal(done, location)
        if refusal is not None:
            raise refusal
        return json_response(kind.public(done), 200, {"Location": location})

    # the request model is the kind's: FastAPI reads it from the signature's annotations
    examples = {name: Example(summary=e.get("summary"), value=e.get("value")) for name, e in kind.examples.items()}
    submit.__annotations__["body"] = Annotated[kind.request_model, Body(openapi_examples=examples)]
    router.add_api_route(
        kind.path,
        submit,
        methods=["POST"],
        name=f"post_{kind.name}",
        response_model=kind.response_model,
        summary=kind.summary,
        description=kind.description,
        responses={
            202: {
                "model": kind.response_model,
                "description": "Accepted; still queued or running. Poll `Location`.",
                "headers": {"Location": {"schema": {"type": "string"}, "description": "The job's URL."}},
            },
            **problem_responses(400, 404, 413, 422, 429, 503),
        },
    )
    return router
