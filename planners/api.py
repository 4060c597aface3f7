"""``plan()``: the one entry point, the same for every algorithm.

It validates parameters, seeds the generator, runs the closed-environment pre-check,
calls the solver, and re-checks the solver's path with the geometry code: the result's
``feasible`` is never the planner's own claim, and an infeasible path is withheld.
"""

from __future__ import annotations

import secrets
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from .context import SearchContext
from .costs import Costs
from .disc import solver as disc_solver
from .errors import InvalidParameter
from .geometry import TOL, path_length
from .params import build_params
from .problem import Problem
from .registry import get_algorithm
from .result import Result, Status
from .termination import StopReason, Termination

__all__ = ["new_seed", "plan"]

SEED_MAX = 2**32 - 1

# How a stop reason reads with and without a feasible path (an iteration cap is a normal end).
_STATUS_WITH_PATH: dict[str | None, Status] = {StopReason.CANCELLED: Status.CANCELLED, StopReason.DEADLINE: Status.DEADLINE_REACHED}
_STATUS_WITHOUT_PATH: dict[str | None, Status] = {StopReason.CANCELLED: Status.CANCELLED, StopReason.DEADLINE: Status.DEADLINE_EXCEEDED}


def new_seed() -> int:
    """A fresh seed that survives JSON round trips (fits in 32 bits)."""
    return secrets.randbits(32)


def _check_seed(seed: Any) -> int:
    if seed is None:
        return new_seed()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) <= SEED_MAX:
        raise InvalidParameter(f"seed must be an integer in [0, {SEED_MAX}], got {seed!r}")
    return int(seed)


def _close_history(history: list[float | None], length: float) -> None:
    """Make the history end at the reported length (``docs/algorithms.md``, "The convergence history").

    A last entry equal to ``length`` up to rounding is set to it exactly; one that differs
    (the final refinement shortened the path) gets ``length`` appended as its own step, so
    ``len(history) == iterations + 1`` exactly when a refinement changed the length.
    Planners that did not record any iteration are left alone.
    """
    if not history:
        return
    last = history[-1]
    if last is not None and abs(last - length) <= 1e-9 * max(1.0, length):
        history[-1] = length
    else:
        history.append(length)


def plan(
    problem: Problem,
    algorithm: str = "mpso",
    *,
    variant: str | None = None,
    params: Mapping[str, Any] | None = None,
    seed: int | None = None,
    termination: Termination | None = None,
    precheck: bool = True,
    costs: Costs | None = None,
) -> Result:
    """Plan a path on ``problem`` with ``algorithm``; the same seed gives the same result.

    Parameters
    ----------
    problem : a validated :class:`Problem`.
    algorithm : ``mga``, ``mpso``, ``astar``, ``thetastar`` or ``exact``.
    variant : ``enhanced`` (default) or ``paper`` for ``mga``/``mpso``; None for baselines.
    params : algorithm parameters; unknown names and out-of-bound values raise
        ``InvalidParameter``.
    seed : integer in ``[0, 2**32)``; generated (and reported) when None.
    termination : deadline, iteration cap, cancel check.
    precheck : report a closed environment at once (False reproduces the paper's
        give-up times, Tables 3 and 6).
    costs : a cost layer and weight (../shared/DESIGN.md §1c); the result reports its
        path's ``cost``; ``astar`` minimises it, the other planners plan as without it.
        Its grid must be the problem's shape.

    Round robots: a problem made with ``robot_radius > 0`` (../shared/DESIGN.md §1b) is
    planned by ``astar``, ``thetastar`` or ``exact`` (:mod:`planners.disc`; ``mga``/``mpso``
    raise ``invalid_parameter``) and re-checked with the disc's exact test. ``exact``
    then also reports ``optimum``, the true shortest length (segments and arcs), and its
    ``arcs``; its ``path`` is a feasible polyline around those arcs, at most 0.1 % longer,
    so ``proven_optimal`` stays False. A goal its complete search cannot reach is a
    ``closed_environment`` even when the (necessary-condition) pre-check let it through.

    Examples
    --------
    >>> from planners import Problem, plan
    >>> p = Problem.create([[0, 0, 0], [0, 1, 0], [0, 0, 0]], (0, 0), (2, 2))
    >>> round(plan(p, "exact").length, 4)
    3.1623
    """
    spec = get_algorithm(algorithm)
    variant = spec.check_variant(variant)
    p = build_params(spec.params, params)
    solve = disc_solver(algorithm) if problem.is_disc else spec.solve  # §1b: refuses mga and mpso
    seed = _check_seed(seed)
    termination = termination or Termination()
    t0 = time.perf_counter()
    if costs is not None and costs.layer.values.shape != problem.grid.shape:
        raise InvalidParameter(
            f"the cost layer is {costs.layer.values.shape[1]} x {costs.layer.values.shape[0]} cells, "
            f"the map {problem.width} x {problem.height}"
        )
    factors = None if costs is None else costs.factors
    ctx = SearchContext(seed=seed, variant=variant, termination=termination, started=t0, factors=factors)
    result = Result(status=Status.SOLVED, algorithm=algorithm, variant=variant, seed=seed)
    geo = problem.geometry
    start, goal = np.array(problem.start), np.array(problem.goal)

    if np.abs(start - goal).max() <= TOL:
        out_path: np.ndarray | None = np.array([start, goal])
        if problem.is_disc and algorithm == "exact":
            result.optimum, result.arcs = 0.0, []
        stopped = None
        message = None
        proven = True
    elif precheck and not geo.connected(start, goal):
        result.status = Status.CLOSED_ENVIRONMENT
        result.elapsed_s = time.perf_counter() - t0
        return result
    else:
        out = solve(problem, p, ctx)
        out_path, stopped, message, proven = out.path, out.stopped, out.message, out.proven_optimal
        if out.path is None and out.unreachable and stopped is None:
            result.status, result.message = Status.CLOSED_ENVIRONMENT, out.message
            result.iterations, result.evaluations = ctx.iterations, ctx.evaluations
            result.elapsed_s = time.perf_counter() - t0
            return result
        if out.optimum is not None:
            result.optimum, result.arcs = out.optimum, out.arcs

    result.iterations = ctx.iterations
    result.evaluations = ctx.evaluations
    result.population_sizes = ctx.population_sizes
    result.best_length_history = ctx.best_length_history
    result.message = message
    if out_path is not None:
        path = np.asarray(out_path, dtype=float).reshape(-1, 2)
        ends_ok = len(path) >= 2 and np.abs(path[0] - start).max() <= TOL and np.abs(path[-1] - goal).max() <= TOL
        if ends_ok and geo.path_free(path):
            path[0], path[-1] = start, goal
            result.path, result.feasible, result.length = path, True, path_length(path)
            result.status = _STATUS_WITH_PATH.get(stopped, Status.SOLVED)
            _close_history(result.best_length_history, result.length)
            result.proven_optimal = bool(proven) and (costs is None or costs.weight == 0)  # proofs are of length
            if costs is not None:
                result.cost = costs.of(path)
        else:
            result.status = Status.INFEASIBLE_PATH
    else:
        result.status = _STATUS_WITHOUT_PATH.get(stopped, Status.NO_PATH_FOUND)
    result.elapsed_s = time.perf_counter() - t0
    return result
