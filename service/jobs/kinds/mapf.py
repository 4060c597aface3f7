"""The ``mapf`` kind: paths for many robots on one grid that never collide (§5 of the design contract).

The agents are start/goal cells (or points in metres on a map with a frame, each taken to the
cell holding it), or the first ``agents`` lines of a MovingAI ``.scen`` text sent as ``scen``.
The instance is checked before anything is stored (agents sharing a start or a goal, a point
on a blocked cell or outside the map, more agents than free cells, a goal its start cannot
reach: each a 422 with its code). A worker solves it with :func:`planners.mapf.solve`
(``lacam``: LaCAM* with PIBT, anytime; ``cbs``: optimal), which validates every solution
before returning it. No solution in time is ``deadline_exceeded``; a proof that none exists is
a ``closed_environment``.
"""

from __future__ import annotations

import time
import uuid
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, Field

from planners import new_seed
from planners.errors import InvalidParameter
from planners.formats.movingai import parse_scen
from planners.mapf import Instance, solve

from ...api.schemas import (
    SEED_MAX,
    MapFrame,
    MapRef,
    Point,
    UnitsName,
    UnknownMode,
    _Strict,
    world_path_of,
)
from ...errors import ApiError, ClosedEnvironment
from ..intake import Context, Intake, Units, check_timeout, points_in_cells, resolve_map
from ..records import JobRecord
from ..spec import JobSpec, Outcome
from .base import JobKind, KindJob, RunContext, job_fields

__all__ = ["MAPF", "MapfJob", "MapfKind", "MapfRequest"]

MAX_AGENTS = 2000
"""Agents one request may hold."""


class Agent(_Strict):
    start: Point
    goal: Point


class MapfRequest(_Strict):
    """Many agents on one map, planned together so that no two collide."""

    map: MapRef
    agents: list[Agent] | int = Field(
        description=f"Start/goal pairs (1 to {MAX_AGENTS}), or with `scen` how many of its first lines to take."
    )
    scen: str | None = Field(None, max_length=2_000_000, description="A MovingAI `.scen` text (with `agents: N`).")
    solver: Literal["lacam", "cbs"] = Field("lacam", description="`lacam` (LaCAM*, fast, anytime) or `cbs` (optimal sum of costs).")
    anytime_s: float = Field(0.0, ge=0, allow_inf_nan=False, description="`lacam`: seconds to keep improving after the first solution.")
    speed: float | None = Field(None, gt=0, allow_inf_nan=False, description="m/s on a map with a frame: a step takes resolution / speed.")
    units: UnitsName = Field("cells", description="`cells`, or `metres` in the map frame (each point taken to its cell).")
    unknown: UnknownMode | None = None
    seed: int | None = Field(None, ge=0, le=SEED_MAX, strict=True)
    timeout_s: float | None = Field(None, gt=0, allow_inf_nan=False, strict=True, description="Deadline of the whole solve.")
    priority: Literal["interactive", "batch"] = "interactive"


class MapfResult(BaseModel):
    paths: list[list[tuple[int, int]]] = Field(description="`paths[i][t]`: agent i's cell at step t, until it rests at its goal.")
    world_paths: list[list[tuple[float, float]]] | None = Field(None, description="The same in metres (a map with a frame).")
    step_s: float | None = Field(None, description="Seconds a step takes (resolution / speed), with `speed` on a map with a frame.")
    sum_of_costs: int
    makespan: int
    sum_of_costs_lower_bound: int
    makespan_lower_bound: int
    proven_optimal: bool
    stats: dict[str, Any] = Field(description="The solver's own statistics.")


class MapfJob(KindJob):
    """A multi-agent plan, from `queued` to a terminal state."""

    kind: Literal["mapf"] = "mapf"
    solver: str
    agents: int
    result: MapfResult | None = None
    frame: MapFrame | None = None


EXAMPLES: dict[str, dict[str, Any]] = {
    "two-robots-swap": {
        "summary": "Two robots swap ends of a corridor on paper-env1",
        "value": {"map": {"preset": "paper-env1"}, "agents": [{"start": [1, 1], "goal": [10, 10]}, {"start": [10, 10], "goal": [1, 1]}]},
    },
}


