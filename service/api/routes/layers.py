"""Map layers (issue 24): keepout zones, speed zones and temporary obstacles over a stored map.

``POST /maps/{id}/layers`` rasterises the zones (or a keepout mask) once and stores the
covered cells; a plan, batch, matrix or tour applies the layers it names
(``"map": {"id", "layers": [...]}``) without the map itself changing. Layers belong to the
key that posted them and apply to their map and to every version made from it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import uuid
import zlib
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Body, File, Form, Path, Response, UploadFile
from fastapi.concurrency import run_in_threadpool

from planners import InvalidParameter

from ...errors import NotFound
from ...guards.auth import Caller
from ...guards.idempotency import from_header, lookup
from ...maps.formats import decode_upload
from ...maps.layers import (
    Layer,
    costmap_blocks,
    costmap_values,
    decoded_mask,
    layer_cells,
    mask_of,
    nav2_costmap,
    speed_fraction,
    speed_mask_of,
)
from ...maps.packing import pack
from ...storage import layers as layer_sql
from ...storage.models import utcnow
from ..bodyroute import StreamedJsonRoute
from ..deps import CallerDep, IdemHeader, StateDep
from ..layer_schemas import LAYER_EXAMPLES, LayerInfo, LayerList, LayerRequest
from ..openapi import problem_responses
from ..responses import json_response
from .maps import MapId
from .stored import stored_map

__all__ = ["router"]

router = APIRouter(tags=["maps"], route_class=StreamedJsonRoute)

LayerId = Annotated[str, Path(pattern="^lyr_[0-9a-f]{32}$", description="The layer's id (`lyr_` and 32 hex digits).")]

_POST_DESCRIPTION = """\
Stores a layer over this map and answers its `id` (201, `Location`). The map does not change: a request applies
the layers it names with `"map": {"id": ..., "layers": [ids]}` (or `"layers": "all"`), on this map or on any
version made from it, and its job records which it applied (`request.layers`).

- `keepout`: no path enters its cells (Nav2's keepout filter). A start or goal inside one is refused as blocked;
  when the layers cut every way, the plan fails with `closed_environment` naming them (`details.layers`).
- `obstacles`: the same, for temporary obstacles; with `expires_in_s` or `expires_at` they stop applying then.
- `speed`: a zone with `speed_limit` (percent, or m/s with `max_speed`) or a Nav2 `cost`. `POST /plan` ranks paths
  by the cost objective of DESIGN §1c with the zone's cells at that cost (the maximum with the request's own
  `cost` layer): a limit `s` (a fraction of full speed) costs `min(252, 252·(1/s − 1)/weight)`, so a cell's factor
  is the time to cross it, up to `1 + weight`. Other kinds refuse a speed layer (`unsupported_parameter`).
  Or a Nav2 speed filter `mask` (`ros_occupancy_grid`): a cell of value `v` in 1..100 is limited to
  `base + multiplier·v` (default base 0, multiplier 1) in `speed_unit`; 0 and unknown cells have no limit; the
  layer answers its distinct limits in `speeds`. A value whose limit is not in (0, 100] % (or not above 0 m/s) is
  refused (`invalid_parameter`, naming the value).

