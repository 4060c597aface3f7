"""Pictures of a job: the map with its path, and the convergence plot.

Each picture is rendered once per job state and kept (:mod:`service.pictures.cache`), with
a strong ``ETag`` (a hash of the bytes) so that a client holding it gets ``304 Not
Modified``; ``X-Cache: hit`` says that this request started no render. A picture's key
holds the job's status, attempts and finish time, so a job that finishes gets a new one.

Plans are drawn with their path; kinds that declare ``pictures = "agents"`` (``mapf``)
with every agent's path in ``image.svg`` (``?t=`` adds where each agent is at step t), and
have no PNG or convergence plot.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any, NamedTuple

from fastapi import APIRouter, Depends, Query, Request, Response
from fastapi.concurrency import run_in_threadpool

from planners import inflation_layer
from planners.vehicles import footprint_of

from ...errors import NotFound
from ...jobs.kinds import kind_of
from ...maps.packing import unpack
from ...pictures.cache import PictureCache, etag_matches
from ...pictures.render import (
    convergence_caption,
    convergence_svg,
    job_caption,
    map_png,
    map_svg,
    mapf_caption,
    mapf_svg,
)
from ..deps import CallerDep, StateDep
from ..openapi import problem_responses
from ..poses import poses_of
from .jobs import JobId

router = APIRouter(prefix="/jobs", tags=["jobs"])

SVG = "image/svg+xml"
PNG = "image/png"


async def _cache(request: Request) -> PictureCache:
    """The app's picture cache, made on first use from the settings."""
    app_state = request.app.state
    cache: PictureCache | None = getattr(app_state, "picture_cache", None)
    if cache is None:
        settings = app_state.gridplan.settings
        cache = PictureCache(int(settings.picture_cache_mb * 1024 * 1024), settings.render_threads)
        app_state.picture_cache = cache
    return cache


CacheDep = Annotated[PictureCache, Depends(_cache)]


def _grid(state: Any, row: dict[str, Any], job_id: str) -> Any:
    packed = state.catalog.find(row["map_id"])
    if packed is None:  # pragma: no cover - a job's map is always stored first
        raise NotFound(f"the map {row['map_id']!r} of job {job_id!r} is gone")
    return unpack(packed.width, packed.height, packed.cells)


def _map_kwargs(row: dict[str, Any], grid: Any) -> dict[str, Any]:
    res = row["result"] or {}
    return {
        "grid": grid,
        "start": (row["start_x"], row["start_y"]),
        "goal": (row["goal_x"], row["goal_y"]),
        "path": res.get("path"),
        "clearance": row["clearance"],
        "flip_y": row.get("frame") is not None,
        **job_caption(row),
    }


def _vehicle(row: dict[str, Any]) -> dict[str, Any] | None:
    """A hybrid job's poses and outline (cells), for the footprints along its path."""
    vehicle = (row.get("inputs") or {}).get("vehicle")
    poses = (row["result"] or {}).get("poses")
    if not vehicle or not poses:
        return None
    return {"poses": poses, "robot_radius": vehicle.get("robot_radius"), "footprint": vehicle.get("footprint")}


def _svg(state: Any, row: dict[str, Any], job_id: str) -> str:
    grid = _grid(state, row, job_id)
    vehicle = _vehicle(row)
    inputs = row.get("inputs") or {}
    return map_svg(
        **_map_kwargs(row, grid),
        title=f"job {job_id} ({row['algorithm']})",
        vehicle=vehicle,
        costs=_cost_values(grid, row, inputs),
        poses=None if vehicle else poses_of((row["result"] or {}).get("path"), inputs.get("start_yaw"), inputs.get("goal_yaw")),
    )


def _cost_values(grid: Any, row: dict[str, Any], inputs: dict[str, Any]) -> Any:
    """The job's cost layer (Nav2's values per cell), rebuilt from its stored parameters; None without one."""
    vehicle = inputs.get("vehicle") or {}
    params = inputs.get("cost") or vehicle.get("cost")
    if not params:
        return None
    radius = row["clearance"]
    if vehicle:
        fp = footprint_of(vehicle.get("robot_radius"), vehicle.get("footprint"))
        radius = fp.radius if fp.is_disc else fp.inscribed
    return inflation_layer(
        grid, robot_radius=radius, inflation_radius=params["inflation_radius"], cost_scaling_factor=params["cost_scaling_factor"]
    ).values


def _png(state: Any, row: dict[str, Any], job_id: str) -> bytes:
    return map_png(**_map_kwargs(row, _grid(state, row, job_id)))


def _convergence(state: Any, row: dict[str, Any], job_id: str) -> str:
    history = (row["result"] or {}).get("best_length_history", [])
    return convergence_svg(
        history, title=f"job {job_id} ({row['algorithm']}): best length per iteration", **convergence_caption(row)
    )


