"""How a search ended (a status, OMPL's PlannerStatus) and what it produced."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Result", "Status"]


class Status(str, Enum):
    """Outcome of one planning call. Values double as ../shared/DESIGN.md §4 codes on failure."""

    SOLVED = "solved"
    """A feasible path; the search ran to its own end (or its iteration limit)."""
    DEADLINE_REACHED = "deadline_reached"
    """Anytime planners: the deadline came; the path is the best feasible one so far."""
    CLOSED_ENVIRONMENT = "closed_environment"
    """No feasible path exists (proved by the connectivity pre-check)."""
    NO_PATH_FOUND = "no_path_found"
    """The planner gave up without a path, and without proof that none exists."""
    DEADLINE_EXCEEDED = "deadline_exceeded"
    """The deadline came before any feasible path was found."""
    CANCELLED = "cancelled"
    """The cancel check asked to stop."""
    INFEASIBLE_PATH = "infeasible_path"
    """The planner produced a path the geometry re-check rejected (a bug; path withheld)."""

    @property
    def has_path(self) -> bool:
        return self in (Status.SOLVED, Status.DEADLINE_REACHED)


_MESSAGES = {
    Status.CLOSED_ENVIRONMENT: "the goal cannot be reached from the start: no feasible path exists",
    Status.NO_PATH_FOUND: "the planner stopped without finding a feasible path",
    Status.DEADLINE_EXCEEDED: "the deadline passed before a feasible path was found",
    Status.CANCELLED: "planning was cancelled",
    Status.INFEASIBLE_PATH: "the planner's path failed the feasibility re-check and was withheld",
}


@dataclass
class Result:
    """Everything one planning call produced; ``feasible`` comes from the geometry re-check."""

    status: Status
    algorithm: str
    variant: str | None
    seed: int
    path: NDArray[np.float64] | None = None
    length: float | None = None
    feasible: bool = False
    iterations: int = 0
    evaluations: int = 0
    population_sizes: list[int] = field(default_factory=list)
    best_length_history: list[float | None] = field(default_factory=list)
    elapsed_s: float = 0.0
    message: str | None = None
    proven_optimal: bool = False
    """The path is proven to be a shortest feasible path (../shared/DESIGN.md §1), not just a good one."""
    cost: float | None = None
    """The path's cost under the cost layer the call was given (§1c); None without one."""
    optimum: float | None = None
    """``exact`` for a round robot (§1b): the length of the true shortest path (segments and
    arcs), which ``path`` (a feasible polyline around the arcs) approximates from above."""
    arcs: list[tuple[float, float, float, float, float]] | None = None
    """With ``optimum``: its arcs, ``(centre x, centre y, radius, start angle, signed sweep)``
    in cells and radians (angles from +x toward +y)."""

    @property
    def ok(self) -> bool:
        return self.status.has_path

    @property
    def error(self) -> dict[str, str] | None:
        """``{"code", "message"}`` when there is no path, else None."""
        if self.status.has_path:
            return None
        return {"code": self.status.value, "message": self.message or _MESSAGES.get(self.status, self.status.value)}

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form (lists and floats only; NaN and inf become None)."""

        def num(v: float | None) -> float | None:
            return None if v is None or not math.isfinite(v) else float(v)

        return {
            "status": self.status.value,
            "algorithm": self.algorithm,
            "variant": self.variant,
            "seed": self.seed,
            "feasible": self.feasible,
            "proven_optimal": self.proven_optimal,
            "length": num(self.length),
            "path": None if self.path is None else [[float(x), float(y)] for x, y in self.path],
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "population_sizes": list(self.population_sizes),
            "best_length_history": [num(v) for v in self.best_length_history],
            "elapsed_s": self.elapsed_s,
            "error": self.error,
        } | ({} if self.cost is None else {"cost": num(self.cost)}) | (
            {} if self.optimum is None else {"optimum": num(self.optimum), "arcs": [list(a) for a in self.arcs or []]}
        )