Zones are shapes as in `PATCH /maps/{id}` (`rect`, `polygon`, `cells`; a shape covers the cells whose centres lie
in it) in `units`; `polygons` is a list of polygons. A `mask` is a Nav2 keepout mask sent as a map of the same
size. Refusals (nothing is stored): `invalid_parameter`, `no_map_frame`, `change_out_of_bounds`, `invalid_polygon`,
`empty_polygon`, `too_many_cells`, `mask_mismatch`, `invalid_map`, `idempotency_conflict`, `not_found`.
"""


def _info(layer: Layer) -> LayerInfo:
    now = utcnow()
    return LayerInfo(
        id=layer.id,
        map_id=layer.map_id,
        kind=layer.kind,
        name=layer.name,
        covered_cells=layer.covered,
        speed=layer.speed,
        speeds=None if layer.speeds is None else list(layer.speeds),
        cost=layer.cost,
        created_at=layer.created_at,
        expires_at=layer.expires_at,
        expired=layer.expired(now),
        request=layer.definition,
    )


def _definition(body: LayerRequest) -> dict[str, Any]:
    sent = body.model_dump(mode="json", exclude_none=True)
    if "mask" in sent:  # the cells are stored; the mask's data would only double them
        sent["mask"] = {k: v for k, v in sent["mask"].items() if k not in ("occupancy_grid", "text")}
    if "costmap" in sent:  # so are a costmap's values
        sent["costmap"] = {k: v for k, v in sent["costmap"].items() if k != "data"}
    return sent


@router.post(
    "/maps/{map_id:sha256}/layers",
    response_model=LayerInfo,
    status_code=201,
    summary="Add a layer to a map: keepout, speed zone or temporary obstacles",
    description=_POST_DESCRIPTION,
    responses=problem_responses(400, 404, 413, 422),
)
async def post_layer(
    map_id: MapId,
    body: Annotated[LayerRequest, Body(openapi_examples=LAYER_EXAMPLES)],
    state: StateDep,
    caller: CallerDep,
    idempotency_key: IdemHeader = None,
) -> Response:
    sent = body.model_dump(mode="json")
    idem = from_header(idempotency_key, caller.name, f"/maps/{map_id}/layers", sent)
    store = state.store
    if idem is not None:
        earlier = await run_in_threadpool(store.read, lookup, idem, utcnow())
        if earlier is not None:
            return await _answer_existing(earlier, map_id, state, caller, 200)
    parent = await stored_map(map_id, state)
    max_cells = state.settings.max_cells
    if body.costmap is not None:  # the schema allows it on a costmap layer only
        values = await run_in_threadpool(nav2_costmap, body.costmap, parent, max_cells)
        drawn = _costmap_cells(values, body.unknown_blocked)
    elif body.kind in VALUED and body.mask is not None:
        data = await run_in_threadpool(decoded_mask, body.mask, max_cells)
        drawn = await run_in_threadpool(_valued_cells, body.kind, data, parent, body, body.unknown_blocked)
    else:
        drawn = _Cells(await run_in_threadpool(layer_cells, body, parent, max_cells))
    now = utcnow()
    row = _row(map_id, caller, body.kind, body.name, drawn, now, layer_sql.expires(now, body.expires_in_s, body.expires_at),
               speed=speed_fraction(body), cost=body.cost, definition=_definition(body))  # fmt: skip
    return await _stored(row, idem, map_id, state, caller)


VALUED = ("speed", "costmap")
"""Kinds whose mask gives each cell a value (a speed limit, a cost), not just in or out."""


@dataclasses.dataclass(frozen=True)
class _Cells:
    """What a layer covers as stored: its cells, and a speed mask's levels or a costmap's values."""

    cells: Any
    """The cells it covers (a costmap: the cells it blocks)."""
    levels: bytes | None = None
    speeds: tuple[float, ...] | None = None
    covered: int | None = None
    """Cells it covers when not ``cells``' count (a costmap: the cells with a cost)."""


def _costmap_cells(values: Any, unknown_blocked: bool) -> _Cells:
    return _Cells(costmap_blocks(values, unknown_blocked), zlib.compress(values.tobytes(), 6), None,
                  int(np.count_nonzero(values)))  # fmt: skip


def _valued_cells(kind: str, data: Any, parent: Any, speeds: Any, unknown_blocked: bool) -> _Cells:
    """A decoded speed or costmap mask on ``parent`` (``speeds``: the request's base, multiplier and units)."""
    if kind == "costmap":
        return _costmap_cells(costmap_values(data, parent), unknown_blocked)
    mask = speed_mask_of(data, parent, speeds)
    return _Cells(mask.covered, mask.packed_levels(), mask.speeds)


def _row(
    map_id: str, caller: Caller, kind: str, name: str | None, drawn: _Cells, now: Any, expires_at: Any, *,
    speed: float | None = None, cost: float | None = None, definition: dict[str, Any],
) -> dict[str, Any]:  # fmt: skip
    """A ``map_layers`` row."""
    cells = drawn.cells
    return {
        "id": f"lyr_{uuid.uuid4().hex}",
        "map_id": map_id,
        "owner": caller.name,
        "kind": kind,
        "name": name,
        "cells": pack(cells).cells,
        "covered": int(cells.sum()) if drawn.covered is None else drawn.covered,
        "speed": speed,
        "cost": cost,
        "levels": drawn.levels,
        "speeds": None if drawn.speeds is None else list(drawn.speeds),
        "definition": definition,
        "created_at": now,
        "expires_at": expires_at,
    }


