"""Maps that change (issue 24): a version per change, its lineage, and what a change breaks.

``PATCH /maps/{id}`` stores the changed grid as a map of its own (content-addressed: the id
of uploading that grid whole) naming its parent and the change; the parent stays and keeps
planning. ``GET /maps/{id}/versions`` walks the lineage; ``POST /maps/{id}/check`` tells which
paths (sent, or of stored jobs) a version makes infeasible, and where.
"""

from __future__ import annotations

import asyncio
import dataclasses
from typing import Annotated, Any

from fastapi import APIRouter, Body, Response
from fastapi.concurrency import run_in_threadpool

from planners import InvalidParameter
from planners.formats.maps import grid_to_world, world_to_grid

from ...errors import NoMapFrame, NotFound
from ...guards.idempotency import claim, from_header, lookup
from ...jobs.intake import resolve_map
from ...jobs.records import JobRecord
from ...maps.changes import apply_changes
from ...maps.check import Failure, first_infeasible
from ...maps.layers import Layer
from ...maps.packing import PackedMap
from ...storage import lineage
from ...storage.models import utcnow
from ..bodyroute import StreamedJsonRoute
from ..deps import CallerDep, CatalogDep, IdemHeader, JobsDep, StateDep, StoreDep
from ..openapi import problem_responses
from ..responses import json_response
from ..schemas import StoredMap
from ..version_schemas import (
    CHECK_EXAMPLES,
    PATCH_EXAMPLES,
    ChangeSummary,
    CheckRequest,
    CheckResponse,
    FirstInfeasible,
    MapChange,
    MapVersions,
    PathCheck,
    VersionedMapInfo,
    VersionInfo,
)
from .maps import MapId, map_info
from .stored import stored_map

__all__ = ["router"]

router = APIRouter(tags=["maps"], route_class=StreamedJsonRoute)

PREPARE_WAIT_S = 1.0
"""How long a PATCH waits for a worker to prepare the new version (a 1024² map: tens of ms);
past it the PATCH answers anyway and the preparation goes on."""

_PATCH_DESCRIPTION = """\
Applies `changes` in order to the map's grid and stores the result as a new version: a map of its own, under the
id uploading that grid whole would give (same frame, same source; a changed cell is no longer unknown), with
`parent` (this map) and `change` (the body as sent, with its `effect`: cells blocked and freed). The old version
stays and keeps planning. 201 with `Location` for a new version; 200 when the result is already stored (a change
that alters nothing answers this map itself; a version already made answers it as stored, with its own parent).
Before answering, the PATCH lets an idle pool worker prepare the version for `exact` (up to 1 s), so the next query
on it does not pay for that: a worker that holds this map repairs its navigation mesh around the change (a few
milliseconds on a 1024² map) instead of building the version's from scratch.

A change covers the cells whose **centres** lie in its shape, boundary included: a `rect` in cells `[x0, y0, x1, y1]`
is the cells x0..x1, y0..y1 inclusive (integers); a `polygon` (at least 3 vertices; even-odd where it crosses
itself) covers the centres inside it or on an edge; `cells` lists cells. In `metres` every point is in the map frame
(yaw honoured: a rectangle of the frame is a polygon of the grid); a map without a frame is `422 no_map_frame`.

Refusals (nothing is stored): `change_out_of_bounds` (`details.change` names it), `invalid_polygon` (fewer than 3
vertices), `empty_polygon` (no area, or no cell centre inside), `too_many_cells` (over 100,000 cells and vertices
listed), `invalid_parameter` (x0 > x1, a non-integer cell), `idempotency_conflict`, `not_found`.
"""


