"""The ``plan`` kind: one path from a start to a goal on one map, by one algorithm."""

from __future__ import annotations

import math
import time
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel

from planners import (
    GoalBlocked,
    GoalOutOfBounds,
    InvalidParameter,
    PlanningError,
    Problem,
    Result,
    StartBlocked,
    StartOutOfBounds,
    Status,
    Termination,
    new_seed,
    plan,
)
from planners.costs import path_clearance
from planners.disc import DiscGeometry
from planners.disc.tolerance import nearest_free_disc

from ...api.schemas import Job, PlanRequest, PresetMap, StoredMap
from ...errors import ApiError, ClosedEnvironment
from ..costs import cost_inputs, zone_inputs
from ..intake import (
    Context,
    Intake,
    ResolvedMap,
    Units,
    check_algorithm,
    check_timeout,
    disc_radius,
    layers_cutting,
    resolve_map,
    settle,
)
from ..records import JobRecord
from ..spec import JobSpec, Outcome
from .base import JobKind, RunContext
from .vehicle import HYBRID, refuse_vehicle_fields, run_hybrid, validate_hybrid

__all__ = ["PLAN", "PlanInputs", "PlanKind", "outcome_of"]


@dataclass(frozen=True)
class PlanInputs:
    """A plan's own inputs (cells), as its job row stores them."""

    start: tuple[float, float]
    goal: tuple[float, float]
    clearance: float
    algorithm: str
    variant: str | None
    params: dict[str, Any]
    start_yaw: float | None = None
    """Yaws in grid axes, when the request gave them (the result's first and last poses, §1d)."""
    goal_yaw: float | None = None
    cost: dict[str, Any] | None = None
    """The cost layer's parameters in cells (§1c) and its speed zones, when the request ranks paths by cost."""
    robot_radius: float | None = None
    """A round robot's radius in cells (§1b), instead of the clearance's square."""

    @classmethod
    def of(cls, inputs: Mapping[str, Any]) -> PlanInputs:
        start, goal = inputs["start"], inputs["goal"]
        return cls(
            (float(start[0]), float(start[1])),
            (float(goal[0]), float(goal[1])),
            float(inputs["clearance"]),
            inputs["algorithm"],
            inputs["variant"],
            dict(inputs["params"] or {}),
            inputs.get("start_yaw"),
            inputs.get("goal_yaw"),
            inputs.get("cost"),
            inputs.get("robot_radius"),
        )

    def as_inputs(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "start": self.start,
            "goal": self.goal,
            "clearance": self.clearance,
            "algorithm": self.algorithm,
            "variant": self.variant,
            "params": self.params,
        }
        for name in ("start_yaw", "goal_yaw", "cost", "robot_radius"):  # in the job's inputs JSON only when given
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        return out


