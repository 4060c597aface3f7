"""The ``matrix`` kind: the distance from every source to every target on one map (OSRM's ``table``).

Distances come from :func:`planners.matrix.distance_matrix`: one one-to-many search per
source on the map's prepared mesh, the rows on every core of the worker. A pair with no
path is ``null`` with its reason in ``unreachable`` (a point on a blocked cell says which
one; two points in different free components are ``not_connected``). Points outside the map
are refused before anything is stored (``point_out_of_bounds`` with the list and index).
On a map with a world frame the distances are in metres, else in cells (``units`` says).
"""

from __future__ import annotations

import math
import threading
import time
import uuid
from collections.abc import Callable, Iterable, Sequence
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, Field

from planners import new_seed
from planners.errors import InvalidParameter
from planners.matrix import distance_matrix

from ...api.schemas import (
    MapFrame,
    MapRef,
    NonNegative,
    Point,
    Positive,
    UnitsName,
    UnknownMode,
    _Strict,
    world_path_of,
)
from ...errors import UnsupportedParameter
from ..intake import Context, Intake, Units, check_timeout, disc_radius, points_in_cells, resolve_map
from ..records import JobRecord
from ..spec import JobSpec, Outcome
from .base import JobKind, KindJob, RunContext, job_fields

__all__ = ["MATRIX", "MatrixJob", "MatrixKind", "MatrixRequest"]

MAX_POINTS = 1000
"""Points one list may hold (a 1,000 x 1,000 matrix at most)."""
MAX_PATH_PAIRS = 10_000
"""Pairs whose paths a matrix may return (``paths: true``): their polylines are the answer's bulk."""


class MatrixRequest(_Strict):
    """Distances between point sets on one map: ``sources`` x ``targets``, or ``points`` all-to-all."""

    map: MapRef
    sources: list[Point] | None = Field(None, min_length=1, max_length=MAX_POINTS, description="Rows of the matrix.")
    targets: list[Point] | None = Field(None, min_length=1, max_length=MAX_POINTS, description="Columns of the matrix.")
    points: list[Point] | None = Field(
        None, min_length=1, max_length=MAX_POINTS, description="All-to-all: sources and targets both (instead of the two)."
    )
    algorithm: Literal["exact", "astar"] = Field(
        "exact", description="`exact` (the any-angle optimum, default) or `astar` (8-connected grid distances; cell centres)."
    )
    clearance: NonNegative = Field(0.0, description="Safety distance d >= 0, in `units`.")
    robot_radius: Positive | None = Field(
        None,
        description="A round robot of this radius, in `units` (DESIGN §1b), instead of the square `clearance` "
        "(give one): every distance and path is the disc's (`exact` only; an A* per pair, or one Dijkstra per row when the row's first A*s show it cheaper).",
    )
    units: UnitsName = Field("cells", description="Units of the points and the clearance: `cells`, or `metres` in the map frame.")
    unknown: UnknownMode | None = None
    paths: bool = Field(False, description=f"Also answer each pair's path (at most {MAX_PATH_PAIRS} pairs).")
    timeout_s: float | None = Field(None, gt=0, allow_inf_nan=False, strict=True, description="Deadline for the whole matrix.")
    priority: Literal["interactive", "batch"] = "interactive"


class Unreachable(BaseModel):
    source: int
    target: int
    reason: Literal["source_blocked", "target_blocked", "not_connected", "stopped"]


class MatrixResult(BaseModel):
    distances: list[list[float | None]] = Field(description="`distances[i][j]` from source i to target j, in `units`; null: no path.")
    units: Literal["m", "cells"] = Field(description="`m` on a map with a world frame, else `cells`.")
    unreachable: list[Unreachable] = Field(description="Every null pair and why it has no path.")
    paths: list[list[list[tuple[float, float]] | None]] | None = Field(None, description="With `paths: true`: each pair's path, in cells.")
    world_paths: list[list[list[tuple[float, float]] | None]] | None = None
    searches: int = Field(description="One-to-many searches run (one per source; all-to-all mirrors half of each).")
    expansions: int


