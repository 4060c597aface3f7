"""Schemas of map versions (issue 24): ``PATCH /maps/{id}``, ``GET /maps/{id}/versions`` and
``POST /maps/{id}/check``.

Kept apart from :mod:`service.api.schemas` (the plan's family) like each job kind keeps its
own; the same strict rules hold: finite numbers, no unknown fields.
"""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any, Literal

from pydantic import BaseModel, Discriminator, Field, StrictBool, Tag, model_validator

from .schemas import MapInfo, NonNegative, Number, Point, UnitsName, _Strict

__all__ = [
    "CHECK_EXAMPLES",
    "PATCH_EXAMPLES",
    "CellsChange",
    "Change",
    "ChangeEffect",
    "ChangeSummary",
    "CheckRequest",
    "CheckResponse",
    "MapChange",
    "MapVersions",
    "PathCheck",
    "PolygonChange",
    "RectChange",
    "VersionInfo",
    "VersionedMapInfo",
]

MAX_CHANGES = 1000
"""Changes in one PATCH (each may cover any number of cells)."""
MAX_PATHS = 1000
"""Paths (or jobs) one check takes."""

_BLOCKED = Field(description="`true` blocks the cells the change covers, `false` frees them.")


class RectChange(_Strict):
    """A rectangle. In cells: `[x0, y0, x1, y1]` covers the cells x0..x1, y0..y1 inclusive (integers,
    x0 <= x1, y0 <= y1). In metres: the rectangle of the map frame with those corners, covering the
    cells whose centres lie inside it or on its edge (as a polygon does)."""

    rect: Annotated[tuple[Number, Number, Number, Number], Field(description="`[x0, y0, x1, y1]`.")]
    blocked: StrictBool = _BLOCKED


class PolygonChange(_Strict):
    """A polygon (at least 3 vertices, in `units`), covering the cells whose centres lie inside it or
    on its boundary (even-odd rule where it crosses itself)."""

    polygon: Annotated[list[Point], Field(max_length=10_000, description="Vertices `[x, y]`, in order.")]
    blocked: StrictBool = _BLOCKED


class CellsChange(_Strict):
    """Single cells: `[x, y]` cell indices in cells; in metres, the cells holding those points."""

    cells: Annotated[list[Point], Field(min_length=1, description="`[x, y]` per cell.")]
    blocked: StrictBool = _BLOCKED


def _change_kind(value: Any) -> str | None:
    keys = (
        value.keys()
        if isinstance(value, dict)
        else (set(type(value).model_fields) if isinstance(value, BaseModel) else ())
    )
    for kind in ("rect", "polygon", "cells"):
        if kind in keys:
            return kind
    return None


Change = Annotated[
    Annotated[RectChange, Tag("rect")]
    | Annotated[PolygonChange, Tag("polygon")]
    | Annotated[CellsChange, Tag("cells")],
    Discriminator(
        _change_kind,
        custom_error_type="invalid_parameter",
        custom_error_message="a change has one of the keys rect, polygon or cells",
    ),
]


class MapChange(_Strict):
    """The body of `PATCH /maps/{id}`: changes applied in order to the map's grid."""

    units: UnitsName = Field("cells", description="`cells` (cell indices) or `metres` (the map frame; needs a frame).")
    changes: Annotated[list[Change], Field(min_length=1, max_length=MAX_CHANGES)]


class ChangeEffect(BaseModel):
    blocked: int = Field(description="Cells that were free (or unknown) and are blocked now.")
    freed: int = Field(description="Cells that were blocked (or unknown) and are free now.")


class VersionedMapInfo(MapInfo):
    """A map with its place in a lineage (what `PATCH /maps/{id}` answers)."""

    parent: str | None = Field(None, description="The map this version was made from (null for a map uploaded whole).")
    change: dict[str, Any] | None = Field(
        None,
        description="The change that made it, as sent (`units`, `changes`), with its `effect` (cells blocked, freed).",
    )


class ChangeSummary(BaseModel):
    units: UnitsName
    changes: int = Field(description="How many changes the PATCH had.")
    kinds: list[Literal["rect", "polygon", "cells"]] = Field(
        description="The kind of each change, in order (first 50)."
    )
    effect: ChangeEffect


class VersionInfo(BaseModel):
    id: str
    parent: str | None
    created_at: dt.datetime
    blocked_cells: int
    depth: int = Field(description="Changes from the root (0 for the root).")
    relation: Literal["ancestor", "self", "descendant"]
    children: list[str] = Field(description="Versions made from this one (among those listed).")
    change: ChangeSummary | None = Field(description="What made it from its parent (the whole change: GET /maps/{id}).")


