"""Pictures of a job: the map with its path, and the convergence plot."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Response
from fastapi.concurrency import run_in_threadpool

from ..deps import StateDep
from ..errors import NotFound
from ..maps import unpack
from ..openapi import problem_responses
from ..render import convergence_caption, convergence_svg, job_caption, map_png, map_svg
from .jobs import JobId

router = APIRouter(prefix="/jobs", tags=["jobs"])

SVG = "image/svg+xml"


def _picture_args(state: Any, job_id: str) -> tuple[dict[str, Any], Any]:
    row = state.store.get_job(job_id)
    if row is None:
        raise NotFound(f"no job with id {job_id!r}")
    packed = state.catalog.find(row["map_id"])
    if packed is None:  # pragma: no cover - a job's map is always stored first
        raise NotFound(f"the map {row['map_id']!r} of job {job_id!r} is gone")
    return row, unpack(packed.width, packed.height, packed.cells)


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


@router.get(
    "/{job_id}/image.svg",
    summary="Picture of a job (SVG)",
    description=(
        "The map (blocked cells dark, their clearance margin light red), start (green), goal (red) and "
        "the path (`polyline#path`, in grid units). Row 0 is at the top, except for ROS maps, drawn y up."
    ),
    response_class=Response,
    responses={200: {"content": {SVG: {}}, "description": "An SVG image."}, **problem_responses(404, 422)},
)
async def job_svg(job_id: JobId, state: StateDep) -> Response:
    def build() -> str:
        row, grid = _picture_args(state, job_id)
        return map_svg(**_map_kwargs(row, grid), title=f"job {job_id} ({row['algorithm']})")

    return Response(await run_in_threadpool(build), media_type=SVG)


@router.get(
    "/{job_id}/image.png",
    summary="Picture of a job (PNG)",
    description="The same picture as `image.svg`, as a PNG.",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}, "description": "A PNG image."}, **problem_responses(404, 422)},
)
async def job_png(job_id: JobId, state: StateDep) -> Response:
    def build() -> bytes:
        row, grid = _picture_args(state, job_id)
        return map_png(**_map_kwargs(row, grid))

    return Response(await run_in_threadpool(build), media_type="image/png")


@router.get(
    "/{job_id}/convergence.svg",
    summary="Convergence plot of a job (SVG)",
    description="Best path length per iteration (MGA*, MPSO*); `polyline#convergence`.",
    response_class=Response,
    responses={200: {"content": {SVG: {}}, "description": "An SVG image."}, **problem_responses(404, 422)},
)
async def job_convergence(job_id: JobId, state: StateDep) -> Response:
    def build() -> str:
        row = state.store.get_job(job_id)
        if row is None:
            raise NotFound(f"no job with id {job_id!r}")
        history = (row["result"] or {}).get("best_length_history", [])
        return convergence_svg(
            history, title=f"job {job_id} ({row['algorithm']}): best length per iteration", **convergence_caption(row)
        )

    return Response(await run_in_threadpool(build), media_type=SVG)
