"""Typed planning errors, each carrying one stable code of ../shared/DESIGN.md §4.

The service turns these into RFC 9457 problem+json bodies whose ``code`` member is
``error.code``; the CLI prints the same code. Raise them *before* searching.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "GoalBlocked",
    "GoalOutOfBounds",
    "InvalidMap",
    "InvalidParameter",
    "MapTooLarge",
    "PlanningError",
    "RobotDoesNotFit",
    "StartBlocked",
    "StartOutOfBounds",
    "UnknownAlgorithm",
]


class PlanningError(Exception):
    """Base class: a refusal with a machine-readable ``code`` and a human ``message``."""

    code: str = "planning_error"

    def __init__(self, message: str, *, details: dict[str, Any] | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.details: dict[str, Any] = details or {}

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"code": self.code, "message": self.message}
        if self.details:
            out["details"] = self.details
        return out


class InvalidMap(PlanningError):
    code = "invalid_map"


class MapTooLarge(PlanningError):
    code = "map_too_large"


class StartOutOfBounds(PlanningError):
    code = "start_out_of_bounds"


class GoalOutOfBounds(PlanningError):
    code = "goal_out_of_bounds"


class StartBlocked(PlanningError):
    code = "start_blocked"


class GoalBlocked(PlanningError):
    code = "goal_blocked"


class InvalidParameter(PlanningError):
    code = "invalid_parameter"


class UnknownAlgorithm(InvalidParameter):
    """An algorithm or variant name that is not known (still ``invalid_parameter``)."""


class RobotDoesNotFit(InvalidParameter):
    """A ``robot_radius`` for which no point of the map is free (../shared/DESIGN.md §1b):
    the disc is wider than the map, or than every gap between its obstacles."""

    code = "robot_does_not_fit"
