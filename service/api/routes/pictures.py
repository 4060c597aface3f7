"""Pictures of a job: the map with its path, and the convergence plot.

Each picture is rendered once per job state and kept (:mod:`service.pictures.cache`), with
a strong ``ETag`` (a hash of the bytes) so that a client holding it gets ``304 Not
Modified``; ``X-Cache: hit`` says that this request started no render. A picture's key
holds the job's status, attempts and finish time, so a job that finishes gets a new one.

Plans are drawn with their path; kinds that declare ``pictures = "agents"`` (``mapf``)
with every agent's path in ``image.svg`` (``?t=`` adds where each agent is at step t), and
have no PNG or convergence plot.

A map picture is titled by the map's name (a preset's, also for a preset sent by its map
id, else where the map came from, its size and a short id: :func:`map_name`) and takes
view options (:class:`MapView`): ``axes`` (metres on a map with a frame, by default),
``crop`` (``auto`` leaves out a ROS map's unknown padding) and ``width``; each view is
its own cached picture.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any, Literal, NamedTuple

import numpy as np
from fastapi import APIRouter, Depends, Query, Request, Response
from fastapi.concurrency import run_in_threadpool

from planners.vehicles import footprint_of

from ...errors import NotFound
from ...jobs.kinds import kind_of
from ...maps.packing import PackedMap, unpack, unpack_unknown
from ...maps.zones import cost_values
from ...pictures.cache import PictureCache, etag_matches
from ...pictures.render import (
    ALGORITHM_LABELS,
    convergence_caption,
    convergence_svg,
    job_caption,
    map_name,
    map_png,
    map_svg,
    mapf_caption,
    mapf_svg,
)
from ...pictures.view import MAX_WIDTH, MIN_WIDTH, parse_crop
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


class MapView(NamedTuple):
    """How a map picture is drawn: its axes, the part of the map and its width (see the query parameters)."""

    axes: Literal["cells", "metres"] | None = None
    crop: str = "auto"
    width: int | None = None


AXES_QUERY = (
    "`metres`: ticks at round world coordinates in the map's frame (`x (m)`, `y (m)`; a map turned by its "
    "origin's yaw is labelled along its own axes); `cells`: cell indices. Default: metres when the job's map has "
    "a frame, cells otherwise; `metres` on a map without a frame is 422 `invalid_parameter`."
)
CROP_QUERY = (
    "Which part of the map to draw. `auto` (default): on a map with unknown cells (a ROS map's padding), the "
    "known cells and everything the job draws, plus a margin; the whole map otherwise. `path`: the path's "
    "vertices, start and goal (a mapf job: every agent's), plus a margin of a tenth of that box's long side and "
    "at least 5 cells. `none`: the whole map. `x0,y0,x1,y1`: exactly the cells x0..x1, y0..y1 (grid indices, "
    "inclusive), which must lie in the map. The window drawn is the SVG's `data-crop`."
)
WIDTH_QUERY = (
    f"The picture's width in pixels ({MIN_WIDTH}..{MAX_WIDTH}); the height follows the map's shape. "
    "Default: about 960 px on the map's long side at a whole number of pixels per cell."
)


def map_view(
    axes: Annotated[Literal["cells", "metres"] | None, Query(description=AXES_QUERY)] = None,
    crop: Annotated[
        str, Query(pattern=r"^(auto|none|path|\d{1,7},\d{1,7},\d{1,7},\d{1,7})$", description=CROP_QUERY)
    ] = "auto",
    width: Annotated[int | None, Query(ge=MIN_WIDTH, le=MAX_WIDTH, description=WIDTH_QUERY)] = None,
) -> MapView:
    """The view options of ``image.svg`` and ``image.png``; a value out of range is 422 ``invalid_parameter``."""
    return MapView(axes, crop, width)


ViewDep = Annotated[MapView, Depends(map_view)]


def _packed(state: Any, row: dict[str, Any], job_id: str) -> PackedMap:
    packed = state.catalog.find(row["map_id"])
    if packed is None:  # pragma: no cover - a job's map is always stored first
        raise NotFound(f"the map {row['map_id']!r} of job {job_id!r} is gone")
    return packed


def _preset_of(state: Any, row: dict[str, Any]) -> str | None:
    """The job's preset, also when the preset's map was sent by its id (the viewer does): the
    title names it, and the convergence plot gets its known optimum."""
    if row.get("preset"):
        return str(row["preset"])
    return next((name for name, e in state.catalog.presets.items() if e.packed.id == row["map_id"]), None)


def _name(state: Any, row: dict[str, Any], packed: PackedMap) -> str:
    """The map's name for the title (never the bare hash)."""
    return map_name(row["map_id"], preset=_preset_of(state, row), source=packed.source, size=(packed.width, packed.height))