async def _stored(row: dict[str, Any], idem: Any, map_id: str, state: StateDep, caller: Caller) -> Response:
    """Write the layer (or find the one a retry's first attempt wrote) and answer it."""
    store = state.store
    stored = await store.writer.submit(lambda conn: layer_sql.store_layer(conn, row, idem))
    if stored != row["id"]:  # a retry that raced its first attempt
        return await _answer_existing(stored, map_id, state, caller, 200)
    layer = Layer(**{k: row[k] for k in row if k != "speeds"}, speeds=None if row["speeds"] is None else tuple(row["speeds"]))
    location = f"/maps/{map_id}/layers/{layer.id}"
    return json_response(_info(layer), 201, {"Location": location})


async def _answer_existing(layer_id: str, map_id: str, state: StateDep, caller: Caller, status: int) -> Response:
    layer = await _visible(layer_id, map_id, state, caller)
    return json_response(_info(layer), status, {"Location": f"/maps/{map_id}/layers/{layer.id}"})


async def _visible(layer_id: str, map_id: str, state: StateDep, caller: Caller) -> Layer:
    found = await run_in_threadpool(state.store.read, layer_sql.layers_by_id, [layer_id], lambda _i: None)
    if not found or found[0].map_id != map_id or not caller.may_see(found[0].owner):
        raise NotFound(f"no layer {layer_id!r} on map {map_id}")
    return found[0]


@router.post(
    "/maps/{map_id:sha256}/layers/upload",
    response_model=LayerInfo,
    status_code=201,
    summary="Add a keepout or speed mask (a Nav2 filter mask's YAML and image) to a map",
    description=(
        "Multipart, as `POST /maps/upload`: `image` (PGM/PNG) and optionally `yaml` (its map_server YAML). It must have "
        "the map's size (and, when both have a frame, the same resolution and origin), else 422 `mask_mismatch`. "
        "`kind` `keepout` or `obstacles`: the mask's blocked cells (occupancy at or above `threshold`) are the layer's. "
        "`kind` `speed` (Nav2's speed filter; the YAML is needed, usually `mode: scale`): a cell of occupancy `v` in "
        "1..100 limits the speed to `base + multiplier·v` in `speed_unit` (0 and unknown: no limit), as in "
        "`POST /maps/{id}/layers`. `name` and `expires_in_s` as there."
    ),
    responses=problem_responses(400, 404, 413, 422),
)
async def upload_layer(
    map_id: MapId,
    state: StateDep,
    caller: CallerDep,
    image: Annotated[UploadFile, File(description="The mask's PGM or PNG image.")],
    yaml: Annotated[UploadFile | None, File(description="The mask's map_server YAML (optional).")] = None,
    kind: Annotated[Literal["keepout", "obstacles", "speed", "costmap"], Form(description="`keepout`, `obstacles`, `speed` (a speed filter mask) or `costmap`.")] = "keepout",
    name: Annotated[str | None, Form(max_length=128, description="A name to show in answers.")] = None,
    expires_in_s: Annotated[float | None, Form(gt=0, allow_inf_nan=False, description="Seconds until it stops applying.")] = None,
    threshold: Annotated[int, Form(ge=1, le=100, description="Occupancy at or above which a mask cell is in the zone.")] = 50,
    unknown_blocked: Annotated[bool, Form(description="Whether the mask's unknown cells are in the zone.")] = False,
    image_threshold: Annotated[float, Form(gt=0, le=1, allow_inf_nan=False, description="Plain images: grey/255 below this is in the zone.")] = 0.5,
    speed_unit: Annotated[Literal["percent", "m/s"], Form(description="Speed masks: the limits' unit (Nav2's filter type 1 or 2).")] = "percent",
    base: Annotated[float | None, Form(allow_inf_nan=False, description="Speed masks: Nav2's `base` (default 0).")] = None,
    multiplier: Annotated[float | None, Form(allow_inf_nan=False, description="Speed masks: Nav2's `multiplier` (default 1).")] = None,
    max_speed: Annotated[float | None, Form(gt=0, allow_inf_nan=False, description="Speed masks in m/s: the robot's full speed.")] = None,
    idempotency_key: IdemHeader = None,
) -> Response:
    image_bytes = await image.read()
    yaml_bytes = None if yaml is None else await yaml.read()
    sent = {"kind": kind, "name": name, "expires_in_s": expires_in_s, "threshold": threshold,
            "unknown_blocked": unknown_blocked, "image": hashlib.sha256(image_bytes).hexdigest(),
            "yaml": None if yaml_bytes is None else hashlib.sha256(yaml_bytes).hexdigest()}  # fmt: skip
    speeds = _SpeedForm(speed_unit, base, multiplier, max_speed) if kind == "speed" else None
    if speeds is not None:
        speeds.check()
        sent |= {k: v for k, v in dataclasses.asdict(speeds).items() if v is not None}
    elif any(v is not None for v in (base, multiplier, max_speed)):
        raise InvalidParameter("base, multiplier and max_speed belong to a speed mask (kind speed)",
                               details={"parameter": "kind"})  # fmt: skip
    idem = from_header(idempotency_key, caller.name, f"/maps/{map_id}/layers/upload", sent)
    if idem is not None:
        earlier = await run_in_threadpool(state.store.read, lookup, idem, utcnow())
        if earlier is not None:
            return await _answer_existing(earlier, map_id, state, caller, 200)
    parent = await stored_map(map_id, state)
    data = await run_in_threadpool(
        lambda: decode_upload(image_bytes, yaml_bytes, threshold=threshold, unknown_blocked=unknown_blocked,
                              image_threshold=image_threshold, max_cells=state.settings.max_cells)
    )
    if kind in VALUED:
        drawn = await run_in_threadpool(_valued_cells, kind, data, parent, speeds, unknown_blocked)
    else:
        drawn = _Cells(mask_of(data, parent))
    now = utcnow()
    definition = {k: v for k, v in sent.items() if v is not None and k not in ("image", "yaml")} | {"mask": "upload"}
    row = _row(map_id, caller, kind, name, drawn, now, layer_sql.expires(now, expires_in_s, None), definition=definition)
    return await _stored(row, idem, map_id, state, caller)


