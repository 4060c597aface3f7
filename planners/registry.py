"""The algorithms by name. Each module exposes ``Params``, ``solve``, ``VARIANTS``.

``VARIANTS`` is ``("enhanced", "paper")`` for the paper's algorithms (first is the
default) and ``(None,)`` for the baselines, which have no variants.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any

from .errors import UnknownAlgorithm

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

__all__ = ["ALGORITHMS", "CAPABILITIES", "MODULES", "AlgorithmSpec", "Capabilities", "get_algorithm"]

MODULES: dict[str, str] = {
    "mga": "planners.metaheuristics.mga",
    "mpso": "planners.metaheuristics.mpso",
    "astar": "planners.grid.astar",
    "thetastar": "planners.grid.thetastar",
    "exact": "planners.anyangle.exact",
}
"""Where each algorithm lives; imported on first use, so naming one loads only its own kernels."""

ALGORITHMS: tuple[str, ...] = tuple(MODULES)


@dataclass(frozen=True)
class Capabilities:
    """What a planner promises (OMPL's ``PlannerSpecs``), so callers need not know its code."""

    anytime: bool
    """At a deadline it returns the best feasible path found so far (status ``deadline_reached``)."""
    optimal: bool
    """A normal end returns a shortest feasible path of ../shared/DESIGN.md §1 (``Result.proven_optimal``)."""
    proves_infeasibility: bool
    """Without the pre-check it can still tell that no path exists (not merely give up)."""


CAPABILITIES: dict[str, Capabilities] = {
    "mga": Capabilities(anytime=True, optimal=False, proves_infeasibility=False),
    "mpso": Capabilities(anytime=True, optimal=False, proves_infeasibility=False),
    # optimal on the 8-connected graph only; an empty graph does not prove that no path exists
    # (with a clearance a passage may hold no cell centre)
    "astar": Capabilities(anytime=False, optimal=False, proves_infeasibility=False),
    "thetastar": Capabilities(anytime=False, optimal=False, proves_infeasibility=False),
    # free-space components decide reachability; at a deadline it returns its feasible bound path
    "exact": Capabilities(anytime=True, optimal=True, proves_infeasibility=True),
}


@dataclass(frozen=True)
class AlgorithmSpec:
    name: str
    module: ModuleType

    @property
    def capabilities(self) -> Capabilities:
        return CAPABILITIES[self.name]

    @property
    def params(self) -> type[DataclassInstance]:
        return self.module.Params

    @property
    def solve(self) -> Callable[..., Any]:
        return self.module.solve

    @property
    def variants(self) -> tuple[str | None, ...]:
        return tuple(self.module.VARIANTS)

    @property
    def default_variant(self) -> str | None:
        return self.variants[0]

    def check_variant(self, variant: str | None) -> str | None:
        """The variant to run: the default when None, else a known one or ``invalid_parameter``."""
        if variant is None:
            return self.default_variant
        if variant not in self.variants:
            if self.variants == (None,):
                # Baselines have one behaviour; naming a variant is harmless only if it is the default name.
                raise UnknownAlgorithm(f"algorithm {self.name} has no variants, got {variant!r}")
            raise UnknownAlgorithm(f"unknown variant {variant!r} for {self.name}; known: {', '.join(v for v in self.variants if v)}")
        return variant


def get_algorithm(name: str) -> AlgorithmSpec:
    """The spec of a known algorithm, or ``invalid_parameter``."""
    if name not in ALGORITHMS:
        raise UnknownAlgorithm(f"unknown algorithm {name!r}; known: {', '.join(ALGORITHMS)}")
    return AlgorithmSpec(name, importlib.import_module(MODULES[name]))