def _mapf_svg(state: Any, row: dict[str, Any], job_id: str, t: int | None) -> str:
    return mapf_svg(_grid(state, row, job_id), **mapf_caption(row), t=t, title=f"job {job_id} (mapf)")


Renderer = Callable[[Any, dict[str, Any], str], bytes | str]
MapfRenderer = Callable[[Any, dict[str, Any], str, int | None], str]


async def _picture(
    request: Request, state: Any, cache: PictureCache, job_id: str, pic: Picture, caller: Any, t: int | None = None
) -> Response:
    row = await run_in_threadpool(state.store.get_job, job_id)
    if row is None or not caller.may_see(row.get("owner")):
        raise NotFound(f"no job with id {job_id!r}")
    kind = kind_of(row["kind"])
    if not kind.pictures:
        raise NotFound(f"job {job_id!r} is a {row['kind']!r} job: pictures are drawn of plans and mapf jobs only")
    render: Callable[[], bytes | str]
    if kind.pictures == "agents":  # many agents: their own picture, where there is one
        mapf = pic.mapf
        if mapf is None:
            raise NotFound(f"job {job_id!r} is a mapf job: it has image.svg only")
        name, render = mapf.__name__, lambda: mapf(state, row, job_id, t)
    else:
        name, render, t = pic.render.__name__, lambda: pic.render(state, row, job_id), None
    key = (name, job_id, row["status"], row.get("attempts"), str(row.get("finished_at")), t)
    picture, hit = await cache.get(key, render)
    headers = {"ETag": picture.etag, "Cache-Control": "no-cache", "X-Cache": "hit" if hit else "miss"}
    if etag_matches(request.headers.get("if-none-match"), picture.etag):
        return Response(status_code=304, headers=headers)
    return Response(picture.data, media_type=pic.media_type, headers=headers)


CACHING = (
    " Rendered once per job state and cached: the response has an `ETag`, and a request with "
    "`If-None-Match` naming it gets `304 Not Modified`."
)


def _ok(media_type: str, what: str) -> dict[int | str, dict[str, Any]]:
    return {
        200: {"content": {media_type: {}}, "description": what},
        304: {"description": "Not modified: the `If-None-Match` tag is the picture's `ETag`."},
        **problem_responses(404, 422),
    }


STEP = Query(
    None, ge=0, le=10**9, description="mapf jobs: also draw every agent where it is at step `t` (`g#positions`)."
)


def _route(pic: Picture) -> Callable[..., Any]:
    if pic.mapf is None:

        async def picture(job_id: JobId, state: StateDep, cache: CacheDep, request: Request, caller: CallerDep) -> Response:
            return await _picture(request, state, cache, job_id, pic, caller)

        return picture

    async def timed(
        job_id: JobId, state: StateDep, cache: CacheDep, request: Request, caller: CallerDep, t: int | None = STEP
    ) -> Response:
        return await _picture(request, state, cache, job_id, pic, caller, t)

    return timed


class Picture(NamedTuple):
    """One picture route: ``GET /jobs{path}``, named ``name`` (the OpenAPI operation id's stem)."""

    path: str
    name: str
    summary: str
    description: str
    render: Renderer
    media_type: str
    mapf: MapfRenderer | None = None
    """How a mapf job is drawn (None: it has no such picture, 404)."""


MAP_PICTURE = (
    "The map (blocked cells dark, their clearance margin light red), start (green), goal (red) and "
    "the path (`polyline#path`, in grid units). Row 0 is at the top, except for ROS maps, drawn y up. "
    "A mapf job: every agent's path (`polyline.agent-path[data-agent=i]`, its points `paths[i]`), each agent's "
    "start and goal in its colour, and the agents, sum of costs and makespan in the legend; with `t`, every "
    "agent's cell at step `t` (`circle.agent-at`)."
)
PNG_PICTURE = "The same picture as `image.svg`, as a PNG."
CONVERGENCE = "Best path length per iteration (MGA*, MPSO*); `polyline#convergence`."
WHAT = {SVG: "An SVG image.", PNG: "A PNG image."}

PICTURES = [
    Picture("/{job_id}/image.svg", "job_svg", "Picture of a job (SVG)", MAP_PICTURE, _svg, SVG, _mapf_svg),
    Picture("/{job_id}/image.png", "job_png", "Picture of a job (PNG)", PNG_PICTURE, _png, PNG),
    Picture("/{job_id}/convergence.svg", "job_convergence", "Convergence plot (SVG)", CONVERGENCE, _convergence, SVG),
]

for pic in PICTURES:
    router.add_api_route(
        pic.path,
        _route(pic),
        methods=["GET"],
        name=pic.name,
        summary=pic.summary,
        description=pic.description + CACHING,
        response_class=Response,
        responses=_ok(pic.media_type, WHAT[pic.media_type]),
    )
