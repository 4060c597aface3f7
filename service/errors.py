"""Every refusal the service makes, as one family of exceptions with the docs/design.md §4 ``code``.

Each :class:`ApiError` carries its HTTP status and stable ``code``; :mod:`service.api.problems` turns
them (and the planner library's typed errors) into RFC 9457 problem+json. This module also bounds
what a refusal echoes: ``detail`` is cut at ``MAX_DETAIL_CHARS`` and every other member is shrunk by
:func:`bounded`, so a hostile input never comes back as a huge reply. No web imports: workers and
guards use it too.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from http import HTTPStatus
from typing import Any

from planners import MapTooLarge, PlanningError

__all__ = [
    "MAX_DETAIL_CHARS",
    "PROBLEM_JSON",
    "ApiError",
    "BodyTooLarge",
    "ChangeOutOfBounds",
    "ClosedEnvironment",
    "EmptyPolygon",
    "ExperimentFinished",
    "HeadersTooLarge",
    "HostNotAllowed",
    "IdempotencyConflict",
    "InvalidFootprint",
    "InvalidIdempotencyKey",
    "InvalidPolygon",
    "JobFinished",
    "MalformedBody",
    "MissingStartYaw",
    "NoMapFrame",
    "NotFound",
    "NotReady",
    "QueueFull",
    "QuotaExceeded",
    "RateLimited",
    "RequestTimeout",
    "Retryable",
    "StorageUnavailable",
    "TooManyCells",
    "TooManyConnections",
    "Unauthorized",
    "UnsupportedContentEncoding",
    "UnsupportedParameter",
    "bounded",
    "planning_status",
    "problem_body",
]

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


class Retryable(ApiError):
    """A refusal that passes (every 429 and 503): the one place that builds ``Retry-After``.

    The seconds come from :meth:`service.settings.Settings.retry_after` at the raise site; they
    are also sent as the ``retry_after_s`` member, which :mod:`service.client` reads.
    """

    def __init__(self, detail: str, *, retry_after_s: int, **extra: Any) -> None:
        super().__init__(detail, headers={"Retry-After": str(retry_after_s)}, retry_after_s=retry_after_s, **extra)


class NotFound(ApiError):
    status, code = 404, "not_found"


class QueueFull(Retryable):
    status, code = 503, "queue_full"


class StorageUnavailable(Retryable):
    """The job database cannot take a write now (locked, read-only, full, unreachable)."""

    status, code = 503, "storage_unavailable"


class JobFinished(ApiError):
    """DELETE of a job that already reached a terminal state."""

    status, code = 409, "job_finished"


class ClosedEnvironment(ApiError):
    status, code = 422, "closed_environment"


class NotReady(Retryable):
    status, code = 503, "not_ready"


class TooManyConnections(Retryable):
    """Every connection slot is busy with a request: only the probes are answered past the cap."""

    status, code = 503, "too_many_connections"


class HostNotAllowed(ApiError):
    """A ``Host`` this service does not answer to (a DNS-rebinding page names its own host)."""

    status, code = 400, "host_not_allowed"


class HeadersTooLarge(ApiError):
    status, code = 431, "headers_too_large"


class RequestTimeout(ApiError):
    """Headers or a body that did not arrive in time (``GRIDPLAN_HEADER_TIMEOUT_S``, ``GRIDPLAN_BODY_TIMEOUT_S``)."""

    status, code = 408, "request_timeout"


class BodyTooLarge(ApiError):
    status, code = 413, "body_too_large"


class MalformedBody(ApiError):
    """A body that cannot be read: broken gzip, or the client left before it ended."""

    status, code = 400, "malformed_body"


class UnsupportedContentEncoding(ApiError):
    status, code = 415, "unsupported_content_encoding"


MAX_DETAIL_CHARS = 1024
"""Longest ``detail`` sent: messages may quote input, and input may be megabytes."""
MAX_EXTRA_BUDGET = 1024
"""What the other members (``details``, ``errors``) may spend: one per value plus string lengths."""


class UnsupportedParameter(PlanningError):
    """A field the chosen algorithm does not take (``kinematics`` on ``astar``; ``robot_radius`` is
    ``hybrid``'s only for now): refused rather than silently ignored. ``details.parameter`` names it."""

    code = "unsupported_parameter"


class MissingStartYaw(PlanningError):
    """``hybrid`` without the start's yaw: a vehicle that cannot turn on the spot must know where it faces."""

    code = "missing_start_yaw"


class InvalidFootprint(PlanningError):
    """A vehicle outline that is not a simple polygon of at least three vertices with an area
    (or both or neither of ``robot_radius`` and ``footprint`` for ``hybrid``)."""

    code = "invalid_footprint"


class NoMapFrame(ApiError):
    """``units: metres`` on a map without a world frame."""

    status, code = 422, "no_map_frame"


class ChangeOutOfBounds(ApiError):
    """A map change (PATCH /maps/{id}) that reaches outside the map; ``details`` names the change."""

    status, code = 422, "change_out_of_bounds"


class InvalidPolygon(ApiError):
    """A change's polygon that is not one (fewer than 3 vertices)."""

    status, code = 422, "invalid_polygon"


class EmptyPolygon(ApiError):
    """A change's polygon (or metres rectangle) with no area, or covering no cell centre."""

    status, code = 422, "empty_polygon"


class TooManyCells(ApiError):
    """A PATCH listing more cells and polygon vertices than one request may."""

    status, code = 422, "too_many_cells"


class ExperimentFinished(ApiError):
    """DELETE of an experiment that is already done or cancelled."""

    status, code = 409, "experiment_finished"


class Unauthorized(ApiError):
    status, code = 401, "unauthorized"

    def __init__(self, detail: str) -> None:
        super().__init__(detail, headers={"WWW-Authenticate": 'Bearer realm="gridplan"'})


class IdempotencyConflict(ApiError):
    status, code = 422, "idempotency_conflict"


class InvalidIdempotencyKey(ApiError):
    status, code = 400, "invalid_parameter"


class RateLimited(Retryable):
    status, code = 429, "rate_limited"


class QuotaExceeded(Retryable):
    status, code = 429, "quota_exceeded"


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


def planning_status(error: PlanningError) -> int:
    """HTTP status of a planner refusal: 413 for an oversized map, 422 for the rest."""
    return 413 if isinstance(error, MapTooLarge) else 422