EXAMPLES: dict[str, dict[str, Any]] = {
    "paper-env1": {
        "summary": "MPSO* on paper-env1 (the preset's own start and goal)",
        "value": {"map": {"preset": "paper-env1"}, "algorithm": "mpso", "seed": 1},
    },
    "paper-env2": {
        "summary": "MGA* on paper-env2, paper variant, 5 s deadline",
        "value": {"map": {"preset": "paper-env2"}, "algorithm": "mga", "variant": "paper", "timeout_s": 5, "seed": 1},
    },
    "paper-env1-closed": {
        "summary": "A closed environment: answers 422 closed_environment with the job id",
        "value": {"map": {"preset": "paper-env1-closed"}, "algorithm": "mpso"},
    },
    "paper-env2-closed": {
        "summary": "The second closed environment, with the exact planner",
        "value": {"map": {"preset": "paper-env2-closed"}, "algorithm": "exact"},
    },
    "inline": {
        "summary": "An inline grid with A* and a safety distance",
        "value": {
            "map": {"grid": [[0, 0, 0, 0], [0, 1, 1, 0], [0, 0, 0, 0]]},
            "start": [0, 0],
            "goal": [3, 2],
            "algorithm": "astar",
            "clearance": 0.1,
        },
    },
    "headings": {
        "summary": "Poses: a start and a goal yaw (radians); the result's poses face along the path and end at the goal yaw",
        "value": {"map": {"preset": "paper-env1"}, "start": [1, 1, 1.57], "goal": [22, 30, 0.0], "algorithm": "thetastar"},
    },
    "costs": {
        "summary": "Nav2's inflation costs on a stored ROS map in metres: the path keeps to the middle of the aisles",
        "value": {
            "map": {"id": "<id of a ROS map from POST /maps>"},
            "units": "metres",
            "start": [1.0, 2.0],
            "goal": [6.5, 4.0, 1.57],
            "algorithm": "thetastar",
            "clearance": 0.22,
            "cost": {"inflation_radius": 0.55, "cost_scaling_factor": 10, "weight": 2},
        },
    },
    "hybrid-forklift": {
        "summary": "Hybrid-A*: a vehicle with a 4-cell turning radius and a rectangular footprint, forward and reverse",
        "value": {
            "map": {"grid": [[0] * 30 for _ in range(20)]},
            "start": [3, 10, 0.0],
            "goal": [6, 10, 3.14159],
            "algorithm": "hybrid",
            "kinematics": {"model": "reeds_shepp", "min_turning_radius": 4, "reverse_penalty": 2.1},
            "footprint": [[1.6, 0.9], [-0.8, 0.9], [-0.8, -0.9], [1.6, -0.9]],
            "timeout_s": 5,
        },
    },
    "hybrid-metres": {
        "summary": "Hybrid-A* on a stored ROS map in metres (0.4 m radius, 0.15 m disc), goal yaw within 0.1 rad",
        "value": {
            "map": {"id": "<id of a ROS map from POST /maps>"},
            "units": "metres",
            "start": [1.0, 2.0, 0.0],
            "goal": [6.5, 4.0, 1.57],
            "yaw_tolerance": 0.1,
            "algorithm": "hybrid",
            "kinematics": {"model": "dubins", "min_turning_radius": 0.4},
            "robot_radius": 0.15,
        },
    },
    "stored": {
        "summary": "A map stored with POST /maps, by id",
        "value": {"map": {"id": "<id from POST /maps>"}, "start": [0, 0], "goal": [3, 2], "algorithm": "thetastar"},
    },
}


_VEHICLE_DEFAULTS: dict[str, Any] = {"kinematics": None, "robot_radius": None, "footprint": None, "yaw_tolerance": 0.0}


def outcome_of(result: Result) -> Outcome:
    """Job status from planner status: a path (solved or best-at-deadline) is success."""
    data = result.to_dict()
    error = data.pop("error")
    if result.status.has_path:
        return Outcome("succeeded", data, planning_s=result.elapsed_s)
    status = "cancelled" if result.status == Status.CANCELLED else "failed"
    return Outcome(status, data, error["code"], error["message"], planning_s=result.elapsed_s)


