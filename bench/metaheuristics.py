"""Section: enhanced MPSO* and MGA* against prepared ``exact`` (issue 11, item 2).

Before/after in one process: *before* is the whole-map cell distance field per query
(``roadmap="cells"``) with the batched NumPy refine pass (``smoothing.refine_many_numpy``);
*after* is the default (``roadmap="auto"``: on maps of at least ``roadmap.LARGE_CELLS``
cells, MPSO* follows the bends of the shortest route on the prepared Polyanya mesh and
MGA* draws from the same mesh's corners; the compiled refine pass everywhere).
Per query: ``exact`` warm (graph prepared; median of 3), then each planner's median over
seeds; the table gives time ÷ exact and length ÷ exact's optimum (medians over queries).
Maps: the preset ``paper-env1`` (small-map case: MPSO*'s per-plan time) and the seeded
1024² stand-ins of :mod:`bench.bigmaps` (MovingAI's own 1024² maps are not shared here).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from planners import Problem, Termination, plan
from planners.anyangle import polyanya
from planners.formats.presets import get_preset
from planners.metaheuristics import mga, smoothing

from .bigmaps import game_map, street_map
from .exact import _queries
from .record import Config, Recorder, SectionSpec, TargetSpec
from .stats import fmt_s, fmt_x, median

__all__ = ["SECTIONS", "compare", "run_meta"]

LIMITS = {"mpso": 2.0, "mga": 5.0}
"""Issue 11: enhanced planner time ÷ exact's warm time on 1024², at a median length ≤ :data:`LENGTH_MAX`."""
LENGTH_MAX = 1.01
TARGETS = tuple(
    TargetSpec(f"{alg}-exact-1024", f"issue 11: enhanced {label} ≤ {LIMITS[alg]:g}× `exact`'s warm time on 1024², median length ≤ {LENGTH_MAX}× the optimum")
    for alg, label in (("mpso", "MPSO*"), ("mga", "MGA*"))
)


def _decide(rec: Recorder, results: list[tuple[str, dict[str, dict[str, list[float]]]]], quick: bool) -> None:
    """The two targets from the 1024² maps' "after" rows (every map must be within both bounds)."""
    for alg, limit in LIMITS.items():
        target_id = f"{alg}-exact-1024"
        if not results:
            rec.target(target_id, "not measured (no 1024² map in this run)", None)
            continue
        rows = [(name, median(res[f"{alg} after"]["t"]), median(res[f"{alg} after"]["len"])) for name, res in results]
        listed = "; ".join(f"{name} {fmt_x(t)} exact's time, median length {ln:.4f}×" for name, t, ln in rows)
        met = all(t <= limit and ln <= LENGTH_MAX for _, t, ln in rows)
        rec.target(target_id, f"{alg} (enhanced): {listed} (target ≤ {limit:g}×, ≤ {LENGTH_MAX}×)", met,
                   "quick run" if quick else None)


@contextmanager
def _before() -> Iterator[None]:
    """The pre-issue refine pass (batched NumPy) in MPSO* and MGA*, for the *before* runs."""
    old_refine, old_many = smoothing.refine, mga.refine_many
    smoothing.refine = lambda geo, path, **_: smoothing.refine_many_numpy(geo, [path])[0]  # MPSO*'s, via refine_checked
    mga.refine_many = lambda geo, paths, corners=None, stop=None, **_: smoothing.refine_many_numpy(geo, paths, corners, stop)
    try:
        yield
    finally:
        smoothing.refine, mga.refine_many = old_refine, old_many


def _time(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return time.perf_counter() - t0, out


def compare(p0: Problem, queries: list[tuple[Any, Any]], seeds: int) -> dict[str, dict[str, list[float]]]:
    """Per (planner, mode): time ÷ exact warm and length ÷ optimum for each query (seed medians)."""
    out: dict[str, dict[str, list[float]]] = {}
    for a, b in queries:
        p = p0.with_endpoints(a, b)
        ref = plan(p, "exact")
        t_ex = median([_time(plan, p, "exact")[0] for _ in range(3)])
        out.setdefault("exact", {"t": [], "len": []})["t"].append(t_ex)
        for alg in ("mpso", "mga"):
            for mode in ("before", "after"):
                params = {"roadmap": "cells"} if mode == "before" else None
                ts, ls = [], []
                for seed in range(seeds):
                    if mode == "before":
                        with _before():
                            t, r = _time(plan, p, alg, seed=seed, params=params, termination=Termination(timeout_s=120))
                    else:
                        t, r = _time(plan, p, alg, seed=seed, termination=Termination(timeout_s=120))
                    if r.path is None or not p.geometry.path_free(np.asarray(r.path)):
                        ls.append(float("inf"))
                    else:
                        ls.append(r.length / ref.length)
                    ts.append(t / t_ex)
                d = out.setdefault(f"{alg} {mode}", {"t": [], "len": []})
                d["t"].append(median(ts))
                d["len"].append(median(ls))
    return out


def _rows(rec_table: Any, name: str, res: dict[str, dict[str, list[float]]]) -> None:
    t_ex = median(res["exact"]["t"])
    for key in ("mpso before", "mpso after", "mga before", "mga after"):
        d = res[key]
        rec_table.add(name, key, fmt_s(t_ex), fmt_s(median(d["t"]) * t_ex), fmt_x(median(d["t"])), fmt_x(median(d["len"]), 4), fmt_x(max(d["len"]), 4))


def run_meta(cfg: Config, rec: Recorder) -> None:
    rec.text(
        "Before = cell distance field per query + NumPy refine; after = the default (on large maps MPSO* follows the "
        "Polyanya route's bends, MGA* the same mesh's corners; compiled refine). Targets (issue 11): on 1024², MPSO* ≤ 2× and MGA* ≤ 5× exact's warm time, "
        "median length ≤ 1.01× the optimum. Time ratios are per query, within one process."
    )
    t = rec.table(
        "enhanced MPSO* / MGA* vs exact (warm), before and after",
        ["Map", "Planner", "exact warm", "planner (≈)", "time / exact (median)", "len / optimum (median)", "len / optimum (max)"],
    )
    env1 = get_preset("paper-env1")
    for alg in ("mpso", "mga", "exact"):
        plan(env1, alg, seed=0)
    _rows(t, "paper-env1", compare(env1, [(env1.start, env1.goal)], 5 if cfg.quick else 20))
    maps = [("street-1024 (seed 0)", street_map(1024, 0)), ("game-1024 (seed 0)", game_map(1024, 0))]
    big: list[tuple[str, dict[str, dict[str, list[float]]]]] = []
    for name, grid in maps[: 1 if cfg.quick else 2]:
        if rec.budget.expired():
            break
        qs = _queries(grid, 2 if cfg.quick else 4, 11)
        p0 = Problem.create(grid, *qs[0])
        t0 = time.perf_counter()
        polyanya.prepare(p0.geometry)
        t.note(f"{name}: mesh prepared in {fmt_s(time.perf_counter() - t0)} (not in the ratios)")
        for alg in ("mpso", "mga"):  # first calls on the map (kernel loading, caches) are not timed
            plan(p0, alg, seed=0)
            with _before():
                plan(p0, alg, seed=0, params={"roadmap": "cells"})
        res = compare(p0, qs, 1 if cfg.quick else 2)
        _rows(t, name, res)
        big.append((name, res))
    _decide(rec, big, cfg.quick)


SECTIONS = [SectionSpec("meta", "8. Enhanced MPSO* / MGA* against prepared exact (issue 11)", run_meta, (300, 120), TARGETS)]
