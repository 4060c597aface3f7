"""Schemas of map layers (issue 24): ``POST /maps/{id}/layers`` and what it answers.

A layer is drawn over one stored map without changing it: keepout zones and temporary
obstacles block their cells for the plans that name them, a speed zone makes its cells
costlier (Nav2's speed filter, turned into the cost objective of DESIGN §1c). Zones use the
shapes of ``PATCH /maps/{id}`` and the same rule: a shape covers the cells whose centres lie
in it. The strict rules of :mod:`service.api.schemas` hold.
"""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any, Literal

from pydantic import BaseModel, Discriminator, Field, StrictBool, Tag, model_validator
from pydantic_core import PydanticCustomError

from .schemas import FormatMap, Number, Point, Positive, UnitsName, _Strict

__all__ = [
    "LAYER_EXAMPLES",
    "LayerInfo",
    "LayerKind",
    "LayerList",
    "LayerRequest",
    "Zone",
]

MAX_ZONES = 1000
LayerKind = Literal["keepout", "speed", "obstacles", "costmap"]


class RectZone(_Strict):
    """A rectangle: in cells `[x0, y0, x1, y1]` covers the cells x0..x1, y0..y1 inclusive; in metres the
    rectangle of the map frame with those corners (cells whose centres lie in it or on its edge)."""

    rect: Annotated[tuple[Number, Number, Number, Number], Field(description="`[x0, y0, x1, y1]`.")]


class PolygonZone(_Strict):
    """A polygon (at least 3 vertices): the cells whose centres lie inside it or on its boundary."""

    polygon: Annotated[list[Point], Field(max_length=10_000, description="Vertices `[x, y]`, in order.")]


class CellsZone(_Strict):
    """Single cells: `[x, y]` cell indices in cells; in metres, the cells holding those points."""

    cells: Annotated[list[Point], Field(min_length=1, description="`[x, y]` per cell.")]


def _zone_kind(value: Any) -> str | None:
    keys = value.keys() if isinstance(value, dict) else (set(type(value).model_fields) if isinstance(value, BaseModel) else ())
    for kind in ("rect", "polygon", "cells"):
        if kind in keys:
            return kind
    return None


Zone = Annotated[
    Annotated[RectZone, Tag("rect")] | Annotated[PolygonZone, Tag("polygon")] | Annotated[CellsZone, Tag("cells")],
    Discriminator(
        _zone_kind,
        custom_error_type="invalid_parameter",
        custom_error_message="a zone has one of the keys rect, polygon or cells",
    ),
]


def _refuse(message: str) -> PydanticCustomError:
    return PydanticCustomError("invalid_parameter", message)


def _consistent(model: LayerRequest) -> LayerRequest:
    shapes = (model.zones is not None) + (model.polygons is not None) + (model.mask is not None) + (model.costmap is not None)
    if shapes != 1:
        raise _refuse("give exactly one of zones, polygons, mask or costmap")
    if model.costmap is not None and model.kind != "costmap":
        raise _refuse("a costmap (Nav2's 0..255 values) is the body of a costmap layer")
    mask_speeds = model.kind == "speed" and model.mask is not None
    if (model.base is not None or model.multiplier is not None) and not mask_speeds:
        raise _refuse("base and multiplier belong to a speed layer from a mask (Nav2's speed filter)")
    if mask_speeds:
        if model.speed_limit is not None or model.cost is not None:
            raise _refuse("a speed mask's limits come from its values (base + multiplier × value): no speed_limit or cost")
        if model.speed_unit == "m/s" and model.max_speed is None:
            raise _refuse("speed limits in m/s need max_speed, the robot's full speed in m/s")
    elif model.kind == "speed":
        if (model.speed_limit is None) == (model.cost is None):
            raise _refuse("a speed layer gives exactly one of speed_limit or cost")
        if model.speed_limit is not None:
            if model.speed_unit == "percent" and model.speed_limit > 100:
                raise _refuse("speed_limit in percent is at most 100")
            if model.speed_unit == "m/s" and model.max_speed is None:
                raise _refuse("speed_limit in m/s needs max_speed, the robot's full speed in m/s")
    elif model.speed_limit is not None or model.cost is not None or model.max_speed is not None:
        raise _refuse("speed_limit, max_speed and cost belong to a speed layer")
    if model.kind == "costmap" and model.costmap is None and (model.mask is None or model.mask.format != "ros_occupancy_grid"):
        raise _refuse("a costmap layer is a costmap (nav2_msgs/Costmap) or a mask in format ros_occupancy_grid")
    if model.expires_in_s is not None and model.expires_at is not None:
        raise _refuse("give expires_in_s or expires_at, not both")
    return model


