"""``algorithm: hybrid`` in a plan: a vehicle with a turning radius and a footprint (issue 26, DESIGN §1d).

A hybrid plan is a ``plan`` job like any other (same route, queue, admission and backends):
this module is what differs. :func:`validate_hybrid` turns the request into cells (radius,
footprint and poses through the map's units; yaws to grid axes) and runs the library's own
pre-search checks (:func:`planners.vehicles.check_vehicle`), so bad input is refused before
anything is stored. :func:`run_hybrid` runs :func:`planners.vehicles.plan_vehicle` in the
worker; the library re-checks its path against §1d and withholds one that fails. The
vehicle is stored in the job's ``inputs`` JSON (``vehicle``), so no new column is needed.

The other algorithms refuse the vehicle's fields (:func:`refuse_vehicle_fields`) instead of
ignoring them: a robot that cannot turn on the spot must not get a path that assumes it can.
"""

from __future__ import annotations

import math
import time
import uuid
from collections.abc import Mapping
from typing import Any

from planners import InvalidParameter, PlanningError, UnknownAlgorithm, new_seed
from planners.costs import path_clearance
from planners.disc import DISC_ALGORITHMS
from planners.params import build_params
from planners.vehicles import check_vehicle, footprint_of, plan_vehicle
from planners.vehicles.params import HybridParams

from ...api.schemas import PlanRequest
from ...errors import InvalidFootprint, MissingStartYaw, UnsupportedParameter
from ..costs import cost_inputs
from ..intake import Context, Intake, Units, check_timeout, resolve_map
from ..spec import JobSpec, Outcome
from .base import RunContext

__all__ = ["HYBRID", "refuse_vehicle_fields", "run_hybrid", "validate_hybrid"]

HYBRID = "hybrid"
_PENALTIES = ("reverse_penalty", "change_penalty", "non_straight_penalty")


def refuse_vehicle_fields(req: PlanRequest) -> None:
    """``unsupported_parameter`` for a vehicle field on an algorithm other than ``hybrid``."""
    for name, given in (
        ("kinematics", req.kinematics is not None),
        ("robot_radius", req.robot_radius is not None and req.algorithm not in DISC_ALGORITHMS),
        ("footprint", req.footprint is not None),
        ("yaw_tolerance", req.yaw_tolerance > 0),
    ):
        if given:
            message = (
                f"robot_radius (a round robot) is planned by {', '.join(DISC_ALGORITHMS)} and hybrid, not by "
                f"{req.algorithm}: give clearance (a square robot) for it"
                if name == "robot_radius"
                else f"{name} is supported by algorithm hybrid only, not {req.algorithm}"
            )
            raise UnsupportedParameter(
                message,
                details={"parameter": name, "algorithm": req.algorithm},
            )


def _refuse_plan_fields(req: PlanRequest) -> None:
    """What hybrid does not take: its footprint replaces ``clearance``; no tolerance search, no variants."""
    if req.variant is not None:
        raise UnknownAlgorithm(f"algorithm hybrid has no variants, got {req.variant!r}")
    for name, value in (("clearance", req.clearance), ("start_tolerance", req.start_tolerance), ("goal_tolerance", req.goal_tolerance)):
        if value:
            raise UnsupportedParameter(
                f"{name} is not supported by algorithm hybrid (its robot_radius or footprint is the robot's size)",
                details={"parameter": name, "algorithm": HYBRID},
            )