class MapVersions(BaseModel):
    """The lineage of a map: its ancestors back to the root, itself, and every version made from it."""

    id: str = Field(description="The map asked about.")
    root: str = Field(description="The first version of this lineage (a map uploaded whole).")
    latest: str = Field(
        description="The most recently created of this map and its descendants: the version to plan on next."
    )
    heads: list[str] = Field(
        description="This map's versions nothing was made from yet (one per branch; `[id]` when none), newest first."
    )
    versions: list[VersionInfo] = Field(
        description="Root first, then down to this map, then its descendants by creation."
    )
    truncated: bool = Field(description="True when the lineage had more versions than listed.")


def _one_of_jobs_or_paths(model: CheckRequest) -> CheckRequest:
    if (model.jobs is None) == (model.paths is None):
        raise ValueError("give exactly one of jobs or paths")
    if model.jobs is not None and model.clearance is not None:
        raise ValueError("clearance goes with paths; a job is checked at its own clearance")
    return model


class CheckRequest(_Strict):
    """The body of `POST /maps/{id}/check`: stored jobs (their own path and clearance), or paths."""

    jobs: (
        Annotated[list[Annotated[str, Field(min_length=1, max_length=64)]], Field(min_length=1, max_length=MAX_PATHS)]
        | None
    ) = Field(
        None,
        description="Job ids: each path of each job (a plan's path, a batch's pairs, a tour's legs), at its clearance.",
    )
    paths: (
        Annotated[list[Annotated[list[Point], Field(min_length=1)]], Field(min_length=1, max_length=MAX_PATHS)] | None
    ) = Field(None, description="Polylines `[[x, y], ...]` in `units`.")
    units: UnitsName = Field("cells", description="Units of `paths`, `clearance` and the answer's points.")
    clearance: NonNegative | None = Field(
        None, description="Safety distance for `paths` (as in POST /plan), in `units`; default 0."
    )
    layers: (
        Annotated[list[Annotated[str, Field(min_length=1, max_length=40)]], Field(max_length=32)] | Literal["all"] | None
    ) = Field(
        None,
        description="Layers of this map to check against as well (`POST /maps/{id}/layers`; `\"all\"`: every one of "
        "yours in force): which paths a new keepout zone or obstacle breaks. Speed zones block nothing.",
    )

    _check = model_validator(mode="after")(_one_of_jobs_or_paths)


class FirstInfeasible(BaseModel):
    segment: int = Field(
        description="Index of the first infeasible segment (`path[segment] -> path[segment + 1]`); 0 for a one-point path."
    )
    point: list[float] = Field(
        description="Where the path first stops being feasible, in `units` (the point where it enters the obstacle)."
    )
    point_cells: list[float] = Field(description="The same point in cells.")
    cell: list[int] | None = Field(
        description="The blocked cell `[x, y]` whose (dilated) square the path enters there; null when it leaves the map."
    )
    layer: str | None = Field(None, description="The layer whose cell the path enters there, when it is a layer's.")
    reason: Literal["blocked", "pinch", "out_of_bounds"] = Field(
        description="`blocked`: into an obstacle (or its clearance); `pinch`: through a corner where two blocked squares meet diagonally; `out_of_bounds`: out of the map (shrunk by the clearance)."
    )


class PathCheck(BaseModel):
    index: int = Field(description="Position in the answer (jobs: their paths in order).")
    job: str | None = Field(None, description="The job the path comes from (with `jobs`).")
    path_index: int | None = Field(None, description="Which path of that job (a batch's pair, a tour's leg).")
    clearance: float = Field(description="The clearance it was checked at, in `units`.")
    feasible: bool | None = Field(description="Still feasible on this map version; null when the job has no path.")
    first_infeasible: FirstInfeasible | None = None
    note: str | None = Field(None, description="Why a job's path could not be checked.")


class CheckResponse(BaseModel):
    map_id: str
    units: UnitsName
    layers: list[str] = Field(default_factory=list, description="The layers checked against (in force).")
    feasible: int = Field(description="Paths still feasible.")
    infeasible: int = Field(description="Paths the map now blocks.")
    results: list[PathCheck]


PATCH_EXAMPLES: dict[str, Any] = {
    "rect": {
        "summary": "Block a pallet's cells",
        "value": {"units": "cells", "changes": [{"rect": [10, 4, 12, 9], "blocked": True}]},
    },
    "metres": {
        "summary": "A polygon and a cell in metres (a map with a frame)",
        "value": {
            "units": "metres",
            "changes": [
                {"polygon": [[1.0, 1.0], [2.5, 1.0], [2.5, 2.0]], "blocked": True},
                {"cells": [[0.25, 0.25]], "blocked": False},
            ],
        },
    },
}
CHECK_EXAMPLES: dict[str, Any] = {
    "paths": {"summary": "Paths in cells", "value": {"paths": [[[1, 1], [10, 10], [22, 30]]], "clearance": 0.2}},
    "jobs": {"summary": "Stored jobs", "value": {"jobs": ["5f0c3c1e-7a47-4a8e-9a5c-5d1f2b8a0e11"]}},
}