class LayerRequest(_Strict):
    """The body of `POST /maps/{id}/layers`."""

    kind: LayerKind = Field(
        description="`keepout`: cells no path may enter (Nav2's keepout filter); `obstacles`: temporary obstacles "
        "(a pallet), usually with an expiry; `speed`: a zone where the robot is slower, which `astar` and "
        "`thetastar` avoid in proportion (DESIGN §1c); `costmap`: a whole costmap (an OccupancyGrid's 0..100 as "
        "Nav2 publishes one, scaled by 2.52 onto Nav2's costs) that ranks paths as a cost layer."
    )
    name: Annotated[str, Field(min_length=1, max_length=128)] | None = Field(
        None, description="A name to show in answers (a refusal names the zone that cuts the way by it)."
    )
    units: UnitsName = Field("cells", description="Units of the zones' points: `cells`, or `metres` in the map frame.")
    zones: Annotated[list[Zone], Field(min_length=1, max_length=MAX_ZONES)] | None = Field(
        None, description="Shapes as in `PATCH /maps/{id}`: `{\"rect\"}`, `{\"polygon\"}` or `{\"cells\"}`."
    )
    polygons: Annotated[list[list[Point]], Field(min_length=1, max_length=MAX_ZONES)] | None = Field(
        None, description="Polygons `[[x, y], ...]`: the same as zones of `{\"polygon\"}` each."
    )
    mask: FormatMap | None = Field(
        None,
        description="A Nav2 filter mask as a map of the same size. Keepout and obstacles (`ros_occupancy_grid` or "
        "`movingai`): its blocked cells are the layer's (unknown cells are not, unless `unknown_blocked` is sent "
        "true). Speed (`ros_occupancy_grid`, Nav2's speed filter): a value `v` in 1..100 limits the speed to "
        "`base + multiplier·v` in `speed_unit`; 0 and unknown (-1) cells have no limit.",
    )
    costmap: dict[str, Any] | None = Field(
        None,
        description="A costmap layer as `nav2_msgs/Costmap` JSON: `metadata` (`size_x`, `size_y`, `resolution`, `origin` "
        "as a Pose or `[x, y, yaw]`) and row-major `data` of Nav2's values (0 free, 1..252, 253 inscribed, 254 lethal, "
        "255 unknown). Lethal cells block (and unknown ones with `unknown_blocked`); the others rank paths.",
    )
    unknown_blocked: StrictBool = Field(
        False, description="A `costmap`'s unknown cells (255): blocked, instead of costing 252 (Nav2's `allow_unknown`)."
    )
    speed_limit: Positive | None = Field(
        None, description="Speed zones: the limit, in `speed_unit` (Nav2's speed filter)."
    )
    speed_unit: Literal["percent", "m/s"] = Field("percent", description="`percent` of full speed, or `m/s`.")
    max_speed: Positive | None = Field(None, description="The robot's full speed in m/s (needed with `m/s`).")
    base: Number | None = Field(
        None, description="Speed masks: Nav2's `base` (CostmapFilterInfo), default 0: the limit is `base + multiplier·v`."
    )
    multiplier: Number | None = Field(
        None, description="Speed masks: Nav2's `multiplier` (CostmapFilterInfo), default 1."
    )
    cost: Annotated[float, Field(strict=True, ge=0, le=252, allow_inf_nan=False)] | None = Field(
        None, description="Speed zones: a Nav2 cost (0..252) for the zone's cells instead of a limit."
    )
    expires_in_s: Positive | None = Field(None, description="Seconds from now after which the layer no longer applies.")
    expires_at: dt.datetime | None = Field(None, description="When the layer stops applying (RFC 3339, with a zone).")

    _check = model_validator(mode="after")(_consistent)


class LayerInfo(BaseModel):
    """A stored layer."""

    id: str
    map_id: str = Field(description="The map it was posted on (it also applies to versions made from it).")
    kind: LayerKind
    name: str | None
    covered_cells: int = Field(description="Cells the layer covers.")
    speed: float | None = Field(None, description="A speed zone's limit as a fraction of full speed (0..1].")
    speeds: list[float] | None = Field(
        None, description="A speed mask's limits, one per distinct mask value (lowest value first), as fractions of full speed."
    )
    cost: float | None = Field(None, description="A speed zone's Nav2 cost, when given as a cost.")
    created_at: dt.datetime
    expires_at: dt.datetime | None
    expired: bool = Field(description="True once `expires_at` has passed: plans skip it.")
    request: dict[str, Any] = Field(description="The body as sent (a mask without its data).")


class LayerList(BaseModel):
    map_id: str
    layers: list[LayerInfo] = Field(description="Newest first: this map's and those of the versions it was made from.")


LAYER_EXAMPLES: dict[str, Any] = {
    "keepout": {
        "summary": "A keepout zone in metres (a room closed for cleaning)",
        "value": {"kind": "keepout", "name": "cleaning", "units": "metres",
                  "polygons": [[[1.0, 1.0], [2.5, 1.0], [2.5, 2.0], [1.0, 2.0]]]},
    },
    "obstacle": {
        "summary": "A pallet in an aisle for ten minutes, in cells",
        "value": {"kind": "obstacles", "name": "pallet 17", "zones": [{"rect": [40, 12, 43, 15]}], "expires_in_s": 600},
    },
    "speed": {
        "summary": "A ramp at 30 % of full speed",
        "value": {"kind": "speed", "name": "ramp", "zones": [{"rect": [10, 0, 20, 5]}], "speed_limit": 30},
    },
    "costmap": {
        "summary": "A costmap as Nav2 publishes it (nav_msgs/OccupancyGrid, 0..100): paths keep to its low costs",
        "value": {"kind": "costmap", "name": "global costmap", "mask": {
            "format": "ros_occupancy_grid", "occupancy_grid": {
                "info": {"width": 4, "height": 2, "resolution": 0.05, "origin": [0.0, 0.0, 0.0]},
                "data": [0, 20, 60, 99, 0, 10, 50, 98]}}},
    },
    "speed_mask": {
        "summary": "A Nav2 speed filter mask (values 40 and 70 limit the speed to 60 % and 30 %)",
        "value": {"kind": "speed", "name": "speed filter", "base": 100, "multiplier": -1, "mask": {
            "format": "ros_occupancy_grid", "occupancy_grid": {
                "info": {"width": 4, "height": 2, "resolution": 0.05, "origin": [0.0, 0.0, 0.0]},
                "data": [0, 40, 40, 0, 0, 70, 70, 0]}}},
    },
}