def validate_hybrid(req: PlanRequest, ctx: Context, kind: str) -> Intake:
    """Every check :func:`plan_vehicle` would make, in cells; the job's spec and echo."""
    _refuse_plan_fields(req)
    if req.kinematics is None:
        raise InvalidParameter("algorithm hybrid needs kinematics: {model, min_turning_radius}", details={"parameter": "kinematics"})
    if (req.robot_radius is None) == (req.footprint is None):
        raise InvalidFootprint(
            "algorithm hybrid needs the vehicle's outline: exactly one of robot_radius (a disc) and footprint (a polygon)",
            details={"parameter": "footprint"},
        )
    built = build_params(HybridParams, req.params)
    params = {"headings": built.headings, "analytic_ratio": built.analytic_ratio, "max_nodes": built.max_nodes}
    timeout = check_timeout(req.timeout_s, ctx.settings)
    found = resolve_map(req.map, req.unknown, ctx)
    start = found.start if req.start is None else req.start
    goal = found.goal if req.goal is None else req.goal
    if start is None or goal is None:
        missing = "start" if start is None else "goal"
        raise InvalidParameter(f"{missing} is required unless the map is a preset", details={"parameter": missing})
    if len(start) < 3:
        raise MissingStartYaw(
            "algorithm hybrid needs the start's heading: start must be [x, y, yaw]", details={"parameter": "start"}
        )
    units = Units(req.units, found.packed)
    start_c, goal_c = units.point(start[:2], "start"), units.point(goal[:2], "goal")
    start_yaw, goal_yaw = units.yaw(start[2]), units.yaw(goal[2] if len(goal) > 2 else None)
    kin = req.kinematics
    vehicle: dict[str, Any] = {
        "model": kin.model,
        "min_turning_radius": units.length(kin.min_turning_radius),
        **{p: float(getattr(kin, p)) for p in _PENALTIES},
        "robot_radius": None if req.robot_radius is None else units.length(req.robot_radius),
        "footprint": None if req.footprint is None else [[units.length(x), units.length(y)] for x, y in req.footprint],
        "yaw_tolerance": float(req.yaw_tolerance),
    }
    if req.cost is not None:
        vehicle["cost"] = cost_inputs(req.cost, units)
    try:
        footprint_of(vehicle["robot_radius"], vehicle["footprint"])
    except InvalidParameter as exc:
        raise InvalidFootprint(exc.message, details={"parameter": "robot_radius" if req.footprint is None else "footprint"}) from None
    grid = ctx.catalog.geometry(found.packed, 0.0, found.grid).grid
    check_vehicle(grid, (*start_c, start_yaw), (*goal_c, goal_yaw), **_library_args(vehicle, params))
    spec = JobSpec(
        job_id=str(uuid.uuid4()),
        kind=kind,
        map_id=found.packed.id,
        seed=new_seed() if req.seed is None else req.seed,
        timeout_s=timeout,
        inputs={
            "start": start_c,
            "goal": goal_c,
            "clearance": 0.0,
            "algorithm": HYBRID,
            "variant": None,
            "params": params,
            "start_yaw": start_yaw,
            "goal_yaw": goal_yaw,
            "vehicle": vehicle,
        },
    )
    request = {
        "units": req.units,
        "start": list(start),
        "goal": list(goal),
        "clearance": 0.0,
        "unknown": req.unknown,
        "start_cells": list(start_c),
        "goal_cells": list(goal_c),
        "kinematics": kin.model_dump(),
        "robot_radius": req.robot_radius,
        "footprint": req.footprint,
        "yaw_tolerance": req.yaw_tolerance,
        **({} if req.cost is None else {"cost": req.cost.model_dump()}),
    }
    request.update(found.layers_request())
    return Intake(spec, found.packed, found.preset, found.frame, request)


def _library_args(vehicle: Mapping[str, Any], params: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "model": vehicle["model"],
        "min_turning_radius": vehicle["min_turning_radius"],
        "robot_radius": vehicle["robot_radius"],
        "footprint": vehicle["footprint"],
        "goal_yaw_tolerance": vehicle["yaw_tolerance"],
        **{p: vehicle[p] for p in _PENALTIES},
        "headings": int(params["headings"]),
        "analytic_ratio": float(params["analytic_ratio"]),
        "max_nodes": int(params["max_nodes"]),
    }


_STOPPED = {"deadline_exceeded": ("failed", "deadline_exceeded"), "cancelled": ("cancelled", "cancelled"),
            "node_limit": ("failed", "no_path_found")}  # fmt: skip


def run_hybrid(spec: JobSpec, ctx: RunContext) -> Outcome:
    """Plan in the worker; the outcome's result has the fields of a plan's (``path`` the poses' points)."""
    t0 = time.perf_counter()
    inputs = spec.inputs
    start = (*inputs["start"], inputs["start_yaw"])
    goal = (*inputs["goal"], inputs["goal_yaw"])
    vehicle = inputs["vehicle"]
    try:
        grid = ctx.problems.grid(spec.map_id)
        costs = None
        if vehicle.get("cost") is not None:  # the layer's inscribed radius: the disc's, or the polygon's
            fp = footprint_of(vehicle["robot_radius"], vehicle["footprint"])
            inscribed = fp.radius if fp.is_disc else fp.inscribed
            costs = ctx.problems.costs(spec.map_id, inscribed, vehicle["cost"])
        res = plan_vehicle(grid, start, goal, deadline_s=spec.timeout_s, cancel=ctx.cancel,
                           cost_factors=None if costs is None else costs.factors,
                           **_library_args(vehicle, inputs["params"]))  # fmt: skip
    except PlanningError as exc:
        return Outcome.failure(exc.code, exc.message, planning_s=time.perf_counter() - t0)
    data: dict[str, Any] = {
        "algorithm": HYBRID,
        "variant": None,
        "seed": spec.seed,
        "iterations": res.expansions,
        "evaluations": 0,
        "population_sizes": [],
        "best_length_history": [],
        "elapsed_s": res.elapsed_s,
        "proven_optimal": False,
    }
    if res.poses is not None and res.reverse is not None:
        poses = res.poses.tolist()
        data.update(
            status="solved", feasible=True, length=res.length, path=[p[:2] for p in poses], poses=poses,
            reverse=res.reverse.tolist(), search_cost=res.cost if math.isfinite(res.cost) else None, error=None,
        )  # fmt: skip
        clearance = path_clearance(res.poses[:, :2], grid)
        data["min_clearance"] = clearance if math.isfinite(clearance) else None
        if costs is not None:
            data["cost"] = costs.of(res.poses[:, :2])
        return Outcome("succeeded", data, planning_s=res.elapsed_s)
    if "withheld" in res.details:
        status, code = "failed", "infeasible_path"
    else:  # the lattice exhausted, or the goal out of the footprint's reach: no path
        status, code = _STOPPED.get(res.stopped or "", ("failed", "closed_environment"))
    message = res.message or code
    data.update(status=code, feasible=False, length=None, path=None, error={"code": code, "message": message})
    return Outcome(status, data, code, message, planning_s=res.elapsed_s)
