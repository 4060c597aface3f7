"""From a :class:`PlanRequest` to a validated :class:`JobSpec`, before anything is stored.

Every check the planner would make (map, points, clearance, algorithm, variant,
parameters, seed, timeout) runs here, so bad input is refused with its code and no job
row is ever written for it.
"""

from __future__ import annotations

import dataclasses
import uuid
from dataclasses import dataclass
from typing import Any

from planners import InvalidParameter, UnknownAlgorithm, get_algorithm, new_seed
from planners.params import build_params

from .catalog import Catalog
from .jobspec import JobSpec
from .mapformats import axes_of, decode
from .maps import PackedMap
from .schemas import FormatMap, InlineMap, PlanRequest, PresetMap, StoredMap
from .settings import Settings

__all__ = ["Intake", "is_cheap", "take_in"]


@dataclass(frozen=True)
class Intake:
    spec: JobSpec
    packed: PackedMap
    preset: str | None
    frame: dict[str, Any] | None = None
    """``{"resolution", "origin", "axes"}`` for a map sent in a ROS format, else None."""


def is_cheap(req: PlanRequest, catalog: Catalog) -> bool:
    """True when validation only touches caches (run it on the loop, skip the thread hop)."""
    if isinstance(req.map, PresetMap):
        entry = catalog.presets.get(req.map.preset)
        return entry is not None and catalog.has_problem(entry.packed.id, req.clearance)
    return False


def take_in(req: PlanRequest, settings: Settings, catalog: Catalog) -> Intake:
    """Validate ``req`` completely; raises typed planner errors or ``NotFound``."""
    try:
        spec = get_algorithm(req.algorithm)
        params_cls = spec.params
    except (ImportError, SyntaxError):
        raise UnknownAlgorithm(f"algorithm {req.algorithm!r} is not available in this installation") from None
    variant = spec.check_variant(req.variant)
    built = build_params(params_cls, req.params)
    params = {f.name: getattr(built, f.name) for f in dataclasses.fields(built)}  # effective values, defaults included
    timeout = settings.default_timeout_s if req.timeout_s is None else req.timeout_s
    if timeout > settings.max_timeout_s:
        raise InvalidParameter(
            f"timeout_s must be at most {settings.max_timeout_s}, got {timeout}",
            details={"parameter": "timeout_s"},
        )

    preset: str | None = None
    frame: dict[str, Any] | None = None
    grid = None
    start, goal = req.start, req.goal
    if isinstance(req.map, PresetMap):
        entry = catalog.preset(req.map.preset)
        preset, packed = req.map.preset, entry.packed
        start = entry.preset.start if start is None else start
        goal = entry.preset.goal if goal is None else goal
    elif isinstance(req.map, StoredMap):
        packed = catalog.stored(req.map.id)
    elif isinstance(req.map, FormatMap):
        data = decode(req.map, settings.max_cells)
        packed, grid = catalog.inline(data.grid)
        if data.has_frame:
            frame = {"resolution": data.resolution, "origin": list(data.origin or ()), "axes": axes_of(data)}
    else:
        assert isinstance(req.map, InlineMap)
        packed, grid = catalog.inline(req.map.grid)
    if start is None or goal is None:
        missing = "start" if start is None else "goal"
        raise InvalidParameter(
            f"{missing} is required unless the map is a preset",
            details={"parameter": missing},
        )
    problem = catalog.problem(packed, req.clearance, start, goal, grid)

    job = JobSpec(
        job_id=str(uuid.uuid4()),
        map_id=packed.id,
        start=problem.start,
        goal=problem.goal,
        clearance=problem.clearance,
        algorithm=req.algorithm,
        variant=variant,
        params=params,
        seed=new_seed() if req.seed is None else req.seed,
        timeout_s=float(timeout),
    )
    return Intake(job, packed, preset, frame)
