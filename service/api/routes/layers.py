"""Map layers (issue 24): keepout zones, speed zones and temporary obstacles over a stored map.

``POST /maps/{id}/layers`` rasterises the zones (or a keepout mask) once and stores the
covered cells; a plan, batch, matrix or tour applies the layers it names
(``"map": {"id", "layers": [...]}``) without the map itself changing. Layers belong to the
key that posted them and apply to their map and to every version made from it.
"""

from __future__ import annotations

import uuid
from typing import Annotated, Any

from fastapi import APIRouter, Body, Path, Response
from fastapi.concurrency import run_in_threadpool

from ...errors import NotFound
from ...guards.auth import Caller
from ...guards.idempotency import from_header, lookup
from ...maps.layers import Layer, layer_cells, speed_fraction
from ...maps.packing import pack
from ...storage import layers as layer_sql
from ...storage.models import utcnow
from ..bodyroute import StreamedJsonRoute
from ..deps import CallerDep, IdemHeader, StateDep
from ..layer_schemas import LAYER_EXAMPLES, LayerInfo, LayerList, LayerRequest
from ..openapi import problem_responses
from ..responses import json_response
from .maps import MapId
from .versions import _stored_map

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
    parent = await _stored_map(map_id, state)
    cells = await run_in_threadpool(layer_cells, body, parent, state.settings.max_cells)
    now = utcnow()
    covered = int(cells.sum())
    row: dict[str, Any] = {
        "id": f"lyr_{uuid.uuid4().hex}",
        "map_id": map_id,
        "owner": caller.name,
        "kind": body.kind,
        "name": body.name,
        "cells": pack(cells).cells,
        "covered": covered,
        "speed": speed_fraction(body),
        "cost": body.cost,
        "definition": _definition(body),
        "created_at": now,
        "expires_at": layer_sql.expires(now, body.expires_in_s, body.expires_at),
    }
    stored = await store.writer.submit(lambda conn: layer_sql.store_layer(conn, row, idem))
    if stored != row["id"]:  # a retry that raced its first attempt
        return await _answer_existing(stored, map_id, state, caller, 200)
    layer = Layer(**{k: row[k] for k in row})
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


@router.get(
    "/maps/{map_id:sha256}/layers",
    response_model=LayerList,
    summary="A map's layers",
    description="Your layers on this map and on the versions it was made from (all of them, expired ones marked), "
    'newest first: the set `"layers": "all"` applies, less the expired.',
    responses=problem_responses(404, 422),
)
async def list_layers(map_id: MapId, state: StateDep, caller: CallerDep) -> Response:
    await _stored_map(map_id, state)
    book = state.intake.layers
    assert book is not None
    found = await run_in_threadpool(book.of_map, map_id)
    mine = [_info(lyr) for lyr in found if caller.may_see(lyr.owner)]
    return json_response(LayerList(map_id=map_id, layers=mine))


@router.get(
    "/maps/{map_id:sha256}/layers/{layer_id}",
    response_model=LayerInfo,
    summary="One layer",
    responses=problem_responses(404, 422),
)
async def get_layer(map_id: MapId, layer_id: LayerId, state: StateDep, caller: CallerDep) -> Response:
    return json_response(_info(await _visible(layer_id, map_id, state, caller)))


@router.delete(
    "/maps/{map_id:sha256}/layers/{layer_id}",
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
