"""A plan's cost layer (DESIGN §1c): the request's Nav2 parameters, in cells.

Nav2 gives ``inflation_radius`` in metres and ``cost_scaling_factor`` per metre; a job
stores both in cells (``exp(−k·(d − r))`` keeps its value when ``k`` is scaled by the
resolution and the distances divided by it), so workers never need the frame. The robot's
radius, which marks the inscribed cells, is the plan's clearance. Workers keep the layers
they built (:meth:`service.runner.problems.ProblemCache.costs`).
"""

from __future__ import annotations

from planners import InvalidParameter

from ..api.schemas import CostModel
from .intake import Units

__all__ = ["cost_inputs"]

NAV2_INFLATION_RADIUS_M = 0.55
NAV2_COST_SCALING_FACTOR = 10.0


def cost_inputs(model: CostModel, units: Units) -> dict[str, float]:
    """The layer's parameters in cells, Nav2's defaults filled in for a request in metres."""
    inflation, scaling = model.inflation_radius, model.cost_scaling_factor
    if units.metres:
        inflation = NAV2_INFLATION_RADIUS_M if inflation is None else inflation
        scaling = NAV2_COST_SCALING_FACTOR if scaling is None else scaling
    for name, value in (("inflation_radius", inflation), ("cost_scaling_factor", scaling)):
        if value is None:
            raise InvalidParameter(
                f"cost.{name} is required in cells (Nav2's defaults, 0.55 m and 10 per metre, apply with units metres)",
                details={"parameter": f"cost.{name}"},
            )
    assert inflation is not None and scaling is not None
    return {
        "inflation_radius": units.length(inflation),
        "cost_scaling_factor": float(scaling) * units.scale,
        "weight": float(model.weight),
    }
