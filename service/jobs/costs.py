"""A plan's cost layer (DESIGN §1c): the request's Nav2 parameters, in cells.

Nav2 gives ``inflation_radius`` in metres and ``cost_scaling_factor`` per metre; a job
stores both in cells (``exp(−k·(d − r))`` keeps its value when ``k`` is scaled by the
resolution and the distances divided by it), so workers never need the frame. The robot's
radius, which marks the inscribed cells, is the plan's clearance. Workers keep the layers
they built (:meth:`service.runner.problems.ProblemCache.costs`).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

from planners import InvalidParameter
from planners.support.lru import LRU

from ..api.schemas import CostModel
from ..maps.layers import Layer
from ..maps.packing import PackedMap
from ..maps.zones import encode_zones
from .intake import Units

__all__ = ["DEFAULT_WEIGHT", "cost_inputs", "zone_inputs"]

DEFAULT_WEIGHT = 2.0
"""A cost's weight when the request gives none but names speed zones (Smac's default)."""

NAV2_INFLATION_RADIUS_M = 0.55
NAV2_COST_SCALING_FACTOR = 10.0

_ENCODED: LRU[tuple[Any, ...], dict[str, Any]] = LRU(64)
"""Speed zones as they travel with a job, by layer set, weight and map size: a fleet's requests on
one layer set neither decode nor compress its zones again."""
_ENCODED_LOCK = threading.Lock()


def zone_inputs(cost: dict[str, Any] | None, zones: Sequence[Layer], packed: PackedMap) -> dict[str, Any]:
    """The plan's cost inputs with its speed zones and costmaps: without a ``cost`` model these alone
    (no inflation) at the default weight, else the model's layer and weight with them."""
    out: dict[str, Any] = {"weight": DEFAULT_WEIGHT} if cost is None else dict(cost)
    weight = float(out["weight"])
    costmaps = [z.id for z in zones if z.kind == "costmap"]
    if costmaps:  # by id: a worker gets a costmap's values once (the queue's map channel), not with every job
        out["costmaps"] = costmaps
    zones = [z for z in zones if z.kind != "costmap"]
    if not zones:
        return out
    key = (tuple(z.id for z in zones), weight, packed.width, packed.height)
    with _ENCODED_LOCK:
        encoded = _ENCODED.get(key)
    if encoded is None:  # layers never change once stored: the set's ids name its zones
        encoded = encode_zones([zc for z in zones for zc in z.zone_costs(weight, packed.width, packed.height)])
        with _ENCODED_LOCK:
            _ENCODED.put(key, encoded)
    out["zones"] = encoded
    return out


def cost_inputs(model: CostModel, units: Units) -> dict[str, Any]:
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