class MatrixJob(KindJob):
    """A distance matrix, from `queued` to a terminal state."""

    kind: Literal["matrix"] = "matrix"
    algorithm: str
    clearance: float
    robot_radius: float | None = Field(None, description="The round robot's radius in cells, when the request gave one.")
    sources: int = Field(description="Rows.")
    targets: int = Field(description="Columns.")
    result: MatrixResult | None = None
    frame: MapFrame | None = None


EXAMPLES: dict[str, dict[str, Any]] = {
    "robots-to-tasks": {
        "summary": "Two robots to three tasks on paper-env1",
        "value": {
            "map": {"preset": "paper-env1"},
            "sources": [[1, 1], [2, 5]],
            "targets": [[22, 30], [20, 3], [1, 28]],
        },
    },
    "all-to-all": {
        "summary": "All-to-all between four stops, with the paths",
        "value": {"map": {"preset": "paper-env1"}, "points": [[1, 1], [22, 30], [20, 3], [1, 28]], "paths": True},
    },
}


class MatrixKind(JobKind[MatrixRequest]):
    name: ClassVar[str] = "matrix"
    path: ClassVar[str] = "/matrix"
    request_model: ClassVar[type[BaseModel]] = MatrixRequest
    response_model: ClassVar[type[BaseModel]] = MatrixJob
    summary: ClassVar[str] = "Distances from every source to every target"
    description: ClassVar[str] = (
        f"`sources` x `targets` (or `points`, all-to-all), up to {MAX_POINTS} each. One one-to-many search per source "
        "on the map's prepared mesh (not one plan per pair). `distances[i][j]` is `null` where no path exists, with the "
        "reason in `unreachable`. Metres on a map with a world frame. **200** with the matrix, or **202** and a "
        "`Location` to poll; `GET /jobs/{id}/result.csv` gives it as CSV."
    )
    examples: ClassVar[dict[str, dict[str, Any]]] = EXAMPLES

    def validate(self, req: MatrixRequest, ctx: Context) -> Intake:
        if req.points is not None and (req.sources is not None or req.targets is not None):
            raise InvalidParameter("give points (all-to-all) or sources and targets, not both")
        if req.points is None and (req.sources is None or req.targets is None):
            raise InvalidParameter("give sources and targets, or points for all-to-all")
        timeout = check_timeout(req.timeout_s, ctx.settings)
        found = resolve_map(req.map, req.unknown, ctx)
        units = Units(req.units, found.packed)
        clearance = units.length(req.clearance)
        w, h = found.packed.width, found.packed.height
        if 2 * clearance >= min(w, h):
            raise InvalidParameter(f"clearance {req.clearance} leaves no room inside a {w} x {h} map")
        radius = disc_radius(req.robot_radius, clearance, units, found.packed)
        if radius is not None and req.algorithm != "exact":
            raise UnsupportedParameter(
                "a round robot's matrix is exact only", details={"parameter": "robot_radius", "algorithm": req.algorithm}
            )
        symmetric = req.points is not None
        given = req.points if req.points is not None else req.sources or []
        sources = points_in_cells(units, given, "points" if symmetric else "sources", w, h)
        targets = None if symmetric else points_in_cells(units, req.targets or [], "targets", w, h)
        pairs = len(sources) * (len(sources) if targets is None else len(targets))
        if req.paths and pairs > MAX_PATH_PAIRS:
            raise InvalidParameter(f"paths: true is limited to {MAX_PATH_PAIRS} pairs; this matrix has {pairs}")
        if req.algorithm == "astar":
            for name, pts in (("sources", sources), ("targets", targets or [])):
                if any(x != round(x) or y != round(y) for x, y in pts):
                    raise InvalidParameter(f"an astar matrix needs cell centres (integer {name} in cells); use exact for other points")
        spec = JobSpec(
            job_id=str(uuid.uuid4()),
            kind=self.name,
            map_id=found.packed.id,
            seed=new_seed(),
            timeout_s=timeout,
            inputs={"algorithm": req.algorithm, "variant": None, "params": {}, "clearance": clearance,
                    "sources": sources, "targets": targets, "paths": req.paths,
                    **({} if radius is None else {"robot_radius": radius})},
        )
        return Intake(spec, found.packed, found.preset, found.frame, {"units": req.units, **found.layers_request()})

    def public(self, rec: JobRecord) -> MatrixJob:
        inputs = rec.inputs or {}
        n = len(inputs.get("sources") or [])
        m = n if inputs.get("targets") is None else len(inputs["targets"])
        res = rec.result
        frame = rec.frame
        result = None
        if res is not None and "distances" in res:
            scale = 1.0 if frame is None else float(frame["resolution"])
            dist = res["distances"] if scale == 1.0 else [[None if d is None else d * scale for d in row] for row in res["distances"]]
            paths = res.get("paths")
            result = MatrixResult(
                distances=dist,
                units="cells" if frame is None else "m",
                unreachable=[Unreachable(source=i, target=j, reason=r) for i, j, r in res.get("unreachable", [])],
                paths=paths,
                world_paths=None if paths is None or frame is None else [[world_path_of(p, frame) for p in row] for row in paths],
                searches=res.get("searches", 0),
                expansions=res.get("expansions", 0),
            )
        return MatrixJob(
            **job_fields(rec),
            algorithm=rec.algorithm or "exact",
            clearance=rec.clearance or 0.0,
            robot_radius=(rec.inputs or {}).get("robot_radius"),
            sources=n,
            targets=m,
            result=result,
        )

    def table(self, rec: JobRecord) -> tuple[list[str], Iterable[Sequence[Any]]] | None:
        """One row per pair: its points (in cells), its distance (``units``) or its reason."""
        job = self.public(rec)
        if job.result is None:
            return None
        inputs = rec.inputs or {}
        sources = inputs.get("sources") or []
        targets = sources if inputs.get("targets") is None else inputs["targets"]
        why = {(u.source, u.target): u.reason for u in job.result.unreachable}
        dist = job.result.distances

        def rows() -> Iterable[Sequence[Any]]:
            for i, (sx, sy) in enumerate(sources):
                for j, (tx, ty) in enumerate(targets):
                    d = dist[i][j]
                    yield i, j, sx, sy, tx, ty, "" if d is None else repr(d), why.get((i, j), "")

        header = ["source", "target", "source_x", "source_y", "target_x", "target_y", "distance", "reason"]
        return header, rows()

    def run(self, spec: JobSpec, ctx: RunContext) -> Outcome:
        """Every row on the worker's cached geometry, on every core; the deadline is the matrix's."""
        inputs = spec.inputs
        geo = ctx.problems.geometry_for(spec.map_id, inputs["clearance"], inputs.get("robot_radius"))
        stop = _stopper(spec.timeout_s, ctx)
        matrix = distance_matrix(geo, inputs["sources"], inputs["targets"], algorithm=inputs["algorithm"],
                                 paths=bool(inputs.get("paths")), stop=stop)  # fmt: skip
        lengths = matrix.lengths
        n = lengths.shape[0]
        result: dict[str, Any] = {
            "distances": [[d if math.isfinite(d) else None for d in row] for row in lengths.tolist()],
            "unreachable": [[int(i), int(j), matrix.reason(i, j)] for i, j in zip(*(~np.isfinite(lengths)).nonzero(), strict=True)],
            "searches": n,
            "expansions": matrix.expansions,
        }
        if matrix.paths is not None:
            result["paths"] = [[None if p is None else p.tolist() for p in row] for row in matrix.paths]
        if matrix.stopped is not None:
            code = "cancelled" if matrix.stopped == "cancelled" else "deadline_exceeded"
            status = "cancelled" if code == "cancelled" else "failed"
            message = "cancelled" if code == "cancelled" else f"the matrix's deadline ({spec.timeout_s:g} s) passed before every row was done"
            return Outcome(status, result, code, message, planning_s=matrix.elapsed_s)
        return Outcome("succeeded", result, planning_s=matrix.elapsed_s)


def _stopper(timeout_s: float, ctx: RunContext) -> Callable[[], str | None]:
    """The rows' stop check: the job's deadline, then a cancel (asked from every row's thread, one at a time:
    a worker's cancel check reads its pipe)."""
    deadline = time.perf_counter() + timeout_s
    lock = threading.Lock()

    def stop() -> str | None:
        if time.perf_counter() > deadline:
            return "deadline_exceeded"
        if ctx.cancel is not None:
            with lock:
                if ctx.cancel():
                    return "cancelled"
        return None

    return stop


MATRIX = MatrixKind()
