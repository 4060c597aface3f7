"""The algorithms by name. Each module exposes ``Params``, ``solve``, ``VARIANTS``.

``VARIANTS`` is ``("enhanced", "paper")`` for the paper's algorithms (first is the
default) and ``(None,)`` for the baselines, which have no variants.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Callable

from .errors import UnknownAlgorithm

__all__ = ["ALGORITHMS", "AlgorithmSpec", "get_algorithm"]

ALGORITHMS: tuple[str, ...] = ("mga", "mpso", "astar", "thetastar", "exact")


@dataclass(frozen=True)
class AlgorithmSpec:
    name: str
    module: ModuleType

    @property
    def params(self) -> type:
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
    return AlgorithmSpec(name, importlib.import_module(f"planners.{name}"))
