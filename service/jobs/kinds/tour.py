"""The ``tour`` kind: a robot through several waypoints, in the given order or the best one.

Nav2's ``ComputePathThroughPoses`` (goals in order, ``allow_partial_planning``,
``last_reached_index``) and OSRM's ``trip`` (the order optimised) in one job. With
``order: optimize`` the exact distance matrix of every point is computed first (one search
per point, :mod:`planners.matrix`) and the order comes from :func:`planners.tour.order_tour`
(the optimum up to 12 waypoints). Each leg is then the exact shortest path of its two points,
re-checked by the geometry code. A leg with no path ends the tour there: with
``allow_partial`` the job succeeds with the legs up to it, else it is refused as a closed
environment naming the leg.
"""

from __future__ import annotations

import itertools
import time
import uuid
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, Field

from planners import new_seed
from planners.anyangle.exact import shortest_path
from planners.errors import InvalidParameter
from planners.geometry import Geometry, path_length
from planners.matrix import distance_matrix
from planners.tour import EXACT_MAX, order_tour

from ...api.schemas import (
    JobError,
    JobStatusName,
    JobTimings,
    MapFrame,
    MapRef,
    NonNegative,
    Point,
    UnitsName,
    UnknownMode,
    _Strict,
    timings_of,
    world_path_of,
)
from ...errors import ApiError, ClosedEnvironment
from ..intake import Context, Intake, Units, check_timeout, resolve_map
from ..records import JobRecord
from ..spec import JobSpec, Outcome
from .base import JobKind, RunContext
from .matrix import MAX_POINTS, _cells

__all__ = ["TOUR", "TourJob", "TourKind", "TourRequest"]

ORDER_SHARE_S = 1.0
"""Seconds (at most half the deadline left) an optimised order of more than 12 waypoints may search."""


class TourRequest(_Strict):
    """A start, waypoints and where the tour ends: at `end`, back at the start (`roundtrip`), or at the last waypoint."""

    map: MapRef
    start: Point
    waypoints: list[Point] = Field(min_length=1, max_length=MAX_POINTS, description=f"1 to {MAX_POINTS} stops.")
    end: Point | None = Field(None, description="Where the tour ends (after every waypoint).")
    roundtrip: bool = Field(False, description="Back to the start after the last waypoint (instead of `end`).")
    order: Literal["fixed", "optimize"] = Field(
        "fixed", description=f"`fixed`: as given; `optimize`: the shortest order (proven optimal up to {EXACT_MAX} waypoints)."
    )
    allow_partial: bool = Field(False, description="A leg with no path ends the tour there instead of refusing it.")
    clearance: NonNegative = Field(0.0, description="Safety distance d >= 0, in `units`.")
    units: UnitsName = Field("cells", description="`cells`, or `metres` in the map frame (a ROS map).")
    unknown: UnknownMode | None = None
    timeout_s: float | None = Field(None, gt=0, allow_inf_nan=False, strict=True, description="Deadline for the whole tour.")
    priority: Literal["interactive", "batch"] = "interactive"


class Leg(BaseModel):
    from_point: str = Field(description="`start`, `waypoints[i]` or `end`.")
    to_point: str
    path: list[tuple[float, float]]
    length: float = Field(description="In cells.")
    world_path: list[tuple[float, float]] | None = None
    length_m: float | None = None


class FailedLeg(BaseModel):
    from_point: str
    to_point: str
    reason: Literal["source_blocked", "target_blocked", "not_connected", "stopped"]


class TourResult(BaseModel):
    order: list[int] = Field(description="Waypoint indices in visiting order (every waypoint, reached or not).")
    legs: list[Leg]
    length: float = Field(description="Sum of the legs, in cells.")
    length_m: float | None = None
    complete: bool
    last_reached_index: int = Field(description="Position in `order` of the last waypoint reached (-1: none).")
    failed_leg: FailedLeg | None = None
    method: str = Field(description="How the order was found: `fixed`, `held_karp` (optimal), `vroom`, ...")
    proven_optimal: bool = Field(description="The order is the shortest (and every leg is exact).")


class TourJob(BaseModel):
    """A tour through waypoints, from `queued` to a terminal state."""

    id: str
    kind: Literal["tour"] = "tour"
    status: JobStatusName
    map_id: str
    preset: str | None
    clearance: float
    timeout_s: float
    waypoints: int
    result: TourResult | None = None
    error: JobError | None
    timings: JobTimings
    frame: MapFrame | None = None


