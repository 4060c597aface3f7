"""The ``plans`` kind: many start/goal pairs on one map in one job, answered in order.

A fleet replans many robots at once on the same map: one request, one stored job, one
worker run in which every pair reuses the map's cached problem (``Problem.with_endpoints``)
instead of a request, a row and a hand-over per pair. Every pair is validated before the
job is stored (a bad pair refuses the whole request with the pair's index in
``details.pair``); each pair's answer has the fields of a plan's result. A pair with no
path (a closed environment) is an answer, not an error: the job still succeeds.
"""

from __future__ import annotations

import time
import uuid
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, Field

from planners import GoalBlocked, PlanningError, StartBlocked, Termination, new_seed, plan
from planners.disc import DISC_ALGORITHMS, DiscGeometry

from ...api.poses import nav_path_of, poses_of, world_poses_of
from ...api.schemas import (
    SEED_MAX,
    AlgorithmName,
    JobError,
    MapFrame,
    MapRef,
    NonNegative,
    Pose,
    Positive,
    UnitsName,
    UnknownMode,
    _Strict,
    world_path_of,
)
from ...errors import UnsupportedParameter
from ..intake import (
    Context,
    Intake,
    Units,
    check_algorithm,
    check_timeout,
    disc_radius,
    resolve_map,
    settle,
)
from ..records import JobRecord
from ..spec import JobSpec, Outcome
from .base import JobKind, KindJob, RunContext, job_fields

__all__ = ["PLANS", "PlansJob", "PlansKind", "PlansRequest"]

MAX_PAIRS = 1000
"""Pairs one request may carry (a thousand robots replanning together)."""


class Pair(_Strict):
    start: Pose
    goal: Pose


class PlansRequest(_Strict):
    """Many plans on one map: the plan fields shared by every pair."""

    map: MapRef
    pairs: list[Pair] = Field(min_length=1, max_length=MAX_PAIRS, description=f"1 to {MAX_PAIRS} start/goal pairs.")
    algorithm: AlgorithmName = Field("exact", description="The planner for every pair (default `exact`: the optimum).")
    variant: str | None = Field(None, max_length=32)
    params: dict[str, Any] = Field(default_factory=dict)
    clearance: NonNegative = Field(0.0, description="Safety distance d >= 0, in `units`.")
    robot_radius: Positive | None = Field(
        None,
        description="A round robot of this radius, in `units` (DESIGN §1b), instead of the square `clearance` "
        "(give one): every distance and path is the disc's (`exact` only; one disc search per pair).",
    )
    units: UnitsName = Field("cells", description="`cells`, or `metres` in the map frame (a ROS map).")
    unknown: UnknownMode | None = None
    seed: int | None = Field(None, ge=0, le=SEED_MAX, strict=True)
    timeout_s: float | None = Field(
        None, gt=0, allow_inf_nan=False, strict=True, description="Deadline for the whole batch, seconds."
    )
    priority: Literal["interactive", "batch"] = "interactive"


class PairResult(BaseModel):
    """One pair's answer: the fields of a plan's result, or why it has no path."""

    planner_status: str
    path: list[tuple[float, float]] | None
    length: float | None
    feasible: bool
    proven_optimal: bool = False
    error: JobError | None = None
    world_path: list[tuple[float, float]] | None = None
    length_m: float | None = None
    poses: list[tuple[float, float, float]] | None = Field(None, description="As a plan's `poses` (cells, grid axes).")
    world_poses: list[tuple[float, float, float]] | None = Field(None, description="As a plan's `world_poses`.")
    nav_path: dict[str, Any] | None = Field(None, description="As a plan's `nav_path` (`nav_msgs/Path` JSON).")


class PlansJob(KindJob):
    """A batch of plans, from `queued` to a terminal state."""

    kind: Literal["plans"] = "plans"
    algorithm: str
    variant: str | None
    clearance: float
    robot_radius: float | None = Field(None, description="The round robot's radius in cells, when the request gave one.")
    pairs: int = Field(description="How many pairs the job plans.")
    results: list[PairResult] | None = Field(None, description="One per pair, in the request's order.")
    frame: MapFrame | None = None


EXAMPLES: dict[str, dict[str, Any]] = {
    "three-robots": {
        "summary": "Three robots on paper-env1, exact",
        "value": {
            "map": {"preset": "paper-env1"},
            "pairs": [
                {"start": [1, 1], "goal": [22, 30]},
                {"start": [2, 5], "goal": [20, 3]},
                {"start": [10, 10], "goal": [1, 28]},
            ],
        },
    },
}


