"""Pictures of a job: the map with its path, and the convergence plot.

Each picture is rendered once per job state and kept (:mod:`service.pictures.cache`), with
a strong ``ETag`` (a hash of the bytes) so that a client holding it gets ``304 Not
Modified``; ``X-Cache: hit`` says that this request started no render. A picture's key
holds the job's status, attempts and finish time, so a job that finishes gets a new one.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any, NamedTuple

from fastapi import APIRouter, Depends, Request, Response
from fastapi.concurrency import run_in_threadpool

from ...errors import NotFound
from ...jobs.kinds import kind_of
from ...maps.packing import unpack
from ...pictures.cache import PictureCache, etag_matches
from ...pictures.render import convergence_caption, convergence_svg, job_caption, map_png, map_svg
from ..deps import CallerDep, StateDep
from ..openapi import problem_responses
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


def _svg(state: Any, row: dict[str, Any], job_id: str) -> str:
    return map_svg(**_map_kwargs(row, _grid(state, row, job_id)), title=f"job {job_id} ({row['algorithm']})")


def _png(state: Any, row: dict[str, Any], job_id: str) -> bytes:
    return map_png(**_map_kwargs(row, _grid(state, row, job_id)))


def _convergence(state: Any, row: dict[str, Any], job_id: str) -> str:
    history = (row["result"] or {}).get("best_length_history", [])
    return convergence_svg(
        history, title=f"job {job_id} ({row['algorithm']}): best length per iteration", **convergence_caption(row)
    )


Renderer = Callable[[Any, dict[str, Any], str], bytes | str]


async def _picture(
    request: Request, state: Any, cache: PictureCache, job_id: str, render: Renderer, media_type: str, caller: Any
) -> Response:
    row = await run_in_threadpool(state.store.get_job, job_id)
    if row is None or not caller.may_see(row.get("owner")):
        raise NotFound(f"no job with id {job_id!r}")
    if not kind_of(row["kind"]).pictures:
        raise NotFound(f"job {job_id!r} is a {row['kind']!r} job: pictures are drawn of plans only")
    key = (render.__name__, job_id, row["status"], row.get("attempts"), str(row.get("finished_at")))
    picture, hit = await cache.get(key, lambda: render(state, row, job_id))
    headers = {"ETag": picture.etag, "Cache-Control": "no-cache", "X-Cache": "hit" if hit else "miss"}
    if etag_matches(request.headers.get("if-none-match"), picture.etag):
        return Response(status_code=304, headers=headers)
    return Response(picture.data, media_type=media_type, headers=headers)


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


def _route(render: Renderer, media_type: str) -> Callable[..., Any]:
    async def picture(job_id: JobId, state: StateDep, cache: CacheDep, request: Request, caller: CallerDep) -> Response:
        return await _picture(request, state, cache, job_id, render, media_type, caller)

    return picture


class Picture(NamedTuple):
    """One picture route: ``GET /jobs{path}``, named ``name`` (the OpenAPI operation id's stem)."""

    path: str
    name: str
    summary: str
    description: str
    render: Renderer
    media_type: str


MAP_PICTURE = (
    "The map (blocked cells dark, their clearance margin light red), start (green), goal (red) and "
    "the path (`polyline#path`, in grid units). Row 0 is at the top, except for ROS maps, drawn y up."
)
PNG_PICTURE = "The same picture as `image.svg`, as a PNG."
CONVERGENCE = "Best path length per iteration (MGA*, MPSO*); `polyline#convergence`."
WHAT = {SVG: "An SVG image.", PNG: "A PNG image."}

PICTURES = [
    Picture("/{job_id}/image.svg", "job_svg", "Picture of a job (SVG)", MAP_PICTURE, _svg, SVG),
    Picture("/{job_id}/image.png", "job_png", "Picture of a job (PNG)", PNG_PICTURE, _png, PNG),
    Picture("/{job_id}/convergence.svg", "job_convergence", "Convergence plot (SVG)", CONVERGENCE, _convergence, SVG),
]

for pic in PICTURES:
    router.add_api_route(
        pic.path,
        _route(pic.render, pic.media_type),
        methods=["GET"],
        name=pic.name,
        summary=pic.summary,
        description=pic.description + CACHING,
        response_class=Response,
        responses=_ok(pic.media_type, WHAT[pic.media_type]),
    )
