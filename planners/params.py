"""Algorithm parameters: plain dataclasses whose fields carry their bounds.

Each algorithm module declares ``@dataclass(frozen=True) class XParams`` with fields
made by :func:`bounded`. :func:`build_params` turns a user mapping into an instance or
raises ``invalid_parameter`` naming the field; :func:`describe_params` gives the same
bounds as a JSON-Schema fragment, so the service documents exactly what is checked.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, TypeVar

from .errors import InvalidParameter

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

__all__ = ["bounded", "build_params", "describe_params"]

T = TypeVar("T", bound="DataclassInstance")


def bounded(default: Any, lo: float | None = None, hi: float | None = None, doc: str = "", choices: tuple[Any, ...] | None = None) -> Any:
    """A dataclass field with inclusive bounds (or a fixed set of choices) and a description."""
    return dataclasses.field(default=default, metadata={"min": lo, "max": hi, "doc": doc, "choices": choices})


def _field_type(f: dataclasses.Field[Any]) -> type:
    t = f.type if isinstance(f.type, type) else {"int": int, "float": float, "bool": bool, "str": str}.get(str(f.type), object)
    return t


def build_params(cls: type[T], values: Mapping[str, Any] | None) -> T:
    """Validate ``values`` against ``cls``'s fields; unknown keys and bad values are refused."""
    values = dict(values or {})
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise InvalidParameter(
            f"unknown parameter(s) {', '.join(unknown)}; known: {', '.join(sorted(fields))}",
            details={"unknown": unknown},
        )
    out: dict[str, Any] = {}
    for name, raw in values.items():
        f = fields[name]
        typ = _field_type(f)
        meta = f.metadata
        if typ is int:
            if isinstance(raw, bool) or not isinstance(raw, (int, float)) or (isinstance(raw, float) and not raw.is_integer()):
                raise InvalidParameter(f"parameter {name} must be an integer, got {raw!r}", details={"parameter": name})
            val: Any = int(raw)
        elif typ is float:
            top = sys.float_info.max  # a range test: math.isfinite(float(raw)) overflows on a huge int
            if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not -top <= raw <= top:
                raise InvalidParameter(f"parameter {name} must be a finite number, got {raw!r}", details={"parameter": name})
            val = float(raw)
        elif typ is bool:
            if not isinstance(raw, bool):
                raise InvalidParameter(f"parameter {name} must be true or false, got {raw!r}", details={"parameter": name})
            val = raw
        else:
            val = raw
        if meta.get("choices") is not None and val not in meta["choices"]:
            raise InvalidParameter(f"parameter {name} must be one of {list(meta['choices'])}, got {raw!r}", details={"parameter": name})
        lo, hi = meta.get("min"), meta.get("max")
        if (lo is not None and val < lo) or (hi is not None and val > hi):
            raise InvalidParameter(f"parameter {name} must lie in [{lo}, {hi}], got {raw!r}", details={"parameter": name})
        out[name] = val
    return cls(**out)


def describe_params(cls: type) -> dict[str, Any]:
    """JSON-Schema object for ``cls`` (types, defaults, bounds, descriptions)."""
    props: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        typ = _field_type(f)
        schema: dict[str, Any] = {"type": {int: "integer", float: "number", bool: "boolean", str: "string"}.get(typ, "string")}
        schema["default"] = f.default
        if f.metadata.get("min") is not None:
            schema["minimum"] = f.metadata["min"]
        if f.metadata.get("max") is not None:
            schema["maximum"] = f.metadata["max"]
        if f.metadata.get("choices") is not None:
            schema["enum"] = list(f.metadata["choices"])
        if f.metadata.get("doc"):
            schema["description"] = f.metadata["doc"]
        props[f.name] = schema
    return {"type": "object", "properties": props, "additionalProperties": False}
