"""Every refusal as RFC 9457 ``application/problem+json``: the one place that decides status codes.

Typed planner errors, the service's own :class:`~service.errors.ApiError` family, request-validation
errors, unknown routes and unexpected exceptions all end here, so a client can always branch on ``code``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from planners import PlanningError

from ..errors import PROBLEM_JSON, ApiError, planning_status, problem_body
from .deps import flat_routes

__all__ = ["allowed_methods", "install_error_handlers", "problem_response", "validation_code"]

log = logging.getLogger("gridplan.errors")


def problem_response(
    status: int,
    code: str,
    detail: str,
    *,
    instance: str | None = None,
    headers: dict[str, str] | None = None,
    **extra: Any,
) -> JSONResponse:
    """A problem+json response (``type`` is ``about:blank``; ``code`` says what went wrong)."""
    return JSONResponse(
        problem_body(status, code, detail, instance, **extra),
        status_code=status,
        headers=headers,
        media_type=PROBLEM_JSON,
    )


def allowed_methods(request: Request) -> str:
    """Every method some route serves at this path (Starlette's 405 names only the first
    route that matched the path: ``GET`` for ``/jobs/{id}``, which also takes ``DELETE``)."""
    methods: set[str] = set()
    for route in flat_routes(request.app.routes):
        match, _ = route.matches(request.scope)
        if match is not Match.NONE:
            methods |= set(route.methods or ())
    return ", ".join(sorted(methods))


def validation_code(errors: Sequence[dict[str, Any]]) -> tuple[int, str]:
    """Status and code for pydantic request errors (the first error decides).

    Malformed JSON is 400 ``malformed_json``; a body that is not an object is
    ``invalid_request``; anything wrong inside ``map`` (except a preset name) or a
    ``grid`` is ``invalid_map``; every other field is ``invalid_parameter``.
    """
    if not errors:
        return 422, "invalid_request"
    first = errors[0]
    if first.get("type") == "json_invalid":
        return 400, "malformed_json"
    loc = [str(p) for p in first.get("loc", ())]
    if loc == ["body"]:
        kind = first.get("type")
        return 422, kind if kind in ("invalid_map", "invalid_parameter") else "invalid_request"
    if (loc[:2] == ["body", "map"] and "preset" not in loc[2:] and "layers" not in loc[2:]) or loc[:2] in (["body", "grid"], ["body", "format"]):
        return 422, "invalid_map"
    return 422, _field_code(loc[1:], str(first.get("type", "")))


def _field_code(loc: list[str], kind: str) -> str:
    """The codes of the pose and vehicle fields (DESIGN §1d), else ``invalid_parameter``."""
    if len(loc) >= 2 and loc[-2] in ("start", "goal") and loc[-1] == "2":
        return "invalid_yaw"  # the third number of a pose (also a pair's in /plans)
    if loc[:2] == ["kinematics", "model"] and kind == "literal_error":
        return "unknown_model"
    if loc[:2] == ["kinematics", "min_turning_radius"] or loc[:1] == ["robot_radius"]:
        return "invalid_radius"
    if loc[:1] == ["footprint"]:
        return "invalid_footprint"
    return "invalid_parameter"


def _clean_errors(errors: Sequence[dict[str, Any]], limit: int = 20) -> list[dict[str, Any]]:
    """Pydantic errors without their ``input`` (it may be a whole grid) or non-JSON context."""
    return [
        {
            "loc": [p if isinstance(p, (str, int)) else str(p) for p in e.get("loc", ())],
            "msg": str(e.get("msg", "")),
            "type": str(e.get("type", "")),
        }
        for e in errors[:limit]
    ]


def install_error_handlers(app: FastAPI) -> None:
    """Route every error type to :func:`problem_response`."""

    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError) -> JSONResponse:
        return problem_response(
            exc.status,
            exc.code,
            exc.detail,
            instance=request.url.path,
            headers=exc.headers,
            **exc.extra,
        )

    @app.exception_handler(PlanningError)
    async def _planning_error(request: Request, exc: PlanningError) -> JSONResponse:
        extra = {"details": exc.details} if exc.details else {}
        return problem_response(
            planning_status(exc),
            exc.code,
            exc.message,
            instance=request.url.path,
            **extra,
        )

    @app.exception_handler(RequestValidationError)
    async def _validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = list(exc.errors())
        status, code = validation_code(errors)
        if code == "malformed_json":
            detail = "the request body is not valid JSON"
        else:
            first = errors[0]
            where = ".".join(str(p) for p in first.get("loc", ())[1:]) or "body"
            detail = f"{where}: {first.get('msg', 'invalid value')}"
        return problem_response(
            status,
            code,
            detail,
            instance=request.url.path,
            errors=_clean_errors(errors),
        )

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        codes = {404: "not_found", 405: "method_not_allowed", 413: "body_too_large"}
        code = codes.get(
            exc.status_code,
            HTTPStatus(exc.status_code).phrase.lower().replace(" ", "_"),
        )
        detail = exc.detail if isinstance(exc.detail, str) else HTTPStatus(exc.status_code).phrase
        cause = exc.__cause__
        if isinstance(cause, ApiError):  # raised while FastAPI read the body (gzipbody.py): keep its answer
            return problem_response(
                cause.status, cause.code, cause.detail, instance=request.url.path, headers=cause.headers, **cause.extra
            )
        if isinstance(exc.__cause__, RecursionError):  # FastAPI's body parsing: json.loads ran out of stack
            code = "json_too_deep"
            detail = "the JSON body is nested too deeply to parse (the limit is near 1000 levels)"
        elif isinstance(exc.__cause__, ValueError) and "json" in request.headers.get("content-type", ""):
            # json.loads failing otherwise than with JSONDecodeError: e.g. a 5000-digit number
            code = "malformed_json"
            detail = f"the request body is not JSON this service can read: {exc.__cause__}"
        headers = dict(exc.headers or {})
        if exc.status_code == 405:
            headers["Allow"] = allowed_methods(request)
        return problem_response(
            exc.status_code,
            code,
            detail,
            instance=request.url.path,
            headers=headers,
        )

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return problem_response(
            500,
            "internal_error",
            "an unexpected error occurred; it has been logged",
            instance=request.url.path,
        )
