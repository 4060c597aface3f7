"""The search settings of Hybrid-A* as the service documents and checks them (``GET /algorithms``).

The vehicle itself (model, turning radius, Smac's penalties) is the request's ``kinematics``,
its outline ``robot_radius`` or ``footprint``; these are the knobs of the search only, with
:func:`planners.vehicles.plan_vehicle`'s defaults and bounds.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..params import bounded

__all__ = ["KINEMATICS_DEFAULTS", "HybridParams"]


@dataclass(frozen=True)
class HybridParams:
    headings: int = bounded(72, 8, 720, "Heading bins of the search lattice (Smac's angle_quantization_bins).")
    analytic_ratio: float = bounded(
        3.5, 0.01, 1000.0, "Try the closing curve every this many expansions per unit of heuristic (Smac's analytic_expansion_ratio)."
    )
    max_nodes: int = bounded(2_000_000, 1000, 20_000_000, "Search nodes before giving up (node_limit).")


KINEMATICS_DEFAULTS = {"reverse_penalty": 2.1, "change_penalty": 0.2, "non_straight_penalty": 1.25}
"""Smac Hybrid-A*'s defaults, which are plan_vehicle's."""