@router.patch(
    "/maps/{map_id:sha256}",
    response_model=VersionedMapInfo,
    status_code=201,
    summary="Change a map: store a new version",
    description=_PATCH_DESCRIPTION,
    responses={
        200: {"model": VersionedMapInfo, "description": "Already stored (or the change alters nothing)."},
        **problem_responses(400, 404, 413, 422),
    },
)
async def patch_map(
    map_id: MapId,
    body: Annotated[MapChange, Body(openapi_examples=PATCH_EXAMPLES)],
    state: StateDep,
    caller: CallerDep,
    idempotency_key: IdemHeader = None,
) -> Response:
    sent = body.model_dump(mode="json")
    idem = from_header(idempotency_key, caller.name, f"/maps/{map_id}", sent)
    if idem is not None:  # a reused key with another body: refused before any work (claim decides races)
        await run_in_threadpool(state.store.read, lookup, idem, utcnow())
    parent = await stored_map(map_id, state)
    applied = await run_in_threadpool(apply_changes, parent, body.units, body.changes)
    if not applied.changed and applied.packed.id == parent.id:
        if idem is not None:  # the key is taken for this body all the same (another body with it: 422)
            await state.store.writer.submit(lambda conn: claim(conn, idem, parent.id, utcnow()))
        found = await run_in_threadpool(state.store.read, lineage.version_of, parent.id)
        if found is None:  # pragma: no cover - read just before
            raise NotFound(f"no map with id {map_id!r}")
        info = _versioned(parent, *found)
        return json_response(info, 200, {"Location": f"/maps/{parent.id}"})
    change = {**sent, "effect": {"blocked": applied.blocked, "freed": applied.freed}}
    state.catalog.remember(applied.packed)
    now = utcnow()
    # while the version is written, an idle worker builds what its first plan would (its mesh, repaired from the parent's)
    prepared = asyncio.ensure_future(state.dispatcher.prepare(applied.packed, PREPARE_WAIT_S, parent.id, applied.cells))
    # and this process builds the geometry a plan's intake checks the endpoints on (the grid is at hand)
    checked = asyncio.ensure_future(run_in_threadpool(state.catalog.geometry, applied.packed, 0.0, applied.grid))
    try:
        stored = await state.store.writer.submit(
            lambda conn: lineage.store_version(conn, applied.packed, parent.id, change, idem, now)
        )
    except BaseException:
        prepared.cancel()  # stops the waiting only: the worker's preparation is harmless
        checked.cancel()
        raise
    state.catalog.mark_persisted(applied.packed.id)
    await asyncio.gather(prepared, checked)
    info = _versioned(applied.packed, stored.created_at, stored.parent_id, stored.change)
    return json_response(info, 201 if stored.created else 200, {"Location": f"/maps/{applied.packed.id}"})


def _versioned(
    packed: PackedMap, created_at: Any, parent: str | None, change: dict[str, Any] | None
) -> VersionedMapInfo:
    return VersionedMapInfo(**map_info(packed, created_at).model_dump(), parent=parent, change=change)


@router.get(
    "/maps/{map_id:sha256}/versions",
    response_model=MapVersions,
    summary="A map's versions",
    description=(
        "The lineage of a map: its ancestors back to the root (the map uploaded whole), itself, and every version "
        "made from it or from those, each with `id`, `parent`, `created_at`, `blocked_cells`, `depth`, `children` and "
        "a summary of its `change` (the whole change: `GET /maps/{id}`). `latest` is the most recently created of "
        "this map and its descendants (the version to plan on next); `heads` are the tips of its branches."
    ),
    responses=problem_responses(404, 422),
)
async def map_versions(map_id: MapId, store: StoreDep) -> Response:
    found = await run_in_threadpool(store.read, lineage.lineage, map_id)
    if found is None:
        raise NotFound(f"no map with id {map_id!r}")
    rows, truncated = found
    return json_response(_lineage(map_id, rows, truncated))


def _lineage(map_id: str, rows: list[lineage.VersionRow], truncated: bool) -> MapVersions:
    listed = {r.id for r in rows}
    children: dict[str, list[str]] = {r.id: [] for r in rows}
    for r in rows:
        if r.parent_id in children:
            children[r.parent_id].append(r.id)
    root_depth = min(r.depth for r in rows)
    versions = [
        VersionInfo(
            id=r.id,
            parent=r.parent_id,
            created_at=r.created_at,
            blocked_cells=r.blocked_cells,
            depth=r.depth - root_depth,
            relation="ancestor" if r.depth < 0 else ("self" if r.depth == 0 else "descendant"),
            children=children[r.id],
            change=_summary(r.change),
        )
        for r in rows
    ]
    mine = [r for r in rows if r.depth >= 0]
    newest_first = sorted(mine, key=lambda r: (r.created_at, r.id), reverse=True)
    heads = [r.id for r in newest_first if not children[r.id]]
    root = next(r for r in rows if r.depth == root_depth)
    assert map_id in listed
    return MapVersions(
        id=map_id,
        root=root.id,
        latest=newest_first[0].id,
        heads=heads or [map_id],
        versions=versions,
        truncated=truncated,
    )


def _summary(change: dict[str, Any] | None) -> ChangeSummary | None:
    if not change:
        return None
    items = change.get("changes") or []
    kinds = [next((k for k in ("rect", "polygon", "cells") if k in c), "cells") for c in items[:50]]
    return ChangeSummary(
        units=change.get("units", "cells"),
        changes=len(items),
        kinds=kinds,
        effect=change.get("effect") or {"blocked": 0, "freed": 0},
    )


