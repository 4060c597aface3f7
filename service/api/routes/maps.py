"""Maps stored by content hash, and the paper's presets."""

from __future__ import annotations

import dataclasses
from typing import Annotated, Any

from fastapi import APIRouter, File, Form, Path, Response, UploadFile
from fastapi.concurrency import run_in_threadpool

from planners.formats.maps import MapData

from ...errors import NotFound
from ...guards.idempotency import claim, from_header
from ...maps.formats import decode, decode_upload, pack_data
from ...maps.packing import AXES_FRAMELESS, AXES_Y_UP, PackedMap, unpack
from ...storage import lineage
from ...storage.models import utcnow
from .. import convertors  # noqa: F401 - registers the path convertors
from ..bodyroute import StreamedJsonRoute
from ..deps import CallerDep, CatalogDep, IdemHeader, StateDep, StoreDep
from ..openapi import problem_responses
from ..responses import json_response
from ..schemas import FormatMap, MapCreate, MapCreateBody, MapDetail, MapInfo, PresetInfo

router = APIRouter(tags=["maps"], route_class=StreamedJsonRoute)  # bodies read off the loop

MapId = Annotated[
    str,
    Path(
        pattern="^[0-9a-f]{64}$",
        description="The map's id: the SHA-256 of its grid, unknown cells and frame (64 hex digits).",
    ),
]


def map_info(packed: PackedMap, created_at: Any) -> MapInfo:
    """What GET /maps/{id} and POST /maps say about a map (its frame included)."""
    f = packed.frame
    return MapInfo(
        id=packed.id,
        width=packed.width,
        height=packed.height,
        blocked_cells=packed.blocked_cells,
        created_at=created_at,
        resolution=None if f is None else f.resolution,
        origin=None if f is None else list(f.origin),
        axes=AXES_FRAMELESS if f is None else AXES_Y_UP,
        unknown_cells=packed.unknown_cells,
        source=packed.source,
    )


@router.post(
    "/maps",
    response_model=MapInfo,
    status_code=201,
    summary="Store a map",
    description=(
        "Stores a grid under its content hash: 201 when new, 200 with the same id when the grid is already stored. "
        'The body is either `{"grid": [[0, 1], ...]}` or a map in a robot format: '
        '`{"format": "ros_occupancy_grid", "occupancy_grid": {...}}` (a `nav_msgs/OccupancyGrid` as JSON) or '
        '`{"format": "movingai", "text": "type octile..."}`. For ROS maps the response echoes '
        "`resolution` and `origin` (the id hashes the grid only, so they are not stored: send the map inline in "
        "POST /plan to get world coordinates)."
    ),
    responses={
        200: {"model": MapInfo, "description": "Already stored."},
        **problem_responses(400, 413, 422),
    },
)
async def post_map(body: MapCreateBody, state: StateDep, caller: CallerDep, idempotency_key: IdemHeader = None) -> Response:
    if isinstance(body, FormatMap):
        data = await run_in_threadpool(decode, body, state.settings.max_cells)
        return await _store(data, state, idempotency_key, caller.name)
    assert isinstance(body, MapCreate)
    packed, _ = await run_in_threadpool(state.catalog.inline, body.grid)
    return await _store_packed(dataclasses.replace(packed, source="grid"), state, idempotency_key, caller.name)


async def _store(data: MapData, state: StateDep, idem_key: str | None = None, owner: str | None = None) -> Response:
    packed = await run_in_threadpool(pack_data, data)
    state.catalog.remember(packed)
    return await _store_packed(packed, state, idem_key, owner)


async def _store_packed(
    packed: PackedMap, state: StateDep, idem_key: str | None = None, owner: str | None = None
) -> Response:
    idem = from_header(idem_key, owner, "/maps", [packed.id])
    if idem is not None:  # the id hashes grid and frame: a retry stores the same map; another body is 422
        await state.store.writer.submit(lambda conn: claim(conn, idem, packed.id, utcnow()))
    created, created_at = await state.store.insert_map(packed)
    state.catalog.mark_persisted(packed.id)
    info = map_info(packed, created_at)
    return json_response(info, 201 if created else 200, {"Location": f"/maps/{packed.id}"})