EXAMPLES: dict[str, dict[str, Any]] = {
    "three-stops": {
        "summary": "Three stops on paper-env1, best order, back home",
        "value": {
            "map": {"preset": "paper-env1"},
            "start": [1, 1],
            "waypoints": [[22, 30], [20, 3], [1, 28]],
            "order": "optimize",
            "roundtrip": True,
        },
    },
}


def _label(node: int, n: int) -> str:
    return "start" if node == 0 else f"waypoints[{node - 1}]" if node <= n else "end"


class TourKind(JobKind[TourRequest]):
    name: ClassVar[str] = "tour"
    path: ClassVar[str] = "/tour"
    request_model: ClassVar[type[BaseModel]] = TourRequest
    response_model: ClassVar[type[BaseModel]] = TourJob
    summary: ClassVar[str] = "A path through waypoints, in order or in the best order"
    description: ClassVar[str] = (
        "From `start` through every waypoint to `end`, back to the start (`roundtrip`), or to the last waypoint. "
        "`order: optimize` finds the shortest order over the exact distance matrix (proven optimal up to "
        f"{EXACT_MAX} waypoints). Answers the order, each leg's exact path and length, and `last_reached_index`; "
        "a leg with no path is a 422 `closed_environment` naming it, or with `allow_partial` the tour up to it."
    )
    examples: ClassVar[dict[str, dict[str, Any]]] = EXAMPLES

    def validate(self, req: TourRequest, ctx: Context) -> Intake:
        if req.end is not None and req.roundtrip:
            raise InvalidParameter("give end or roundtrip, not both")
        timeout = check_timeout(req.timeout_s, ctx.settings)
        found = resolve_map(req.map, req.unknown, ctx)
        units = Units(req.units, found.packed)
        clearance = units.length(req.clearance)
        w, h = found.packed.width, found.packed.height
        if 2 * clearance >= min(w, h):
            raise InvalidParameter(f"clearance {req.clearance} leaves no room inside a {w} x {h} map")
        start = _cells(units, [req.start], "start", w, h)[0]
        waypoints = _cells(units, req.waypoints, "waypoints", w, h)
        end = None if req.end is None else _cells(units, [req.end], "end", w, h)[0]
        spec = JobSpec(
            job_id=str(uuid.uuid4()),
            kind=self.name,
            map_id=found.packed.id,
            seed=new_seed(),
            timeout_s=timeout,
            inputs={
                "clearance": clearance,
                "start": start,
                "waypoints": waypoints,
                "end": end,
                "roundtrip": req.roundtrip,
                "order": req.order,
                "allow_partial": req.allow_partial,
            },
        )
        return Intake(spec, found.packed, found.preset, found.frame, {"units": req.units})

    def public(self, rec: JobRecord) -> TourJob:
        inputs = rec.inputs or {}
        res = rec.result
        frame = rec.frame
        scale = None if frame is None else float(frame["resolution"])
        result = None
        if res is not None and "legs" in res:
            legs = [
                Leg(
                    from_point=leg["from"],
                    to_point=leg["to"],
                    path=leg["path"],
                    length=leg["length"],
                    world_path=world_path_of(leg["path"], frame),
                    length_m=None if scale is None else leg["length"] * scale,
                )
                for leg in res["legs"]
            ]
            failed = res.get("failed_leg")
            result = TourResult(
                order=res["order"],
                legs=legs,
                length=res["length"],
                length_m=None if scale is None else res["length"] * scale,
                complete=res["complete"],
                last_reached_index=res["last_reached_index"],
                failed_leg=None if failed is None else FailedLeg(from_point=failed["from"], to_point=failed["to"], reason=failed["reason"]),
                method=res["method"],
                proven_optimal=res["proven_optimal"],
            )
        return TourJob(
            id=rec.id,
            status=rec.status,
            map_id=rec.map_id,
            preset=rec.preset,
            clearance=rec.clearance or 0.0,
            timeout_s=rec.timeout_s,
            waypoints=len(inputs.get("waypoints") or []),
            result=result,
            error=None if rec.error_code is None else JobError(code=rec.error_code, message=rec.error_message or rec.error_code),
            timings=timings_of(rec.created_at, rec.started_at, rec.finished_at, rec.planning_s),
            frame=None if frame is None else MapFrame(**frame),
        )

    def refusal(self, rec: JobRecord, location: str) -> ApiError | None:
        """A tour with a leg that has no path (and no ``allow_partial``) is a closed environment, naming the leg."""
        if rec.status != "failed" or rec.error_code != "closed_environment":
            return None
        failed = (rec.result or {}).get("failed_leg") or {}
        return ClosedEnvironment(rec.error_message or "a leg of the tour has no path", headers={"Location": location},
                                 job_id=rec.id, failed_leg=failed)  # fmt: skip

    def run(self, spec: JobSpec, ctx: RunContext) -> Outcome:
        """The order (over the exact matrix when optimised), then each leg's exact path in that order."""
        t0 = time.perf_counter()
        inputs = spec.inputs
        geo = ctx.problems.geometry(spec.map_id, inputs["clearance"])
        n = len(inputs["waypoints"])
        points = [inputs["start"], *inputs["waypoints"], *([inputs["end"]] if inputs["end"] is not None else [])]
        end = 0 if inputs["roundtrip"] else (n + 1 if inputs["end"] is not None else None)
        comp = [geo.component(p) for p in points]
        if inputs["order"] == "optimize" and n > 1:
            result = self._optimized(geo, points, n, end, comp, spec, ctx, t0)
        else:
            result = _legs(geo, points, list(range(n)), end, comp, "fixed", inputs["order"] == "optimize")
        return _outcome(result, inputs["allow_partial"], time.perf_counter() - t0)

    def _optimized(self, geo: Geometry, points: list[list[float]], n: int, end: int | None, comp: list[int], spec: JobSpec,
                   ctx: RunContext, t0: float) -> dict[str, Any]:
        deadline = t0 + spec.timeout_s
        matrix = distance_matrix(geo, points, stop=lambda: "deadline_exceeded" if time.perf_counter() > deadline else None)
        d = matrix.lengths
        reach = [k for k in range(1, n + 1) if comp[k] and comp[k] == comp[0]]
        unreached = [k for k in range(1, n + 1) if k not in reach]
        end_ok = end is None or end == 0 or (comp[end] and comp[end] == comp[0])
        # order the reachable waypoints (node 0 the start, then them, then the end); the unreachable come last
        keep = [0, *reach, *([end] if end is not None and end > 0 and end_ok else [])]
        sub = d[np.ix_(keep, keep)]
        sub_end = None if end is None else (0 if end == 0 else (len(keep) - 1 if end_ok else None))
        left = deadline - time.perf_counter()
        found = order_tour(sub, len(reach), sub_end, optimize=True, deadline_s=min(ORDER_SHARE_S, max(0.0, left / 2)))
        order = [reach[k] - 1 for k in found.order] + [k - 1 for k in unreached]
        return _legs(geo, points, order, end, comp, found.method, found.proven_optimal and not unreached)


