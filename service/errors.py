"""Every refusal as RFC 9457 ``application/problem+json`` with the DESIGN.md §4 ``code``.

This is the one place that decides status codes: typed planner errors, the service's
own errors, request-validation errors, unknown routes and unexpected exceptions all end
here, so a client can always branch on ``code``. It is also the one place that bounds
what a refusal echoes: ``detail`` is cut at ``MAX_DETAIL_CHARS`` and every other member is
shrunk by :func:`bounded`, so a hostile input never comes back as a huge reply.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from planners import MapTooLarge, PlanningError

__all__ = [
    "MAX_DETAIL_CHARS",
    "PROBLEM_JSON",
    "ApiError",
    "BodyTooLarge",
    "ClosedEnvironment",
    "JobFinished",
    "NotFound",
    "NotReady",
    "QueueFull",
    "StorageUnavailable",
    "bounded",
    "install_error_handlers",
    "planning_status",
    "problem_response",
    "validation_code",
]

log = logging.getLogger("gridplan.errors")

PROBLEM_JSON = "application/problem+json"


class ApiError(Exception):
    """A refusal by the service itself (not by the planner library)."""

    status: int = 400
    code: str = "bad_request"

    def __init__(self, detail: str, *, headers: dict[str, str] | None = None, **extra: Any) -> None:
        super().__init__(detail)
        self.detail = detail
        self.headers = headers or {}
        self.extra = extra


class NotFound(ApiError):
    status, code = 404, "not_found"


class QueueFull(ApiError):
    status, code = 503, "queue_full"

    def __init__(self, detail: str, *, retry_after_s: int) -> None:
        super().__init__(
            detail,
            headers={"Retry-After": str(retry_after_s)},
            retry_after_s=retry_after_s,
        )


class StorageUnavailable(ApiError):
    """The job database cannot take a write now (locked, read-only, full, unreachable)."""

    status, code = 503, "storage_unavailable"

    def __init__(self, detail: str, *, retry_after_s: int) -> None:
        super().__init__(detail, headers={"Retry-After": str(retry_after_s)}, retry_after_s=retry_after_s)


class JobFinished(ApiError):
    """DELETE of a job that already reached a terminal state."""

    status, code = 409, "job_finished"


class ClosedEnvironment(ApiError):
    status, code = 422, "closed_environment"


class NotReady(ApiError):
    status, code = 503, "not_ready"


class BodyTooLarge(ApiError):
    status, code = 413, "body_too_large"


MAX_DETAIL_CHARS = 1024
"""Longest ``detail`` sent: messages may quote input, and input may be megabytes."""
MAX_EXTRA_BUDGET = 1024
"""What the other members (``details``, ``errors``) may spend: one per value plus string lengths."""


def _cut(text: str, limit: int) -> str:
    return text if len(text) <= limit else f"{text[:limit]}… ({len(text) - limit} more characters)"


def bounded(value: Any, budget: int = MAX_EXTRA_BUDGET) -> Any:
    """A JSON value shrunk to about ``budget`` characters: long strings cut, the rest of long
    lists and objects replaced by a count, whatever is past the budget by ``"…"``.

    Walks only what it keeps, so a huge or deeply nested value costs no more than a small one.
    """
    left = budget

    def walk(v: Any, depth: int) -> Any:
        nonlocal left
        if left <= 0 or depth > 8:
            return "…"
        left -= 1
        if isinstance(v, float) and not math.isfinite(v):
            return str(v)  # JSON has no NaN or infinity
        if v is None or isinstance(v, (bool, int, float)):
            if isinstance(v, int) and not isinstance(v, bool) and abs(v) > 10**18:
                return _cut(str(v), 24) if v.bit_length() < 10_000 else "a very large integer"
            return v
        if isinstance(v, str):
            out = _cut(v, max(16, min(left, 256)))
            left -= min(len(v), 256)
            return out
        if isinstance(v, Mapping):
            obj: dict[str, Any] = {}
            for i, (k, item) in enumerate(v.items()):
                if left <= 0 or i >= 50:
                    obj["…"] = f"{len(v) - i} more members"
                    break
                key = _cut(str(k), 64)
                left -= len(key)
                obj[key] = walk(item, depth + 1)
            return obj
        if isinstance(v, (list, tuple)):
            seq: list[Any] = []
            for i, item in enumerate(v):
                if left <= 0 or i >= 50:
                    seq.append(f"… {len(v) - i} more items")
                    break
                seq.append(walk(item, depth + 1))
            return seq
        return _cut(type(v).__name__, 64)

    return walk(value, 0)


def problem_body(status: int, code: str, detail: str, instance: str | None = None, **extra: Any) -> dict[str, Any]:
    """The RFC 9457 members, every one bounded in size (see :func:`bounded`)."""
    body: dict[str, Any] = {
        "type": "about:blank",
        "title": HTTPStatus(status).phrase,
        "status": status,
        "detail": _cut(str(detail), MAX_DETAIL_CHARS),
        "code": code,
    }
    if instance is not None:
        body["instance"] = _cut(instance, 256)
    body.update(bounded(extra))
    return body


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


def planning_status(error: PlanningError) -> int:
    """HTTP status of a planner refusal: 413 for an oversized map, 422 for the rest."""
    return 413 if isinstance(error, MapTooLarge) else 422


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
        return 422, "invalid_map" if first.get("type") == "invalid_map" else "invalid_request"
    if (loc[:2] == ["body", "map"] and "preset" not in loc[2:]) or loc[:2] in (["body", "grid"], ["body", "format"]):
        return 422, "invalid_map"
    return 422, "invalid_parameter"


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
        if isinstance(exc.__cause__, RecursionError):  # FastAPI's body parsing: json.loads ran out of stack
            code = "json_too_deep"
            detail = "the JSON body is nested too deeply to parse (the limit is near 1000 levels)"
        elif isinstance(exc.__cause__, ValueError) and "json" in request.headers.get("content-type", ""):
            # json.loads failing otherwise than with JSONDecodeError: e.g. a 5000-digit number
            code = "malformed_json"
            detail = f"the request body is not JSON this service can read: {exc.__cause__}"
        return problem_response(
            exc.status_code,
            code,
            detail,
            instance=request.url.path,
            headers=dict(exc.headers or {}),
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