@router.post(
    "/maps/{map_id:sha256}/check",
    response_model=CheckResponse,
    summary="Which paths a map version breaks",
    description=(
        "For each path (sent as `paths` in `units` with `clearance`, or every path of each stored job in `jobs`: a "
        "plan's path, a batch's pairs, a tour's legs, at the job's own clearance), whether it is still feasible on "
        "this map under the exact feasibility test every plan is checked by, and if not where it first stops "
        "being so: the segment, the point where it enters the obstacle (in `units` and cells), the blocked cell "
        "and why (`blocked`, `pinch`, `out_of_bounds`). A job without a path (failed, queued, another kind) answers "
        "`feasible: null` with a `note`. Unknown jobs (or another key's) are `404 not_found`."
    ),
    responses=problem_responses(400, 404, 413, 422),
)
async def check_paths(
    map_id: MapId,
    body: Annotated[CheckRequest, Body(openapi_examples=CHECK_EXAMPLES)],
    state: StateDep,
    jobs: JobsDep,
    caller: CallerDep,
    catalog: CatalogDep,
) -> Response:
    packed = await stored_map(map_id, state)
    applied: tuple[Layer, ...] = ()
    if body.layers:
        ctx = dataclasses.replace(state.intake, caller=caller)
        found = await run_in_threadpool(resolve_map, StoredMap(id=map_id, layers=body.layers), None, ctx, speed_zones=True)
        packed = found.packed
        applied = () if found.layers is None else found.layers.blocking
    metres = body.units == "metres"
    if metres and packed.frame is None:
        raise NoMapFrame(f"units metres needs a map with a world frame; map {map_id} has none: send cells")
    scale = packed.frame.resolution if metres and packed.frame is not None else 1.0
    todo: list[tuple[str | None, int | None, float, list[list[float]] | None, str | None]] = []
    if body.jobs is not None:
        for job_id in body.jobs:
            rec = await jobs.get(job_id)
            if rec is None or not caller.may_see(rec.owner):
                raise NotFound(f"no job with id {job_id!r}", details={"job": job_id})
            todo.extend(_job_paths(rec))
    else:
        assert body.paths is not None
        d = (body.clearance or 0.0) / scale
        for path in body.paths:
            cells = _to_cells(path, packed) if metres else [list(p) for p in path]
            todo.append((None, None, d, cells, None))
    if len(todo) > 10_000:
        raise InvalidParameter(f"{len(todo)} paths to check; at most 10000 a request", details={"paths": len(todo)})
    for _, _, d, _, _ in todo:
        if 2 * d >= min(packed.width, packed.height):
            raise InvalidParameter(
                f"clearance {d * scale} leaves no room inside this map", details={"parameter": "clearance"}
            )

    def run() -> CheckResponse:
        results = []
        for i, (job, k, d, cells, note) in enumerate(todo):
            shown_d = d * scale
            if cells is None:
                results.append(PathCheck(index=i, job=job, path_index=k, clearance=shown_d, feasible=None, note=note))
                continue
            geo = catalog.geometry(packed, d)
            failure = first_infeasible(geo, cells)
            results.append(
                PathCheck(
                    index=i,
                    job=job,
                    path_index=k,
                    clearance=shown_d,
                    feasible=failure is None,
                    first_infeasible=None if failure is None else _first(failure, packed, metres, applied),
                )
            )
        ok = sum(1 for r in results if r.feasible is True)
        bad = sum(1 for r in results if r.feasible is False)
        return CheckResponse(
            map_id=map_id, units=body.units, layers=[lyr.id for lyr in applied], feasible=ok, infeasible=bad, results=results
        )

    return json_response(await run_in_threadpool(run))


def _to_cells(path: Any, packed: PackedMap) -> list[list[float]]:
    assert packed.frame is not None
    cells: list[list[float]] = world_to_grid(path, packed.frame.resolution, packed.frame.origin).tolist()
    return cells


def _first(f: Failure, packed: PackedMap, metres: bool, layers: tuple[Layer, ...] = ()) -> FirstInfeasible:
    cells = [f.point[0], f.point[1]]
    layer = None
    if f.cell is not None:
        x, y = f.cell
        layer = next((lyr.id for lyr in layers if lyr.mask(packed.width, packed.height)[y, x]), None)
    shown = cells
    if metres and packed.frame is not None:
        shown = grid_to_world([cells], packed.frame.resolution, packed.frame.origin)[0].tolist()
    return FirstInfeasible(
        segment=f.segment,
        point=shown,
        point_cells=cells,
        cell=None if f.cell is None else list(f.cell),
        layer=layer,
        reason=f.reason,
    )


def _job_paths(rec: JobRecord) -> list[tuple[str | None, int | None, float, list[list[float]] | None, str | None]]:
    """Every path of a stored job, in cells, with its clearance; one ``None`` path with a note when it has none."""
    inputs = rec.inputs or {}
    d = float(rec.clearance if rec.clearance is not None else inputs.get("clearance") or 0.0)
    res = rec.result or {}
    if rec.kind == "plan":
        paths = [res.get("path")]
    elif rec.kind == "plans":
        paths = [p.get("path") for p in res.get("pairs", [])]
    elif rec.kind == "tour":
        paths = [leg.get("path") for leg in res.get("legs", [])]
    else:
        return [(rec.id, None, d, None, f"a {rec.kind} job has no path to check")]
    if not paths:
        return [(rec.id, None, d, None, f"the job is {rec.status} and has no path")]
    return [
        (rec.id, k, d, p, None)
        if p
        else (rec.id, k, d, None, f"path {k} of the job has none (the job is {rec.status})")
        for k, p in enumerate(paths)
    ]
