"""OpenAPI touches: every error documented as ``application/problem+json``."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from ..errors import PROBLEM_JSON
from .schemas import Problem

__all__ = ["install_openapi", "problem_responses"]

_DESCRIPTIONS = {
    400: "Malformed JSON (`malformed_json`).",
    401: "A key is needed and missing, malformed, unknown or revoked (`unauthorized`, with WWW-Authenticate).",
    404: "Unknown id (`not_found`).",
    409: "The job already finished (`job_finished`).",
    413: "Body over the size limit (`body_too_large`) or map over the cell limit (`map_too_large`).",
    422: "Invalid input; `code` says which (`invalid_map`, `start_blocked`, `invalid_parameter`, `closed_environment`, …).",
    429: "Over the key's rate (`rate_limited`) or queued-jobs cap (`quota_exceeded`), with Retry-After.",
    503: "Queue full (`queue_full`, with Retry-After) or not ready (`not_ready`).",
}


def problem_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """``responses=`` entries for the given error statuses (problem+json bodies)."""
    return {s: {"model": Problem, "description": _DESCRIPTIONS.get(s, "Error.")} for s in statuses}


def install_openapi(app: FastAPI) -> None:
    """Generate the schema once, with error bodies under ``application/problem+json``."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is not None:
            return app.openapi_schema
        schema = get_openapi(
            title=app.title,
            version=app.version,
            description=app.description,
            routes=app.routes,
            tags=app.openapi_tags,
        )
        for path in schema.get("paths", {}).values():
            for op in path.values():
                for status, resp in op.get("responses", {}).items():
                    content = resp.get("content")
                    if status.isdigit() and int(status) >= 400 and content and "application/json" in content:
                        resp["content"] = {PROBLEM_JSON: content.pop("application/json")}
        app.openapi_schema = schema
        return schema

    app.openapi = openapi  # type: ignore[method-assign]
