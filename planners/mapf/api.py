"""``solve``: one entry point for every MAPF solver, and the result it returns.

Time: ``deadline_s`` is the whole budget, from the call on (distance tables and the final
validation included; searches check the clock between steps of a few milliseconds, so
a call overruns by about that much). ``anytime_s`` is how long, from the call on, an
anytime solver (``lacam``) may keep improving its first solution; 0 returns the first
one. CBS is not anytime: it returns the optimum if it gets there within ``deadline_s``.

**No solution in time is not an exception**: the result comes back with ``paths=None``
and ``stopped="deadline_exceeded"`` (or ``"infeasible"`` when the solver proved there is
none, ``"invalid_solution"`` if a solver bug produced paths the validator rejected:
they are withheld). Bad instances and parameters raise before any search
(:class:`~planners.mapf.errors.MapfInputError`, ``InvalidParameter``).

``proven_optimal`` is about the §5 **sum of costs**: True when CBS finished, when the
sum of costs equals its lower bound, or when LaCAM* exhausted its search space and the
sum of costs equals the proven optimum of LaCAM*'s own objective (sum of loss, a lower
bound of the sum of costs, see :mod:`planners.mapf.lacam`). ``stats["lacam_optimal_loss"]``
says whether LaCAM* proved its own objective optimal.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidParameter, UnknownAlgorithm
from .cbs import cbs
from .instance import Instance
from .lacam import lacam
from .lns import refine
from .validate import validate

__all__ = ["SOLVERS", "MapfResult", "solve", "warmup"]

SOLVERS = ("lacam", "cbs")

LACAM_SHARE = 0.1
"""Part of the anytime window LaCAM* keeps searching (it may prove optimality on small
instances) before LNS refinement takes the rest (it improves large ones far faster)."""


@dataclass
class MapfResult:
    """One solve call's answer; ``paths[i]`` is agent ``i``'s ``(T_i, 2)`` ``[x, y]`` cells for
    ``t = 0 .. T_i - 1``, ending at its last arrival at its goal (it rests there afterwards)."""

    solver: str
    paths: list[NDArray[np.int64]] | None
    sum_of_costs: int | None
    makespan: int | None
    sum_of_costs_lower_bound: int
    makespan_lower_bound: int
    proven_optimal: bool
    stopped: str | None
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def solved(self) -> bool:
        return self.paths is not None


def trim(configs: NDArray[np.int32], goals: NDArray[np.int32]) -> list[NDArray[np.int32]]:
    """Per-agent vertex paths from a ``(T, n)`` configuration sequence, each cut after its last arrival."""
    out = []
    for i in range(configs.shape[1]):
        col = configs[:, i]
        away = np.flatnonzero(col != goals[i])
        out.append(np.ascontiguousarray(col[: (away[-1] + 2 if away.size else 1)]))
    return out


def _check_params(solver: str, deadline_s: float, anytime_s: float, seed: int) -> None:
    if solver not in SOLVERS:
        raise UnknownAlgorithm(f"unknown MAPF solver {solver!r}; known: {', '.join(SOLVERS)}", details={"solver": solver})
    if not isinstance(deadline_s, (int, float)) or not math.isfinite(deadline_s) or deadline_s <= 0:
        raise InvalidParameter(f"deadline_s must be a finite number > 0, got {deadline_s!r}", details={"deadline_s": deadline_s})
    if not isinstance(anytime_s, (int, float)) or not math.isfinite(anytime_s) or anytime_s < 0:
        raise InvalidParameter(f"anytime_s must be a finite number >= 0, got {anytime_s!r}", details={"anytime_s": anytime_s})
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise InvalidParameter(f"seed must be an integer in [0, 2**63), got {seed!r}", details={"seed": seed})


def solve(
    instance: Instance,
    solver: str = "lacam",
    *,
    deadline_s: float = 10.0,
    anytime_s: float = 0.0,
    seed: int = 0,
    refine_lns: bool = True,
) -> MapfResult:
    """Solve ``instance`` with ``solver`` (``"lacam"`` or ``"cbs"``); see the module docstring for time.

    ``refine_lns`` (lacam only): spend most of the anytime window on LNS refinement
    (:mod:`planners.mapf.lns`) instead of LaCAM*'s own search alone.
    """
    _check_params(solver, deadline_s, anytime_s, seed)
    t0 = time.perf_counter()
    deadline = t0 + deadline_s
    improve_until = t0 + min(anytime_s, deadline_s)
    lb_sum, lb_max = instance.sum_of_costs_lower_bound, instance.makespan_lower_bound  # builds the tables
    stats: dict[str, Any] = {"tables_s": time.perf_counter() - t0, "seed": seed}
    goals = instance.goal_v
    vpaths: list[NDArray[np.int32]] | None = None
    checked: list[NDArray[np.int64]] | None = None  # paths validate() has passed already
    proven = False
    stopped: str | None = None
    if solver == "cbs":
        out = cbs(instance, deadline=deadline)
        stats.update(out.stats)
        vpaths, proven = out.paths, out.proven_optimal
        if vpaths is None:
            stopped = "infeasible" if out.stats["cbs_stop"] in ("exhausted", "no_path") else "deadline_exceeded"
        else:
            stats["first_solution_s"] = time.perf_counter() - t0
    else:
        share = LACAM_SHARE if refine_lns else 1.0
        lo = lacam(instance, first_deadline=deadline, improve_until=improve_until, share=share, seed=seed)
        stats.update(lo.stats)
        if lo.stats.get("first_solution_s") is not None:
            stats["first_solution_s"] = lo.stats["first_solution_s"] + stats["tables_s"]
        stats["lacam_optimal_loss"] = lo.exhausted and lo.configs is not None
        if lo.configs is None:
            stopped = "infeasible" if lo.exhausted else "deadline_exceeded"
        else:
            vpaths = trim(lo.configs, goals)
            soc = sum(len(p) - 1 for p in vpaths)
            stats["lacam_sum_of_costs"] = soc
            if lo.exhausted:
                proven = soc == lo.stats["loss_optimum"]
            elif refine_lns and soc > lb_sum:
                # stop refining early enough for the final check (measured ~0.35 us per agent-step)
                margin = min(0.5, 4e-7 * len(vpaths) * len(lo.configs) + 0.005)
                if time.perf_counter() < improve_until - margin:
                    better, lns_stats = refine(instance, vpaths, deadline=improve_until - margin, seed=seed)
                    stats.update(lns_stats)
                    better_xy = _xy(instance, better)
                    if validate(instance, better_xy):  # a bug: fall back on LaCAM's paths (checked below)
                        stats["lns_rejected"] = True
                    else:
                        vpaths, checked = better, better_xy
    paths = checked if checked is not None else None if vpaths is None else _xy(instance, vpaths)
    if paths is not None and checked is None:
        errors = validate(instance, paths)
        if errors:
            stats["validation_errors"] = errors
            paths, stopped, proven = None, "invalid_solution", False
    stats["elapsed_s"] = time.perf_counter() - t0
    if paths is None:
        return MapfResult(solver, None, None, None, lb_sum, lb_max, False, stopped, stats)
    cost = [len(p) - 1 for p in paths]
    soc, makespan = int(sum(cost)), int(max(cost))
    return MapfResult(solver, paths, soc, makespan, lb_sum, lb_max, proven or soc == lb_sum, None, stats)


def warmup() -> float:
    """Load (or compile) every kernel on a toy instance, so that a first real call does not pay
    for it (0.5-0.8 s with numba's disk cache warm, ~20 s cold); returns the seconds spent."""
    t0 = time.perf_counter()
    grid = np.zeros((3, 3), dtype=bool)
    inst = Instance.create(grid, [[0, 0], [2, 2], [1, 0]], [[2, 2], [0, 0], [1, 2]])
    solve(inst, "lacam", anytime_s=0.05)  # LNS runs the same space-time kernel as CBS
    solve(inst, "cbs")
    return time.perf_counter() - t0


def _xy(instance: Instance, vpaths: list[NDArray[np.int32]]) -> list[NDArray[np.int64]]:
    xy = instance.graph.xy.astype(np.int64)
    return [xy[p] for p in vpaths]