@router.post(
    "/maps/upload",
    response_model=MapInfo,
    status_code=201,
    summary="Upload a ROS map_server map or an image",
    description=(
        "Multipart upload. With `yaml` (a ROS map_server YAML: `resolution`, `origin`, `occupied_thresh`, "
        "`free_thresh`, `negate`, `mode` trinary/scale/raw) and `image` (the PGM/PNG it names): the image's "
        "top row is the highest y, so rows are flipped and grid row 0 is at `origin`. With `image` alone: a "
        "plain PNG/PGM, dark (grey below `image_threshold`) is blocked, row 0 is the top row."
    ),
    responses={
        200: {"model": MapInfo, "description": "Already stored."},
        **problem_responses(400, 413, 422),
    },
)
async def upload_map(
    state: StateDep,
    caller: CallerDep,
    image: Annotated[UploadFile, File(description="The PGM or PNG image.")],
    yaml: Annotated[UploadFile | None, File(description="The map_server YAML (optional).")] = None,
    threshold: Annotated[
        int, Form(ge=1, le=100, description="Occupancy (0..100) at or above which a cell is blocked.")
    ] = 50,
    unknown_blocked: Annotated[bool, Form(description="Whether unknown cells are blocked.")] = True,
    image_threshold: Annotated[
        float, Form(gt=0, le=1, allow_inf_nan=False, description="Plain images: grey/255 below this is blocked.")
    ] = 0.5,
    idempotency_key: IdemHeader = None,
) -> Response:
    image_bytes = await image.read()
    yaml_bytes = None if yaml is None else await yaml.read()
    data = await run_in_threadpool(
        lambda: decode_upload(
            image_bytes,
            yaml_bytes,
            threshold=threshold,
            unknown_blocked=unknown_blocked,
            image_threshold=image_threshold,
            max_cells=state.settings.max_cells,
        )
    )
    return await _store(data, state, idempotency_key, caller.name)


@router.get(
    "/maps/{map_id:sha256}",
    response_model=MapDetail,
    summary="Get a map",
    description="The stored grid, its size, and its world frame: `resolution` and `origin` `[x, y, yaw]` (both "
    "null for a map without a frame); for a version made by PATCH, its `parent` and the `change` that made it.",
    responses=problem_responses(404, 422),
)
async def get_map(map_id: MapId, store: StoreDep) -> Response:
    found = await run_in_threadpool(store.get_map, map_id)
    if found is None:
        raise NotFound(f"no map with id {map_id!r}")
    packed, created_at = found
    version = await run_in_threadpool(store.read, lineage.version_of, map_id)
    parent, change = (None, None) if version is None else version[1:]

    def body() -> Response:  # a 4096² map is 16.7 M cells of JSON: built off the event loop
        grid = unpack(packed.width, packed.height, packed.cells).astype(int).tolist()
        info = map_info(packed, created_at).model_dump()
        return json_response(MapDetail(**info, grid=grid, parent=parent, change=change))

    return await run_in_threadpool(body)


def _preset_info(name: str, catalog: CatalogDep) -> PresetInfo:
    entry = catalog.preset(name)
    p, packed = entry.preset, entry.packed
    return PresetInfo(
        name=p.name,
        description=p.description,
        map_id=packed.id,
        width=packed.width,
        height=packed.height,
        blocked_cells=packed.blocked_cells,
        start=p.start,
        goal=p.goal,
        exact_length=p.exact_length,
    )


@router.get(
    "/presets",
    response_model=list[PresetInfo],
    summary="List presets",
    description='The paper\'s environments; use them as `{"preset": name}` in POST /plan.',
)
async def list_presets(catalog: CatalogDep) -> list[PresetInfo]:
    return [_preset_info(name, catalog) for name in catalog.presets]


@router.get(
    "/presets/{name}",
    response_model=PresetInfo,
    summary="Get a preset",
    responses=problem_responses(404, 422),
)
async def get_preset(name: Annotated[str, Path(max_length=64)], catalog: CatalogDep) -> PresetInfo:
    if name not in catalog.presets:
        raise NotFound(f"no preset named {name!r}; known: {', '.join(catalog.presets)}")
    return _preset_info(name, catalog)
