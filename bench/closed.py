"""Section 4: how fast a closed environment (no feasible path) is reported.

*Cold* is ``plan()`` on a freshly validated problem: its pre-check labels the free space
and compares the components of start and goal (the target is judged on this). ``Problem.create``
(validation and the exact geometry, which every request pays, solvable or not) is shown
beside it, and the sum. *Warm* is ``plan()`` again on the same problem (labels cached). The baseline, timed right next to it, is ``astar`` with ``precheck=False``: it
has to exhaust the start's component to give up.
"""

from __future__ import annotations

import time

import numpy as np

from planners import Problem
from planners.formats.presets import preset_info

from .cases import closed_random_problem
from .record import Config, Recorder
from .runs import Planner, catalogue, ensure_warm, run
from .stats import fmt_s, fmt_x, median

__all__ = ["LARGE_MAX_S", "PAPER_MAX_S", "run_closed"]

PAPER_MAX_S = 1e-3
LARGE_MAX_S = 50e-3


def _cold(grid: np.ndarray, start: tuple, goal: tuple, pl: Planner) -> tuple[float, float, str]:
    t0 = time.perf_counter()
    prob = Problem.create(grid, start, goal)
    t1 = time.perf_counter()
    r = run(prob, pl)
    return t1 - t0, r.seconds, r.status


def run_closed(cfg: Config, rec: Recorder) -> None:
    q = cfg.quick
    planners, missing = catalogue()
    ensure_warm()
    if not planners:
        rec.text("not available: no planner module imports (" + "; ".join(f"{k}: {v}" for k, v in missing.items()) + ")")
        rec.target("closed-paper", "no planner available", None)
        rec.target("closed-1024", "no planner available", None)
        return
    # The pre-check runs in plan() before any solver; astar is the cheapest probe, any planner would do.
    pl = next((p for p in planners if p.algorithm == "astar"), planners[0])
    baseline_ok = pl.algorithm == "astar"
    rec.text(
        f"Probe planner: `{pl.label}` (the pre-check is the same for every algorithm: it runs in `plan()` before the solver). "
        "Maps are passed as numpy bool arrays (parsing nested JSON lists is the service's cost, not the pre-check's). "
        "*Cold plan()* is `plan()` on a freshly validated problem (the pre-check labels the free space inside it); the "
        "targets are judged on it. *Problem.create* (validation and the exact geometry, paid by every request, solvable or "
        "not) is shown beside it. *Warm*: `plan()` again on the same problem. *Pre-check speed-up*: `astar` with "
        "`precheck=False` (it must exhaust the start's component to give up), timed right after, divided by cold `plan()`."
    )
    table = rec.table(
        "Closed-environment detection",
        ["Map", "Size", "Reps", "Problem.create", "Cold plan()", "Cold plan() max", "Create + plan", "Warm plan()",
         "astar, precheck=False", "Pre-check speed-up", "Status"],
    )
    cases = []
    for name in ("paper-env1-closed", "paper-env2-closed"):
        info = preset_info(name)
        cases.append((name, np.asarray(info.grid, dtype=bool), info.start, info.goal, 5 if q else 51))
    grid, s, g = closed_random_problem(1024, 0)
    cases.append(("random-1024² (goal walled in)", grid, s, g, 3 if q else 11))
    verdict: dict[str, list[tuple[float, float, str]]] = {"paper": [], "large": []}
    for name, grid, s, g, reps in cases:
        if rec.budget.expired():
            table.add(name, grid.size, 0, "—", "—", "—", "—", "—", "—", "—", "not run: section budget spent")
            continue
        cold = [_cold(grid, s, g, pl) for _ in range(reps)]
        create = median([c[0] for c in cold])
        plans = [c[1] for c in cold]
        plan_s = median(plans)
        total = [c[0] + c[1] for c in cold]
        prob = Problem.create(grid, s, g)
        run(prob, pl)
        warm = median([run(prob, pl).seconds for _ in range(reps)])
        nopre = run(Problem.create(grid, s, g), Planner("astar"), precheck=False, timeout_s=60.0) if baseline_ok else None
        ratio = nopre.seconds / plan_s if nopre and plan_s else None
        status = cold[0][2]
        h, w = grid.shape
        table.add(
            name, f"{w}×{h}", reps, fmt_s(create), fmt_s(plan_s), fmt_s(max(plans)), fmt_s(median(total)), fmt_s(warm),
            (fmt_s(nopre.seconds) + f" ({nopre.status})") if nopre else "— (astar not available)", fmt_x(ratio), status,
        )
        key = "large" if grid.size > 10**5 else "paper"
        ok = all(c[2] == "closed_environment" for c in cold)
        verdict[key].append((float(plan_s) if ok else float("inf"), float(median(total)), name))
    partial = "quick run" if q else None
    for tid, key, bound, what in (("closed-paper", "paper", PAPER_MAX_S, "both paper sizes"), ("closed-1024", "large", LARGE_MAX_S, "1024²")):
        vals = verdict[key]
        if not vals:
            rec.target(tid, "not measured (section budget)", None)
            continue
        worst = max(vals)
        shown = fmt_s(worst[0], 4) if worst[0] != float("inf") else "not reported as closed"
        rec.target(
            tid,
            f"{worst[2]}: `plan()` on a freshly validated problem reports closed_environment in {shown} (median; target ≤ {fmt_s(bound)}); "
            f"with `Problem.create` (validation and geometry) {fmt_s(worst[1])}",
            worst[0] <= bound, partial,
        )
