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

import time
import uuid
from typing import Any, ClassVar, Literal

from pydantic import BaseModel, Field

from planners import new_seed
from planners.errors import InvalidParameter
from planners.tour import EXACT_MAX, plan_tour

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
from ...errors import ApiError, ClosedEnvironment
from ..intake import Context, Intake, Units, check_timeout, disc_radius, points_in_cells, resolve_map
from ..records import JobRecord
from ..spec import JobSpec, Outcome
from .base import JobKind, KindJob, RunContext, job_fields
from .matrix import MAX_POINTS

__all__ = ["TOUR", "TourJob", "TourKind", "TourRequest"]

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
    robot_radius: Positive | None = Field(
        None,
        description="A round robot of this radius, in `units` (DESIGN §1b), instead of the square `clearance` "
        "(give one): every distance and path is the disc's (`exact` only; the distances by an A* per pair, or one Dijkstra per row when cheaper).",
    )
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


class TourJob(KindJob):
    """A tour through waypoints, from `queued` to a terminal state."""

    kind: Literal["tour"] = "tour"
    clearance: float
    robot_radius: float | None = Field(None, description="The round robot's radius in cells, when the request gave one.")
    waypoints: int
    result: TourResult | None = None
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
        radius = disc_radius(req.robot_radius, clearance, units, found.packed)
        start = points_in_cells(units, [req.start], "start", w, h)[0]
        waypoints = points_in_cells(units, req.waypoints, "waypoints", w, h)
        end = None if req.end is None else points_in_cells(units, [req.end], "end", w, h)[0]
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
                **({} if radius is None else {"robot_radius": radius}),
            },
        )
        return Intake(spec, found.packed, found.preset, found.frame, {"units": req.units, **found.layers_request()})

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
            **job_fields(rec),
            clearance=rec.clearance or 0.0,
            robot_radius=(rec.inputs or {}).get("robot_radius"),
            waypoints=len(inputs.get("waypoints") or []),
            result=result,
        )

    def refusal(self, rec: JobRecord, location: str) -> ApiError | None:
        """A tour with a leg that has no path (and no ``allow_partial``) is a closed environment, naming the leg."""
        if rec.status != "failed" or rec.error_code != "closed_environment":
            return None
        failed = (rec.result or {}).get("failed_leg") or {}
        return ClosedEnvironment(rec.error_message or "a leg of the tour has no path", headers={"Location": location},
                                 job_id=rec.id, failed_leg=failed)  # fmt: skip

    def run(self, spec: JobSpec, ctx: RunContext) -> Outcome:
        """:func:`planners.tour.plan_tour` on the worker's cached geometry, within the job's deadline."""
        t0 = time.perf_counter()
        inputs = spec.inputs
        geo = ctx.problems.geometry_for(spec.map_id, inputs["clearance"], inputs.get("robot_radius"))
        tour = plan_tour(geo, inputs["start"], inputs["waypoints"], end=inputs["end"], roundtrip=inputs["roundtrip"],
                         optimize=inputs["order"] == "optimize", deadline_s=spec.timeout_s)  # fmt: skip
        result = tour.to_dict()
        return _outcome(result, inputs["allow_partial"], time.perf_counter() - t0)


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
