"""What a solver receives besides the problem and its parameters, and what it returns.

Solvers are stateless functions ``solve(problem, params, ctx) -> SolverOutput``. The
context owns the random generator (seeded by the caller, never global), the
termination test, and the statistics every result reports.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .termination import StopReason, Termination

__all__ = ["SearchContext", "SolverOutput"]


@dataclass
class SolverOutput:
    """A solver's answer: its best path (or None) and, if it was stopped, why."""

    path: NDArray[np.float64] | None
    stopped: str | None = None
    """A :class:`StopReason` value if a termination condition ended the search."""
    message: str | None = None
    proven_optimal: bool = False
    """True only when the solver proved ``path`` is a shortest feasible path (../shared/DESIGN.md §1)."""
    optimum: float | None = None
    """The proven optimum's length when the path only approximates it (``exact`` for a round robot, §1b)."""
    arcs: list[tuple[float, float, float, float, float]] | None = None
    """The optimum's arcs ``(centre x, centre y, radius, start angle, signed sweep)`` (with ``optimum``)."""
    unreachable: bool = False
    """No path, and the solver proved that none exists (a complete search ran to its end)."""


@dataclass
class SearchContext:
    """Random generator, termination and statistics for one planning call."""

    seed: int | np.random.Generator
    """The call's seed, or a generator to share (a sub-search of a planner); :attr:`rng` is made from it."""
    variant: str | None
    termination: Termination = field(default_factory=Termination)
    started: float = field(default_factory=time.perf_counter)
    iterations: int = 0
    evaluations: int = 0
    population_sizes: list[int] = field(default_factory=list)
    best_length_history: list[float | None] = field(default_factory=list)
    factors: NDArray[np.float64] | None = None
    """Per-cell cost factors ``[y, x]`` (../shared/DESIGN.md §1c) when the caller gave a
    cost layer: solvers that can minimise the cost do (``astar``); the others ignore it."""

    def __post_init__(self) -> None:
        self.deadline = self.termination.deadline_from(self.started)
        self._rng = self.seed if isinstance(self.seed, np.random.Generator) else None

    @property
    def rng(self) -> np.random.Generator:
        """The call's random generator, made on first use: a deterministic planner (``exact``,
        ``astar``) never pays for one (12 µs, a twentieth of an exact query on a small map)."""
        if self._rng is None:
            self._rng = np.random.default_rng(self.seed)
        return self._rng

    def stop_reason(self) -> str | None:
        """Deadline, cancel or iteration cap, whichever applies now (None: go on)."""
        if time.perf_counter() >= self.deadline:
            return StopReason.DEADLINE
        cancel = self.termination.cancel
        if cancel is not None and cancel():
            return StopReason.CANCELLED
        cap = self.termination.max_iterations
        if cap is not None and self.iterations >= cap:
            return StopReason.ITERATIONS
        return None

    def time_left(self) -> float:
        return self.deadline - time.perf_counter()

    def count(self, evaluations: int) -> None:
        """Add path or segment evaluations to the tally."""
        self.evaluations += int(evaluations)

    def end_iteration(self, best_length: float | None, population: int | None = None) -> None:
        """Record one iteration: best feasible length so far and the population size."""
        self.iterations += 1
        self.best_length_history.append(None if best_length is None or not math.isfinite(best_length) else float(best_length))
        if population is not None:
            self.population_sizes.append(int(population))
