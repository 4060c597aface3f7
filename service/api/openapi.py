"""OpenAPI touches, so that the document is the service (``tests/service/test_schemathesis.py`` holds it to that).

* every error is documented as ``application/problem+json`` with the ``Problem`` schema,
  FastAPI's own 422 (``HTTPValidationError``) included: our handler answers it as a problem;
* the limits this server was started with are stated where a request can exceed them
  (``wait`` and ``timeout_s`` maxima from the settings), so a request the document calls
  valid is not refused for them;
* a fixed-length homogeneous tuple (``[x, y]``) is written ``items`` + ``minItems`` +
  ``maxItems`` instead of ``prefixItems``: the same constraint, valid in every JSON Schema
  draft (schemathesis turned the ``prefixItems`` of ``PresetInfo`` into a Draft 4 ``items``
  list and then rejected the operation as invalid OpenAPI 3.1, so it was never tested).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from ..errors import PROBLEM_JSON
from ..settings import Settings
from .schemas import Problem

__all__ = ["install_openapi", "problem_responses"]

_DESCRIPTIONS = {
    400: "Malformed JSON (`malformed_json`), a bad header (`invalid_parameter`) or a Host this server does not answer to (`host_not_allowed`).",
    401: "A key is needed and missing, malformed, unknown or revoked (`unauthorized`, with WWW-Authenticate).",
    404: "Unknown id (`not_found`).",
    409: "The job already finished (`job_finished`).",
    413: "Body over the size limit (`body_too_large`) or map over the cell limit (`map_too_large`).",
    422: "Invalid input; `code` says which (`invalid_map`, `start_blocked`, `invalid_parameter`, `closed_environment`, …).",
    429: (
        "Over the key's rate (`rate_limited`), its queued-jobs cap (`quota_exceeded`), or too many failed "
        "authentications from this address (`rate_limited`), with Retry-After."
    ),
    503: (
        "Queue full (`queue_full`), database unavailable (`storage_unavailable`), not ready (`not_ready`) or "
        "every connection busy (`too_many_connections`), with Retry-After."
    ),
}


def problem_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """``responses=`` entries for the given error statuses (problem+json bodies)."""
    return {s: {"model": Problem, "description": _DESCRIPTIONS.get(s, "Error.")} for s in statuses}


def _walk(node: Any, visit: Callable[[dict[str, Any]], None]) -> None:
    if isinstance(node, dict):
        visit(node)
        for value in node.values():
            _walk(value, visit)
    elif isinstance(node, list):
        for value in node:
            _walk(value, visit)


def _plain_tuple(node: dict[str, Any]) -> None:
    """``prefixItems: [S, S]`` (exactly that long) as ``items: S`` with the same length bounds."""
    prefix = node.get("prefixItems")
    if (
        isinstance(prefix, list)
        and prefix
        and all(p == prefix[0] for p in prefix)
        and node.get("minItems") == node.get("maxItems") == len(prefix)
        and "items" not in node
    ):
        node["items"] = node.pop("prefixItems")[0]


def _set_maximum(schema: dict[str, Any], maximum: float) -> None:
    """The maximum on a number schema, or on the number branch of ``anyOf: [number, null]``."""
    for branch in schema.get("anyOf", [schema]):
        if branch.get("type") == "number":
            branch["maximum"] = maximum


def _limits(schema: dict[str, Any], settings: Settings) -> None:
    """State this server's ``wait`` and ``timeout_s`` maxima where requests carry them."""
    for path in schema.get("paths", {}).values():
        for op in path.values():
            for param in op.get("parameters", []):
                if param.get("name") == "wait" and param.get("in") == "query":
                    _set_maximum(param["schema"], settings.max_wait_s)
    components = schema.get("components", {}).get("schemas", {})
    for name, model in components.items():
        props = model.get("properties", {})
        if "timeout_s" in props:
            _set_maximum(props["timeout_s"], settings.max_timeout_s)
        if name.startswith("Body_") and "wait" in props:  # multipart forms (POST /scen)
            _set_maximum(props["wait"], settings.max_wait_s)


def _problems(schema: dict[str, Any]) -> None:
    """Error bodies under problem+json, FastAPI's 422 ``HTTPValidationError`` as a ``Problem``."""
    for path in schema.get("paths", {}).values():
        for op in path.values():
            for status, resp in op.get("responses", {}).items():
                if not (status.isdigit() and int(status) >= 400):
                    continue
                content = resp.get("content")
                if content and "application/json" in content:
                    resp["content"] = content = {PROBLEM_JSON: content.pop("application/json")}
                body = (content or {}).get(PROBLEM_JSON, {})
                if body.get("schema", {}).get("$ref", "").endswith("/HTTPValidationError"):
                    body["schema"] = {"$ref": "#/components/schemas/Problem"}
                    resp["description"] = _DESCRIPTIONS[422]
    components = schema.get("components", {}).get("schemas", {})
    for unused in ("HTTPValidationError", "ValidationError"):
        components.pop(unused, None)


def install_openapi(app: FastAPI, settings: Settings) -> None:
    """Generate the schema once, with the touches above."""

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
        _problems(schema)
        _limits(schema, settings)
        _walk(schema, _plain_tuple)
        app.openapi_schema = schema
        return schema

    app.openapi = openapi  # type: ignore[method-assign]
