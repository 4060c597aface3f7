"""Maps stored by content hash, and the paper's presets."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Response
from fastapi.concurrency import run_in_threadpool

from ..deps import CatalogDep, StoreDep
from ..errors import NotFound
from ..maps import unpack
from ..openapi import problem_responses
from ..schemas import MapCreate, MapDetail, MapInfo, PresetInfo
from .responses import json_response

router = APIRouter(tags=["maps"])

MapId = Annotated[str, Path(max_length=64, description="The map's id: the SHA-256 of its grid.")]


@router.post(
    "/maps",
    response_model=MapInfo,
    status_code=201,
    summary="Store a map",
    description="Stores a grid under its content hash: 201 when new, 200 with the same id when the grid is already stored.",
    responses={
        200: {"model": MapInfo, "description": "Already stored."},
        **problem_responses(400, 413, 422),
    },
)
async def post_map(body: MapCreate, store: StoreDep, catalog: CatalogDep) -> Response:
    packed, _ = await run_in_threadpool(catalog.inline, body.grid)
    created, created_at = await store.insert_map(packed)
    catalog.mark_persisted(packed.id)
    info = MapInfo(
        id=packed.id,
        width=packed.width,
        height=packed.height,
        blocked_cells=packed.blocked_cells,
        created_at=created_at,
    )
    return json_response(info, 201 if created else 200, {"Location": f"/maps/{packed.id}"})


@router.get(
    "/maps/{map_id}",
    response_model=MapDetail,
    summary="Get a map",
    description="The stored grid and its size.",
    responses=problem_responses(404, 422),
)
async def get_map(map_id: MapId, store: StoreDep) -> Response:
    found = await run_in_threadpool(store.get_map, map_id)
    if found is None:
        raise NotFound(f"no map with id {map_id!r}")
    packed, created_at = found
    grid = unpack(packed.width, packed.height, packed.cells).astype(int).tolist()
    return json_response(
        MapDetail(
            id=packed.id,
            width=packed.width,
            height=packed.height,
            blocked_cells=packed.blocked_cells,
            created_at=created_at,
            grid=grid,
        )
    )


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
