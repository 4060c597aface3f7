"""Termination conditions that compose (OMPL's PlannerTerminationCondition, simplified).

A planner never sees a wall clock directly: it asks its :class:`SearchContext` whether
to stop, so a deadline, an iteration cap and a cancel flag all work the same way for
every algorithm.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from .errors import InvalidParameter

__all__ = ["StopReason", "Termination"]

_N = TypeVar("_N", int, float)


class StopReason:
    """Why a search was told to stop (plain strings, so they serialise as they are)."""

    DEADLINE = "deadline"
    CANCELLED = "cancelled"
    ITERATIONS = "iterations"


@dataclass(frozen=True)
class Termination:
    """When to stop, whatever the algorithm.

    Attributes
    ----------
    timeout_s : wall-clock budget in seconds from the start of planning, or None.
    max_iterations : cap on the planner's iterations (generations, swarm steps), or None.
    cancel : a callable polled between iterations; True means stop now.
    """

    timeout_s: float | None = None
    max_iterations: int | None = None
    cancel: Callable[[], bool] | None = None

    def __post_init__(self) -> None:
        if self.timeout_s is not None and (not math.isfinite(self.timeout_s) or self.timeout_s <= 0):
            raise InvalidParameter(f"timeout_s must be a finite number > 0, got {self.timeout_s!r}")
        if self.max_iterations is not None and self.max_iterations < 1:
            raise InvalidParameter(f"max_iterations must be >= 1, got {self.max_iterations!r}")

    def __or__(self, other: Termination) -> Termination:
        """Stop when either condition says so (OMPL's ``plannerOrTerminationCondition``)."""
        if not isinstance(other, Termination):
            return NotImplemented

        def first(a: _N | None, b: _N | None) -> _N | None:
            return b if a is None else a if b is None else min(a, b)

        ca, cb = self.cancel, other.cancel
        cancel = ca if cb is None else cb if ca is None else (lambda: bool(ca()) or bool(cb()))
        return Termination(first(self.timeout_s, other.timeout_s), first(self.max_iterations, other.max_iterations), cancel)

    def deadline_from(self, start: float | None = None) -> float:
        """Absolute ``time.perf_counter()`` deadline (``inf`` when there is none)."""
        if self.timeout_s is None:
            return math.inf
        return (time.perf_counter() if start is None else start) + self.timeout_s