def _legs(geo: Geometry, points: list[list[float]], order: list[int], end: int | None, comp: list[int], method: str,
          proven: bool) -> dict[str, Any]:
    """Each leg's exact path in ``order`` (waypoint indices), stopping at the first leg with no path."""
    n = len(points) - (1 if end is not None and end > 0 else 0) - 1
    seq = [0, *[k + 1 for k in order], *([end] if end is not None else [])]
    legs: list[dict[str, Any]] = []
    failed = None
    for a, b in itertools.pairwise(seq):
        reason = None if comp[a] and comp[b] and comp[a] == comp[b] else (
            "source_blocked" if not comp[a] else "target_blocked" if not comp[b] else "not_connected")
        route = None if reason else shortest_path(geo, np.array(points[a], float), np.array(points[b], float))
        path = None if route is None else route.path
        if path is None or not geo.path_free(path):
            failed = {"from": _label(a, n), "to": _label(b, n), "reason": reason or "not_connected"}
            break
        path[0], path[-1] = points[a], points[b]
        legs.append({"from": _label(a, n), "to": _label(b, n), "path": path.tolist(), "length": path_length(path)})
    reached = sum(1 for leg in legs if leg["to"].startswith("waypoints"))
    return {
        "order": order,
        "legs": legs,
        "length": float(sum(leg["length"] for leg in legs)),
        "complete": failed is None,
        "last_reached_index": reached - 1,
        "failed_leg": failed,
        "method": method,
        "proven_optimal": bool(proven and failed is None),
    }


def _outcome(result: dict[str, Any], allow_partial: bool, elapsed: float) -> Outcome:
    failed = result["failed_leg"]
    if failed is None or allow_partial:
        return Outcome("succeeded", result, planning_s=elapsed)
    why = {"source_blocked": "its first point is blocked", "target_blocked": "its last point is blocked",
           "not_connected": "its points lie in different free components", "stopped": "the deadline passed"}[failed["reason"]]  # fmt: skip
    message = f"the leg from {failed['from']} to {failed['to']} has no path: {why}"
    code = "deadline_exceeded" if failed["reason"] == "stopped" else "closed_environment"
    return Outcome("failed", result, code, message, planning_s=elapsed)


TOUR = TourKind()