class PlansKind(JobKind[PlansRequest]):
    name: ClassVar[str] = "plans"
    path: ClassVar[str] = "/plans"
    request_model: ClassVar[type[BaseModel]] = PlansRequest
    response_model: ClassVar[type[BaseModel]] = PlansJob
    summary: ClassVar[str] = "Plan many start/goal pairs on one map"
    description: ClassVar[str] = (
        f"Up to {MAX_PAIRS} pairs in one job, planned in order with the same algorithm and settings. "
        "Every pair is validated first (a bad pair refuses the request, `details.pair` says which). "
        "**200** with every pair's result, or **202** and a `Location` to poll. A pair with no path "
        "is answered with `planner_status` and `error`; the job still succeeds."
    )
    examples: ClassVar[dict[str, dict[str, Any]]] = EXAMPLES

    def validate(self, req: PlansRequest, ctx: Context) -> Intake:
        variant, params = check_algorithm(req.algorithm, req.variant, req.params)
        timeout = check_timeout(req.timeout_s, ctx.settings)
        found = resolve_map(req.map, req.unknown, ctx)
        units = Units(req.units, found.packed)
        clearance = units.length(req.clearance)
        radius = disc_radius(req.robot_radius, clearance, units, found.packed)
        if radius is not None and req.algorithm not in DISC_ALGORITHMS:
            raise UnsupportedParameter(
                f"robot_radius is planned by {', '.join(DISC_ALGORITHMS)}, not {req.algorithm}",
                details={"parameter": "robot_radius", "algorithm": req.algorithm},
            )
        disc = None if radius is None else ctx.catalog.geometry(found.packed, 0.0, found.grid, robot_radius=radius)
        cells: list[list[float]] = []
        yaws: list[list[float | None]] = []
        for i, pair in enumerate(req.pairs):
            yaws.append([units.yaw(p[2] if len(p) > 2 else None) for p in (pair.start, pair.goal)])
            try:
                start, goal = units.point(pair.start[:2], "start"), units.point(pair.goal[:2], "goal")
                if disc is not None:
                    _disc_free(disc, start, goal)
                    cells.append([*start, *goal])
                    continue
                problem = settle(
                    ctx.catalog, found.packed, found.grid, clearance, start, goal, units,
                    start_tolerance=0.0, goal_tolerance=0.0,
                )  # fmt: skip
            except PlanningError as exc:
                exc.details = {**exc.details, "pair": i}
                raise
            cells.append([*problem.start, *problem.goal])
        spec = JobSpec(
            job_id=str(uuid.uuid4()),
            kind=self.name,
            map_id=found.packed.id,
            seed=new_seed() if req.seed is None else req.seed,
            timeout_s=timeout,
            inputs={"algorithm": req.algorithm, "variant": variant, "params": params, "clearance": clearance, "pairs": cells,
                    **({} if radius is None else {"robot_radius": radius})},
        )
        if any(y is not None for pair in yaws for y in pair):  # grid-axes yaws, only when some pair gave one
            spec = spec.replace(inputs={**spec.inputs, "yaws": yaws})
        return Intake(spec, found.packed, found.preset, found.frame, {"units": req.units, **found.layers_request()})

    def public(self, rec: JobRecord) -> PlansJob:
        res = rec.result
        frame = rec.frame
        results = None
        if res is not None:
            yaws = (rec.inputs or {}).get("yaws") or []
            results = [_pair_result(r, frame, *(yaws[i] if i < len(yaws) else (None, None))) for i, r in enumerate(res.get("pairs", []))]
        return PlansJob(
            **job_fields(rec),
            algorithm=rec.algorithm or "",
            variant=rec.variant,
            clearance=rec.clearance or 0.0,
            robot_radius=(rec.inputs or {}).get("robot_radius"),
            pairs=len((rec.inputs or {}).get("pairs", [])),
            results=results,
        )

    def run(self, spec: JobSpec, ctx: RunContext) -> Outcome:
        """Every pair in order, on the worker's cached problem; the deadline is the batch's."""
        t0 = time.perf_counter()
        inputs = spec.inputs
        deadline = t0 + spec.timeout_s
        answers: list[dict[str, Any]] = []
        planning = 0.0
        for sx, sy, gx, gy in inputs["pairs"]:
            left = deadline - time.perf_counter()
            if left <= 0:
                message = f"the batch's deadline ({spec.timeout_s:g} s) passed after {len(answers)} pairs"
                return Outcome("failed", {"pairs": answers}, "deadline_exceeded", message, planning_s=planning)
            try:
                problem = ctx.problems.problem(spec.map_id, inputs["clearance"], (sx, sy), (gx, gy), inputs.get("robot_radius"))
                result = plan(
                    problem,
                    inputs["algorithm"],
                    variant=inputs["variant"],
                    params=inputs["params"],
                    seed=spec.seed,
                    termination=Termination(timeout_s=left, cancel=ctx.cancel),
                )
            except PlanningError as exc:
                answers.append({"status": exc.code, "path": None, "length": None, "feasible": False,
                                "error": exc.to_dict()})  # fmt: skip
                continue
            planning += result.elapsed_s
            data = result.to_dict()
            answers.append({k: data.get(k) for k in ("status", "path", "length", "feasible", "proven_optimal", "error")})
            if ctx.cancel is not None and ctx.cancel():
                return Outcome("cancelled", {"pairs": answers}, "cancelled", "cancelled", planning_s=planning)
        return Outcome("succeeded", {"pairs": answers}, planning_s=planning)


def _disc_free(disc: DiscGeometry, start: tuple[float, float], goal: tuple[float, float]) -> None:
    """A pair's points must be free for the disc (its distance to every blocked square >= r, DESIGN §1b)."""
    for point, name, error in ((start, "start", StartBlocked), (goal, "goal", GoalBlocked)):
        pt = np.array([point])
        if not (disc.in_bounds(pt)[0] and disc.points_free(pt)[0]):
            raise error(f"{name} {list(point)} (cells) is closer than the robot's radius {disc.radius:g} (cells) to a "
                        "blocked cell or to the map's edge")  # fmt: skip


def _pair_result(r: dict[str, Any], frame: dict[str, Any] | None, start_yaw: float | None, goal_yaw: float | None) -> PairResult:
    error = r.get("error")
    length = r.get("length")
    poses = poses_of(r.get("path"), start_yaw, goal_yaw)
    world_poses = world_poses_of(poses, frame)
    return PairResult(
        poses=poses,
        world_poses=world_poses,
        nav_path=nav_path_of(world_poses),
        planner_status=r["status"],
        path=r.get("path"),
        length=length,
        feasible=bool(r.get("feasible")),
        proven_optimal=bool(r.get("proven_optimal")),
        error=None if not error else JobError(code=error["code"], message=error.get("message", error["code"])),
        world_path=world_path_of(r.get("path"), frame),
        length_m=None if frame is None or length is None else length * frame["resolution"],
    )


PLANS = PlansKind()