def _view_kwargs(state: Any, row: dict[str, Any], job_id: str, view: MapView) -> dict[str, Any]:
    """The grid, unknown cells, name and view options shared by every map picture of a job."""
    packed = _packed(state, row, job_id)
    return {
        "grid": unpack(packed.width, packed.height, packed.cells),
        "unknown": unpack_unknown(packed),
        "name": _name(state, row, packed),
        "axes": view.axes,
        "crop": parse_crop(view.crop),
        "width": view.width,
    }


def _map_kwargs(row: dict[str, Any], base: dict[str, Any]) -> dict[str, Any]:
    res = row["result"] or {}
    name = base.pop("name")
    return {
        **base,
        "start": (row["start_x"], row["start_y"]),
        "goal": (row["goal_x"], row["goal_y"]),
        "path": res.get("path"),
        "clearance": row["clearance"],
        "flip_y": row.get("frame") is not None,
        **job_caption(row, name),
    }


def _title(name: str, what: str, job_id: str) -> str:
    """The SVG's ``<title>``: the map's name, what is drawn and the job's id."""
    return f"{name} · {what} · job {job_id}"


def _vehicle(row: dict[str, Any]) -> dict[str, Any] | None:
    """A hybrid job's poses and outline (cells), for the footprints along its path."""
    vehicle = (row.get("inputs") or {}).get("vehicle")
    poses = (row["result"] or {}).get("poses")
    if not vehicle or not poses:
        return None
    return {"poses": poses, "robot_radius": vehicle.get("robot_radius"), "footprint": vehicle.get("footprint")}


def _zones(state: Any, row: dict[str, Any], width: int, height: int) -> dict[str, Any] | None:
    """The cells of the layers the job applied (``request.layers``), by kind; None without layers.
    A layer deleted since is left out (its cells are still blocked in the job's map)."""
    applied = ((row.get("request") or {}).get("layers") or {}).get("applied") or []
    book = state.intake.layers
    if not applied or book is None:
        return None
    zones: dict[str, Any] = {}
    for lyr in book.by_id([str(x["id"]) for x in applied]):
        if lyr.kind == "costmap":
            continue  # drawn as the job's cost layer
        mask = lyr.mask(width, height)
        zones[lyr.kind] = mask if lyr.kind not in zones else zones[lyr.kind] | mask
    return zones or None


def _svg(state: Any, row: dict[str, Any], job_id: str, view: MapView) -> str:
    base = _view_kwargs(state, row, job_id, view)
    grid, name = base["grid"], base["name"]
    vehicle = _vehicle(row)
    inputs = row.get("inputs") or {}
    return map_svg(
        **_map_kwargs(row, base),
        zones=_zones(state, row, grid.shape[1], grid.shape[0]),
        title=_title(name, ALGORITHM_LABELS.get(row["algorithm"], row["algorithm"]), job_id),
        vehicle=vehicle,
        costs=_cost_values(state, grid, row, inputs),
        poses=None if vehicle else poses_of((row["result"] or {}).get("path"), inputs.get("start_yaw"), inputs.get("goal_yaw")),
    )


def _cost_values(state: Any, grid: Any, row: dict[str, Any], inputs: dict[str, Any]) -> Any:
    """The job's cost layer (Nav2's values per cell), rebuilt from its stored parameters as the worker
    built it: the inflation costs when the request sent them, with its speed zones' costs (the larger
    in each cell); None without a cost layer."""
    vehicle = inputs.get("vehicle") or {}
    params = inputs.get("cost") or vehicle.get("cost")
    if not params:
        return None
    radius = row["clearance"]
    if vehicle:
        fp = footprint_of(vehicle.get("robot_radius"), vehicle.get("footprint"))
        radius = fp.radius if fp.is_disc else fp.inscribed
    return cost_values(grid, radius, params, lambda layer_id: _costmap(state, layer_id, grid.shape[1], grid.shape[0]))


def _costmap(state: Any, layer_id: str, width: int, height: int) -> Any:
    """A costmap layer's values for a picture (zeros once the layer is deleted: the picture says less)."""
    book = state.intake.layers
    found = [] if book is None else book.by_id([layer_id])
    return found[0].costmap(width, height) if found else np.zeros((height, width), dtype=np.float32)


def _png(state: Any, row: dict[str, Any], job_id: str, view: MapView) -> bytes:
    base = _view_kwargs(state, row, job_id, view)
    grid = base["grid"]
    return map_png(**_map_kwargs(row, base), zones=_zones(state, row, grid.shape[1], grid.shape[0]))


