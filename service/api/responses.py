"""Responses built without a second validation pass (the models are already valid)."""

from __future__ import annotations

from typing import Any

from fastapi import Response
from pydantic import BaseModel, TypeAdapter

__all__ = ["json_response"]


def json_response(
    model: BaseModel | list[Any],
    status_code: int = 200,
    headers: dict[str, str] | None = None,
) -> Response:
    body = model.model_dump_json() if isinstance(model, BaseModel) else TypeAdapter(type(model)).dump_json(model)
    return Response(body, status_code=status_code, headers=headers, media_type="application/json")