@dataclasses.dataclass(frozen=True)
class _SpeedForm:
    """A speed mask's form fields, read as ``LayerRequest``'s are."""

    speed_unit: str
    base: float | None
    multiplier: float | None
    max_speed: float | None

    def check(self) -> None:
        if self.speed_unit == "m/s" and self.max_speed is None:
            raise InvalidParameter("speed limits in m/s need max_speed, the robot's full speed in m/s",
                                   details={"parameter": "max_speed"})  # fmt: skip


@router.get(
    "/maps/{map_id:sha256}/layers",
    response_model=LayerList,
    summary="A map's layers",
    description="Your layers on this map and on the versions it was made from (all of them, expired ones marked), "
    'newest first: the set `"layers": "all"` applies, less the expired.',
    responses=problem_responses(404, 422),
)
async def list_layers(map_id: MapId, state: StateDep, caller: CallerDep) -> Response:
    await stored_map(map_id, state)
    book = state.intake.layers
    assert book is not None
    found = await run_in_threadpool(book.of_map, map_id)
    mine = [_info(lyr) for lyr in found if caller.may_see(lyr.owner)]
    return json_response(LayerList(map_id=map_id, layers=mine))


@router.get(
    "/maps/{map_id:sha256}/layers/{layer_id:layer}",
    response_model=LayerInfo,
    summary="One layer",
    responses=problem_responses(404, 422),
)
async def get_layer(map_id: MapId, layer_id: LayerId, state: StateDep, caller: CallerDep) -> Response:
    return json_response(_info(await _visible(layer_id, map_id, state, caller)))


@router.delete(
    "/maps/{map_id:sha256}/layers/{layer_id:layer}",
    status_code=204,
    summary="Remove a layer",
    description="Plans from now on no longer apply it (jobs that did keep its id in `request.layers`).",
    responses=problem_responses(404, 422),
)
async def delete_layer(map_id: MapId, layer_id: LayerId, state: StateDep, caller: CallerDep) -> Response:
    await _visible(layer_id, map_id, state, caller)
    await state.store.writer.submit(lambda conn: layer_sql.delete_layer(conn, layer_id))
    if state.intake.layers is not None:
        state.intake.layers.forget(layer_id)
    return Response(status_code=204)
