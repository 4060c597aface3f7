"""The refusals of the MAPF package: one class, many stable codes.

A MAPF instance can be wrong in more ways than a single-agent problem (two agents
on one start, two on one goal, a goal in another component), so instead of one
class per code there is :class:`MapfInputError`, a :class:`~planners.errors.PlanningError`
whose ``code`` is chosen per instance from :data:`CODES`. Codes shared with the
single-agent planner (``start_blocked``, ...) are spelled the same, so the service
can map both to one problem type. ``details`` always names the agent (``agent``) and,
where there is one, the cell (``cell``, ``[x, y]``) and the other agent (``other``).
"""

from __future__ import annotations

from typing import Any

from ..errors import PlanningError

__all__ = ["CODES", "MapfInputError"]

CODES = frozenset(
    {
        "invalid_instance",  # shapes, types, empty agent lists
        "start_out_of_bounds",
        "goal_out_of_bounds",
        "start_blocked",
        "goal_blocked",
        "duplicate_start",  # two agents share a start cell
        "duplicate_goal",  # two agents share a goal cell
        "too_many_agents",  # more agents than free cells
        "goal_unreachable",  # start and goal in different 4-connected components: infeasible
    }
)


class MapfInputError(PlanningError):
    """A MAPF instance refused before any search; ``code`` is one of :data:`CODES`."""

    def __init__(self, code: str, message: str, details: dict[str, Any] | None = None) -> None:
        if code not in CODES:
            raise ValueError(f"unknown MAPF error code {code!r}")
        super().__init__(message, details=details)
        self.code = code