class MapfKind(JobKind[MapfRequest]):
    name: ClassVar[str] = "mapf"
    path: ClassVar[str] = "/mapf"
    request_model: ClassVar[type[BaseModel]] = MapfRequest
    response_model: ClassVar[type[BaseModel]] = MapfJob
    summary: ClassVar[str] = "Collision-free paths for many robots (multi-agent path finding)"
    description: ClassVar[str] = (
        "Discrete time, 4-connected moves or waits, no two agents in one cell or swapping cells (design contract §5). "
        "Agents as start/goal pairs or the first `agents` lines of a MovingAI `.scen` text. `lacam` scales to thousands "
        "of agents and improves while `anytime_s` lasts; `cbs` proves the optimal sum of costs on small instances. "
        "Every solution is validated before it is answered."
    )
    examples: ClassVar[dict[str, dict[str, Any]]] = EXAMPLES
    pictures: ClassVar[Literal["path", "agents"] | None] = "agents"
    """``image.svg`` draws every agent's path (``service.api.routes.pictures``)."""

    def validate(self, req: MapfRequest, ctx: Context) -> Intake:
        timeout = check_timeout(req.timeout_s, ctx.settings)
        if req.anytime_s > timeout:
            raise InvalidParameter(f"anytime_s {req.anytime_s:g} is longer than the deadline {timeout:g} s")
        found = resolve_map(req.map, req.unknown, ctx)
        units = Units(req.units, found.packed)
        w, h = found.packed.width, found.packed.height
        starts, goals = _agents(req, units, w, h)
        grid = ctx.catalog.geometry(found.packed, 0.0, found.grid).grid  # cached: not unpacked per request
        Instance.create(grid, starts, goals)  # every check of the model, before anything is stored
        if req.speed is not None and found.frame is None:
            raise InvalidParameter("speed needs a map with a world frame (steps in seconds are resolution / speed)")
        spec = JobSpec(
            job_id=str(uuid.uuid4()),
            kind=self.name,
            map_id=found.packed.id,
            seed=new_seed() if req.seed is None else req.seed,
            timeout_s=timeout,
            inputs={"solver": req.solver, "starts": starts, "goals": goals, "anytime_s": req.anytime_s, "speed": req.speed},
        )
        return Intake(spec, found.packed, found.preset, found.frame, {"units": req.units, **found.layers_request()})

    def public(self, rec: JobRecord) -> MapfJob:
        inputs = rec.inputs or {}
        res = rec.result
        frame = rec.frame
        result = None
        if res is not None and res.get("paths") is not None:
            paths = res["paths"]
            speed = inputs.get("speed")
            result = MapfResult(
                paths=paths,
                world_paths=None if frame is None else [world_path_of(p, frame) or [] for p in paths],
                step_s=None if frame is None or not speed else float(frame["resolution"]) / float(speed),
                sum_of_costs=res["sum_of_costs"],
                makespan=res["makespan"],
                sum_of_costs_lower_bound=res["sum_of_costs_lower_bound"],
                makespan_lower_bound=res["makespan_lower_bound"],
                proven_optimal=res["proven_optimal"],
                stats=res.get("stats") or {},
            )
        return MapfJob(
            **job_fields(rec),
            solver=str(inputs.get("solver", "lacam")),
            agents=len(inputs.get("starts") or []),
            result=result,
        )

    def refusal(self, rec: JobRecord, location: str) -> ApiError | None:
        """A proof that no solution exists is a closed environment, as a plan's is."""
        if rec.error_code == "closed_environment":
            return ClosedEnvironment(rec.error_message or "no solution exists", headers={"Location": location}, job_id=rec.id)
        return None

    def run(self, spec: JobSpec, ctx: RunContext) -> Outcome:
        """Solve on the worker's cached grid within the job's deadline."""
        t0 = time.perf_counter()
        inputs = spec.inputs
        grid = np.asarray(ctx.problems.grid(spec.map_id), dtype=bool)
        instance = Instance.create(grid, inputs["starts"], inputs["goals"])
        res = solve(instance, inputs["solver"], deadline_s=spec.timeout_s, anytime_s=float(inputs["anytime_s"]), seed=spec.seed % 2**63)
        elapsed = time.perf_counter() - t0
        if res.paths is None:
            if res.stopped == "infeasible":
                return Outcome.failure("closed_environment", "the solver proved that no solution exists", elapsed)
            if res.stopped == "invalid_solution":
                return Outcome.failure("internal_error", "the solver's solution failed validation and was withheld", elapsed)
            return Outcome.failure("deadline_exceeded", f"no solution within the deadline ({spec.timeout_s:g} s)", elapsed)
        assert res.sum_of_costs is not None and res.makespan is not None  # a solution has its costs
        result = {
            "paths": [p.tolist() for p in res.paths],
            "sum_of_costs": int(res.sum_of_costs),
            "makespan": int(res.makespan),
            "sum_of_costs_lower_bound": int(res.sum_of_costs_lower_bound),
            "makespan_lower_bound": int(res.makespan_lower_bound),
            "proven_optimal": bool(res.proven_optimal),
            "stats": _json_safe(res.stats),
        }
        return Outcome("succeeded", result, planning_s=elapsed)


def _agents(req: MapfRequest, units: Units, w: int, h: int) -> tuple[list[list[int]], list[list[int]]]:
    """Starts and goals as integer cells, from the pairs or the ``.scen`` lines."""
    if isinstance(req.agents, int):
        if req.scen is None:
            raise InvalidParameter("agents as a number needs scen (a MovingAI .scen text) to take them from")
        lines = parse_scen(req.scen)
        if not 1 <= req.agents <= min(len(lines), MAX_AGENTS):
            raise InvalidParameter(f"agents must be 1 to {min(len(lines), MAX_AGENTS)} (the scen has {len(lines)} lines)")
        picked = lines[: req.agents]
        return [[int(ln.start[0]), int(ln.start[1])] for ln in picked], [[int(ln.goal[0]), int(ln.goal[1])] for ln in picked]
    if req.scen is not None:
        raise InvalidParameter("give agents as pairs, or scen with agents as a number, not both")
    if not 1 <= len(req.agents) <= MAX_AGENTS:
        raise InvalidParameter(f"agents must hold 1 to {MAX_AGENTS} start/goal pairs")
    starts = points_in_cells(units, [a.start for a in req.agents], "starts", w, h)
    goals = points_in_cells(units, [a.goal for a in req.agents], "goals", w, h)
    if not units.metres:
        for name, pts in (("starts", starts), ("goals", goals)):
            if any(x != round(x) or y != round(y) for x, y in pts):
                raise InvalidParameter(f"MAPF agents stand on cells: {name} must be integer cells (or send units: metres)")
    return [[round(x), round(y)] for x, y in starts], [[round(x), round(y)] for x, y in goals]


def _json_safe(value: Any) -> Any:
    """Solver statistics as JSON (numpy scalars and arrays to plain numbers and lists)."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


MAPF = MapfKind()