def _convergence(state: Any, row: dict[str, Any], job_id: str, view: MapView) -> str:
    history = (row["result"] or {}).get("best_length_history", [])
    name = _name(state, row, _packed(state, row, job_id))
    algo = ALGORITHM_LABELS.get(row["algorithm"], row["algorithm"])
    return convergence_svg(
        history,
        title=_title(name, f"{algo}: best length per iteration", job_id),
        **convergence_caption(row, _preset_of(state, row)),
    )


def _mapf_svg(state: Any, row: dict[str, Any], job_id: str, view: MapView, t: int | None) -> str:
    base = _view_kwargs(state, row, job_id, view)
    name = base.pop("name")
    caption = mapf_caption(row, name)
    solver = str((row.get("inputs") or {}).get("solver", "lacam"))
    return mapf_svg(**base, **caption, t=t, title=_title(name, f"{solver} mapf", job_id))


Renderer = Callable[[Any, dict[str, Any], str, MapView], bytes | str]
MapfRenderer = Callable[[Any, dict[str, Any], str, MapView, int | None], str]


async def _picture(
    request: Request,
    state: Any,
    cache: PictureCache,
    job_id: str,
    pic: Picture,
    caller: Any,
    t: int | None = None,
    view: MapView | None = None,
) -> Response:
    view = view or MapView()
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
        name, render = mapf.__name__, lambda: mapf(state, row, job_id, view, t)
    else:
        name, render, t = pic.render.__name__, lambda: pic.render(state, row, job_id, view), None
    key = (name, job_id, row["status"], row.get("attempts"), str(row.get("finished_at")), t, view)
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
    """The route function: map pictures take the view options (and mapf's ``t``), the plot none."""
    if pic.mapf is not None:

        async def timed(
            job_id: JobId,
            state: StateDep,
            cache: CacheDep,
            request: Request,
            caller: CallerDep,
            view: ViewDep,
            t: int | None = STEP,
        ) -> Response:
            return await _picture(request, state, cache, job_id, pic, caller, t, view)

        return timed
    if pic.view:

        async def viewed(
            job_id: JobId, state: StateDep, cache: CacheDep, request: Request, caller: CallerDep, view: ViewDep
        ) -> Response:
            return await _picture(request, state, cache, job_id, pic, caller, view=view)

        return viewed

    async def picture(job_id: JobId, state: StateDep, cache: CacheDep, request: Request, caller: CallerDep) -> Response:
        return await _picture(request, state, cache, job_id, pic, caller)

    return picture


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
    view: bool = False
    """Whether it takes the view options (``axes``, ``crop``, ``width``)."""


MAP_PICTURE = (
    "The map (blocked cells dark, their clearance margin light red, unknown cells blue grey with their own legend "
    "entry), the layers the job applied (keepout zones red, temporary obstacles brown, speed zones yellow: "
    "`g.zone#zone-<kind>` with `data-cells`, each with a legend entry), "
    "start (green), goal (amber) and the path (`polyline#path`, in grid units). Row 0 is at the top, except "
    "for ROS maps, drawn y up. Titled by the map's name: a preset's (also sent by its map id), else where the map "
    "came from, its size and a short id. Axes in metres when the map has a frame (`axes`), the map cropped "
    "(`crop`: by default a ROS map's unknown padding is left out) and sized (`width`) by the query parameters; "
    "the root `svg` carries the window drawn (`data-crop`, cells `x0,y0,x1,y1`) and `data-axes`. "
    "A mapf job: every agent's path (`polyline.agent-path[data-agent=i]`, its points `paths[i]`), each agent's "
    "start and goal in its colour, and the agents, sum of costs and makespan in the legend; with `t`, every "
    "agent's cell at step `t` (`circle.agent-at`)."
)
PNG_PICTURE = "The same picture as `image.svg`, as a PNG, with the same `axes`, `crop` and `width`."
CONVERGENCE = (
    "Best path length per iteration (MGA*, MPSO*); `polyline#convergence`. Iterations before the first feasible "
    "path are a shaded band (`rect#infeasible`) with a legend entry saying so; the final value, the refinement "
    "step and a preset's exact optimum (dashed) are named in the legend under the plot, so no label covers another."
)
WHAT = {SVG: "An SVG image.", PNG: "A PNG image."}

PICTURES = [
    Picture("/{job_id}/image.svg", "job_svg", "Picture of a job (SVG)", MAP_PICTURE, _svg, SVG, _mapf_svg, True),
    Picture("/{job_id}/image.png", "job_png", "Picture of a job (PNG)", PNG_PICTURE, _png, PNG, None, True),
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