class PlanKind(JobKind[PlanRequest]):
    name: ClassVar[str] = "plan"
    path: ClassVar[str] = "/plan"
    request_model: ClassVar[type[BaseModel]] = PlanRequest
    response_model: ClassVar[type[BaseModel]] = Job
    summary: ClassVar[str] = "Plan a path"
    description: ClassVar[str] = (
        "Validates the request, stores the job as `queued` in the same transaction that accepts it, "
        "and hands it to the worker pool. Waits up to `wait` seconds: **200** with the finished job "
        "(`succeeded` with a path, or `failed`/`cancelled` with an error), or **202** with the job so far "
        "and a `Location` header to poll. A closed environment answers **422** `closed_environment` "
        "with the stored job's id. Bad input stores nothing."
    )
    examples: ClassVar[dict[str, dict[str, Any]]] = EXAMPLES
    pictures: ClassVar[Literal["path", "agents"] | None] = "path"

    def cheap(self, req: PlanRequest, ctx: Context) -> bool:
        """A preset whose problem is cached, or a stored map without layers whose problem is
        cached and whose ends are free, in cells, with no round robot or unknown cells to
        resolve: validation then only reads caches, so it runs on the loop (a hop to a thread
        costs more than it does)."""
        if req.units != "cells" or req.unknown is not None or req.algorithm == HYBRID or req.robot_radius is not None:
            return False
        if isinstance(req.map, PresetMap):
            entry = ctx.catalog.presets.get(req.map.preset)
            return entry is not None and ctx.catalog.has_problem(entry.packed.id, req.clearance)
        if isinstance(req.map, StoredMap) and not req.map.layers and req.start is not None and req.goal is not None:
            geo = ctx.catalog.prepared(req.map.id, req.clearance)
            if geo is None:
                return False
            # a blocked end's refusal searches for its nearest feasible point: a thread's work
            ends = np.array([req.start[:2], req.goal[:2]], dtype=float)
            return bool(geo.in_bounds(ends).all() and geo.points_free(ends).all())
        return False

    def validate(self, req: PlanRequest, ctx: Context) -> Intake:
        """Every check the planner would make; raises typed planner errors, ``NotFound`` or ``NoMapFrame``."""
        if req.algorithm == HYBRID:
            return validate_hybrid(req, ctx, self.name)
        refuse_vehicle_fields(req)
        variant, params = check_algorithm(req.algorithm, req.variant, req.params)
        timeout = check_timeout(req.timeout_s, ctx.settings)
        found = resolve_map(req.map, req.unknown, ctx, speed_zones=True)
        start = found.start if req.start is None else req.start
        goal = found.goal if req.goal is None else req.goal
        if start is None or goal is None:
            missing = "start" if start is None else "goal"
            raise InvalidParameter(f"{missing} is required unless the map is a preset", details={"parameter": missing})
        units = Units(req.units, found.packed)
        start_c, goal_c = units.point(start[:2], "start"), units.point(goal[:2], "goal")
        start_yaw = units.yaw(start[2] if len(start) > 2 else None)
        goal_yaw = units.yaw(goal[2] if len(goal) > 2 else None)
        radius = disc_radius(req.robot_radius, req.clearance, units, found.packed)
        if radius is None:
            problem = settle(
                ctx.catalog,
                found.packed,
                found.grid,
                units.length(req.clearance),
                start_c,
                goal_c,
                units,
                start_tolerance=units.length(req.start_tolerance),
                goal_tolerance=units.length(req.goal_tolerance),
            )
        else:
            problem = disc_problem(req, ctx, found, start_c, goal_c, radius, units)
        cost = None if req.cost is None else cost_inputs(req.cost, units)
        if found.layers is not None and found.layers.speed:
            cost = zone_inputs(cost, found.layers.speed, found.packed)
        inputs = PlanInputs(
            problem.start, problem.goal, problem.clearance, req.algorithm, variant, params, start_yaw, goal_yaw, cost, radius
        )
        as_inputs = inputs.as_inputs()
        cut = layers_cutting(ctx, found, problem)
        if cut:
            as_inputs["closed_by"] = cut  # the worker's closed_environment names them
        spec = JobSpec(
            job_id=str(uuid.uuid4()),
            kind=self.name,
            map_id=found.packed.id,
            seed=new_seed() if req.seed is None else req.seed,
            timeout_s=timeout,
            inputs=as_inputs,
        )
        request = {
            "units": req.units,
            "start": list(start),
            "goal": list(goal),
            "clearance": req.clearance,
            "goal_tolerance": req.goal_tolerance,
            "start_tolerance": req.start_tolerance,
            "unknown": req.unknown,
            "start_cells": list(start_c),
            "goal_cells": list(goal_c),
            **({} if req.cost is None else {"cost": req.cost.model_dump()}),
            **({} if req.robot_radius is None else {"robot_radius": req.robot_radius}),
        }
        layers = found.layers_echo()
        if layers is not None:
            request["layers"] = layers
        return Intake(spec, found.packed, found.preset, found.frame, request)

    def fingerprint(self, req: PlanRequest, intake: Intake) -> Any:
        """As every kind's, without the vehicle fields while they are unset: a retry sent across the
        upgrade that added them matches the key its first attempt stored."""
        out = super().fingerprint(req, intake)
        for name, unset in _VEHICLE_DEFAULTS.items():
            if out.get(name) == unset:
                out.pop(name)
        return out

    def public(self, rec: JobRecord) -> Job:
        return Job.from_row(rec.as_row())

    def refusal(self, rec: JobRecord, location: str) -> ApiError | None:
        if rec.error_code == "closed_environment":
            cut = (rec.inputs or {}).get("closed_by")
            return ClosedEnvironment(
                rec.error_message or "no feasible path exists",
                headers={"Location": location},
                job_id=rec.id,
                **({"details": {"layers": cut}} if cut else {}),
            )
        return None

    def run(self, spec: JobSpec, ctx: RunContext) -> Outcome:
        if spec.inputs.get("algorithm") == HYBRID:
            return run_hybrid(spec, ctx)
        t0 = time.perf_counter()
        try:
            inputs = PlanInputs.of(spec.inputs)
            problem = ctx.problems.problem(spec.map_id, inputs.clearance, inputs.start, inputs.goal, inputs.robot_radius)
            robot = inputs.clearance if inputs.robot_radius is None else inputs.robot_radius
            costs = None if inputs.cost is None else ctx.problems.costs(spec.map_id, robot, inputs.cost)
            result = plan(
                problem,
                inputs.algorithm,
                variant=inputs.variant,
                params=inputs.params,
                seed=spec.seed,
                termination=Termination(timeout_s=spec.timeout_s, cancel=ctx.cancel),
                costs=costs,
            )
        except PlanningError as exc:
            return Outcome.failure(exc.code, _named(exc, spec), planning_s=time.perf_counter() - t0)
        outcome = outcome_of(result)
        cut = spec.inputs.get("closed_by")
        if cut and outcome.error_code == "closed_environment":
            outcome.error_message = f"{outcome.error_message}; {_cut_by(cut)}"
        if result.path is not None and outcome.result is not None:
            clearance = path_clearance(result.path, problem.grid)
            outcome.result["min_clearance"] = clearance if math.isfinite(clearance) else None
        return outcome


def _cut_by(cut: list[dict[str, Any]]) -> str:
    names = ", ".join(f"{c['kind']} layer {c['id']}" + (f" ({c['name']!r})" if c.get("name") else "") for c in cut)
    return f"the map's layers cut every way: {names} (without {'it' if len(cut) == 1 else 'them'} a path exists)"


def _named(exc: PlanningError, spec: JobSpec) -> str:
    """The refusal's message, naming the layers that cut the way when they did."""
    cut = spec.inputs.get("closed_by")
    return f"{exc.message}; {_cut_by(cut)}" if cut and exc.code == "closed_environment" else exc.message


def disc_problem(
    req: PlanRequest, ctx: Context, found: ResolvedMap, start: tuple[float, float], goal: tuple[float, float],
    radius: float, units: Units,
) -> Problem:  # fmt: skip
    """A round robot's problem (DESIGN §1b), validated as the worker will build it (its geometry cached
    per map and radius). A start or goal the disc cannot stand at moves to the nearest point it can
    within its tolerance (exactly: :mod:`planners.disc.tolerance`), else it is refused with how far
    that point is."""
    catalog, packed, grid = ctx.catalog, found.packed, found.grid
    try:
        return catalog.problem(packed, 0.0, start, goal, grid, robot_radius=radius)
    except (StartBlocked, StartOutOfBounds, GoalBlocked, GoalOutOfBounds) as exc:
        tolerances = {"start": units.length(req.start_tolerance), "goal": units.length(req.goal_tolerance)}
        if not any(tolerances.values()):
            raise
        first = exc
    geo = catalog.geometry(packed, 0.0, grid, robot_radius=radius)
    moved = [_disc_settle(geo, name, point, tolerances[name], units, first) for name, point in (("start", start), ("goal", goal))]
    return catalog.problem(packed, 0.0, moved[0], moved[1], grid, robot_radius=radius)


def _disc_settle(
    geo: DiscGeometry, name: str, point: tuple[float, float], tolerance: float, units: Units, first: PlanningError
) -> tuple[float, float]:
    pt = np.array([point])
    if geo.in_bounds(pt)[0] and geo.points_free(pt)[0]:
        return point
    if tolerance > 0:
        near = nearest_free_disc(geo, point, max_distance=tolerance)
        if near is not None:
            return near.point
    reach = max(4 * tolerance, 16.0)
    near = nearest_free_disc(geo, point, max_distance=reach)
    cls = StartBlocked if name == "start" else GoalBlocked
    distance = None if near is None else units.shown(near.distance)
    where = (f"no point for the robot within {units.shown(reach):.6g} {units.name}" if near is None
             else f"the nearest point the robot fits is {distance:.6g} {units.name} away")  # fmt: skip
    raise cls(
        f"{name} {list(point)} (cells): the robot (radius {geo.radius:g} cells) does not fit there"
        + (f", nor within its {name}_tolerance {units.shown(tolerance):g} {units.name}" if tolerance > 0 else "")
        + f"; {where}",
        details={**first.details, "nearest_feasible_distance": distance,
                 "nearest_feasible_point": None if near is None else list(near.point), "units": units.name},
    )  # fmt: skip


PLAN = PlanKind()
